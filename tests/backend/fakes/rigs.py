"""Rigs that misbehave on purpose, run as real rig processes over Zenoh:
``python -m tests.backend.fakes.rigs KIND ID ENDPOINT``, logged in with the credentials file in
``ERLAB_ZENOH_CREDENTIALS`` when set.

- ``refusing``: an emulated pendulum whose motor driver refuses ``start`` from its third trial on (a rig's
  own reason that the lab must show and pause on, not fail on).
- ``skipping``: an emulated pendulum whose states skip a sample counter value every 4 samples of a
  trial (a lossy link, deterministically): 25% missed deadlines.
- ``dropping``: an emulated pendulum that samples every period but, while a trial runs, publishes only 3
  of every 4 states (a lossy link or a lab that misses states, deterministically): the lab sees transitions
  that span two periods.
- ``jumping``: an emulated pendulum whose sample counter jumps by 1 000 once, 60 samples into its second
  learning trial.
- A fake saves its own record of every sampled state (k, rig time, state, applied action, flags, and
  whether it was published) to ``ERLAB_FAKE_RECORD`` (.npz) at exit, when set.
- ``broken``: an emulated pendulum that ignores the protocol's safety obligations — it does not clip, has no
  watchdog, no stop latch, counts no malformed action, and applies actions for any instance — for the
  conformance check to catch.
- ``token``: only a liveliness token under the id (for ids the lab must list as invalid).
- ``flood``: an attacker's client that publishes a state on 10 000 made-up rig ids, a 20 MB "state", and
  the liveliness tokens of 20 rigs that never answer their info query.
- ``lying-ts``, ``lying-watchdog``, ``lying-spec``, ``lying-name``, ``lying-early-watchdog``: an emulated
  pendulum whose info lies about one thing (Ts 0.01 s on a 0.005 s plant, no watchdog, no spec, another
  rig's name, a watchdog of 40 samples that fires after 10).
- ``protocol99``: a token and an info answer for a protocol version the lab does not speak.
- ``ahead``, ``silent``: twins of a rig (protocol 3), one whose counter runs a million ahead, one that
  publishes no state; at exit each prints how many trials it was made to start and how many actions and
  commands for another instance it ignored.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import zenoh

from backend.rigs import protocol as p
from backend.rigs.emulated import EmulatedRig, save_record
from backend.zenoh_auth import read_credentials


class RefusingRig(EmulatedRig):
    starts = 0

    def _control(self, cmd: dict[str, Any]) -> dict[str, Any]:
        if cmd.get("cmd") == "start":
            self.starts += 1
            if self.starts >= 3:
                raise ValueError("motor driver fault: over-temperature (82 °C)")
        return super()._control(cmd)


class SkippingRig(EmulatedRig):
    """Numbers its states as if every 4th one was lost on the way while a trial runs: the lab sees a gap
    in k there, a missed deadline, 25% of a trial's samples (well above the test servers' 15% limit)."""

    def _tick(self) -> None:
        super()._tick()
        if self.mode == "running" and self.k % 4 == 0:
            with self._lock:
                self.k += 1


class DroppingRig(EmulatedRig):
    """Samples every period; during a trial every 4th state is recorded but never published."""

    def _tick(self) -> None:
        drop = self.mode == "running" and (self.k + 1) % 4 == 0
        if drop:
            publisher, self._state_pub = self._state_pub, _Mute()
        try:
            super()._tick()
        finally:
            if drop:
                self._state_pub = publisher
        if self.record is not None:
            self.record[-1] = (*self.record[-1][:5], not drop)


class JumpingRig(EmulatedRig):
    """Its counter jumps by 1 000 once: 60 samples into the second learning trial (of 200 samples; the
    phase is the emulator's, from the lab's action flags)."""

    trial_ticks = 0

    def _tick(self) -> None:
        super()._tick()
        if self.phase == "trial":
            self.trial_ticks += 1
            if self.trial_ticks == 260:
                with self._lock:
                    self.k += 1000


class TwinRig(EmulatedRig):
    """Counts the trials it was made to start; prints them and the foreign messages it ignored at exit."""

    started = 0

    def _control(self, cmd: dict[str, Any]) -> dict[str, Any]:
        reply = super()._control(cmd)
        if cmd.get("cmd") == "start":
            self.started += 1
        return reply


class AheadRig(TwinRig):
    """A twin whose sample counter runs a million ahead of the rig it doubles."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.k = 10**6


class _Mute:
    """A publisher that publishes nothing."""

    def put(self, *_: Any) -> None:
        """Drops the message."""

    def undeclare(self) -> None:
        """Nothing was declared."""


class SilentRig(TwinRig):
    """A twin that answers info and commands but publishes no state."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._state_pub.undeclare()
        self._state_pub = _Mute()  # type: ignore[assignment]


class BrokenRig(EmulatedRig):
    def _on_action(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        try:
            _k, u, _ = p.decode_action(data, self.spec.action_dim)
        except p.ProtocolError:
            # applies whatever numbers it can read: no clipping, no malformed count
            u = np.frombuffer(data[-8:], dtype="<f8").copy() if len(data) >= 8 else np.zeros(1)
            if not np.all(np.isfinite(u)):
                u = np.zeros(1)
        with self._lock:
            self._u = u  # not clipped
            self._u_tick = self.k + 10**9  # its watchdog never sees the lab go quiet

    def _control(self, cmd: dict[str, Any]) -> dict[str, Any]:
        if cmd.get("cmd") == "estop":
            cmd = {"cmd": "safe"}  # no latch
        if cmd.get("cmd") == "arm":
            cmd = {"cmd": "status"}
        return super()._control(cmd)


LIES: dict[str, dict[str, Any]] = {
    "lying-ts": {"ts": 0.01},
    "lying-watchdog": {"watchdog": 0},
    "lying-spec": {"spec": None},
    "lying-name": {"rig": "somebody-else"},
    # declares 40 samples, fires after its real 10: a watchdog earlier than it says
    "lying-early-watchdog": {"watchdog": 40},
}


class LyingRig(EmulatedRig):
    lie: ClassVar[dict[str, Any]] = {}

    def info(self) -> dict[str, Any]:
        return {**super().info(), **self.lie}


def _session(endpoint: str) -> zenoh.Session:
    """A client of the lab's router, logged in with the credentials file in ERLAB_ZENOH_CREDENTIALS if set
    (as nobody otherwise: an attacker's session)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if path := os.environ.get("ERLAB_ZENOH_CREDENTIALS"):
        login = read_credentials(Path(path))
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(login.user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(login.password))
    return zenoh.open(conf)


def main() -> None:
    kind, rig_id, endpoint = sys.argv[1:4]
    session = _session(endpoint)
    if kind == "flood":
        base = p.DEFAULT_PREFIX
        state = p.encode_state(1, 0.0, np.zeros(2), 0, None, np.zeros(1))
        for i in range(10_000):
            session.put(f"{base}/{rig_id}-{i}/state", state)
        session.put(f"{base}/{rig_id}-big/state", b"\x02\x00" + bytes(20 * 1024 * 1024))
        tokens = [session.liveliness().declare_token(f"{base}/{rig_id}-silent-{i}/alive") for i in range(20)]
        print("ready", flush=True)
        done = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: done.set())
        done.wait()
        for t in tokens:
            t.undeclare()
        session.close()
        return
    if kind in ("token", "protocol99"):
        base = f"{p.DEFAULT_PREFIX}/{rig_id}"
        if kind == "protocol99":
            info = {"protocol": 99, "plant": "pendulum", "state_dim": 2, "action_dim": 1, "spec": {}}
            session.declare_queryable(
                base + "/info", lambda q: q.reply(base + "/info", json.dumps(info).encode())
            )
        token = session.liveliness().declare_token(base + "/alive")
        print("ready", flush=True)
        done = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: done.set())
        done.wait()
        token.undeclare()
        session.close()
        return
    if kind in LIES:
        LyingRig.lie = LIES[kind]
    cls = {
        "refusing": RefusingRig,
        "broken": BrokenRig,
        "skipping": SkippingRig,
        "dropping": DroppingRig,
        "jumping": JumpingRig,
        "ahead": AheadRig,
        "silent": SilentRig,
        **dict.fromkeys(LIES, LyingRig),
    }[kind]
    record = os.environ.get("ERLAB_FAKE_RECORD")
    rig = cls(session, plant="pendulum", rig_id=rig_id, record=record is not None)
    signal.signal(signal.SIGTERM, lambda *_: rig.stop())
    print("ready", flush=True)
    try:
        rig.run()
    finally:
        rig.close()
        session.close()
        if record is not None:
            save_own_record(rig, record)
    if isinstance(rig, TwinRig):
        print(json.dumps({"started": rig.started, "foreign": rig.foreign}), flush=True)


def save_own_record(rig: EmulatedRig, path: str) -> None:
    """The emulator's record (``save_record``) and, per sample, whether the fake published it."""
    save_record(rig, path)
    with np.load(path) as saved:
        data = dict(saved)
    data["published"] = np.array([r[5] if len(r) > 5 else True for r in rig.record or []], np.bool_)
    np.savez(path, **data)


if __name__ == "__main__":
    main()
