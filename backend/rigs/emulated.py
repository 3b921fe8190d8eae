"""A rig process that runs a simulator as if it were hardware: paced by a monotonic clock at the plant's Ts,
the latest action held (zero-order hold), every action clipped to the plant's limits here on the rig
side, a watchdog that applies the safe action (zero) when no action comes for a number of samples, and the
emergency-stop latch: after ``estop`` it refuses ``start`` and ``prepare`` until ``arm``. Each state
reports the action it applied (protocol version 2), so the lab stores what the plant really got."""

from __future__ import annotations

import logging
import secrets
import sys
import threading
import time
from typing import Any

import numpy as np
import zenoh

import plants
from backend.frames import jpeg_bytes
from backend.rigs import protocol as p

log = logging.getLogger(__name__)


class EmulatedRig:
    def __init__(
        self,
        session: zenoh.Session,
        *,
        plant: str,
        rig_id: str,
        realism: plants.Realism | None = None,
        watchdog: int = 10,
        overrun_tolerance: float = 0.1,
        prefix: str = p.DEFAULT_PREFIX,
        seed: int = 0,
        can_teleport: bool = True,
        protocol: int = p.PROTOCOL_VERSION,
        record: bool = False,
    ) -> None:
        if protocol not in p.SUPPORTED_VERSIONS:
            raise ValueError(f"protocol {protocol}: this emulator speaks {list(p.SUPPORTED_VERSIONS)}")
        self.env = plants.make(plant, realism=realism)
        self.spec = self.env.spec_
        self.plant = plant
        self.rig_id = rig_id
        self.keys = p.keys(rig_id, prefix)
        self.watchdog = watchdog
        self.can_teleport = can_teleport
        self.protocol = protocol
        self.instance = secrets.randbits(64) | 1
        """A random u64 drawn at every start of the process (never 0): two rigs answering for one id tell
        themselves apart, and (protocol 3) it is in every state, and every action and command names it."""
        self.foreign = 0  # protocol 3: actions and commands for another instance of this id, ignored
        self.latched = False
        self.refused = 0  # start/prepare refused while latched
        self.latched_at: float | None = None  # monotonic time the latest estop arrived
        self._action_flags = 0  # of the latest action: driving to a start, evaluation, or a trial
        self.actions_while_latched = 0
        self.record: list[tuple[int, float, list[float], list[float], int]] | None = [] if record else None
        """With ``record``: every published (k, rig time, state, applied action, flags), for verification."""
        self.rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.k = 0
        self.mode = "safe"
        self.obs, _ = self.env.reset(seed=seed)
        self._u = np.zeros(self.spec.action_dim)
        self._u_tick = -(10**9)
        self._clipped = False
        self._trial_ended = False
        self._outcome: str | None = None
        self.malformed = 0
        self.missed = 0
        """Actions that answered a state of the running trial and arrived after the next state was sampled
        (stragglers of an earlier trial do not count)."""
        self._started_at = 0
        self.overruns = 0
        self.stalled_seconds = 0.0
        # a wake-up later than this fraction of Ts counts as the rig's own overrun
        self.overrun_tolerance = overrun_tolerance
        self._overran = False
        self._answered = threading.Event()  # the action for the latest state has arrived
        self._session = session
        self._state_pub = session.declare_publisher(self.keys["state"])
        self._camera_pub = session.declare_publisher(self.keys["camera"]) if self.spec.has_camera else None
        self._subs = [
            session.declare_subscriber(self.keys["action"], self._on_action),
            session.declare_queryable(self.keys["info"], self._on_info),
            session.declare_queryable(self.keys["control"], self._on_control),
        ]
        self._token = session.liveliness().declare_token(self.keys["alive"])

    # --- callbacks (Zenoh threads) -----------------------------------------------------------------
    def _on_action(self, sample: zenoh.Sample) -> None:
        try:
            k, u, flags = p.decode_action(sample.payload.to_bytes(), self.spec.action_dim)
        except p.ProtocolError as exc:
            self.malformed += 1
            log.warning("rig %s: ignored a malformed action: %s", self.rig_id, exc)
            return
        if self.protocol >= 3 and p.action_instance(sample.payload.to_bytes()) != self.instance:
            self.foreign += (
                1  # an action for another rig on this id (or from a lab bound to one): never applied
            )
            return
        with self._lock:
            if self.latched:
                self.actions_while_latched += 1
                return  # an emergency stop holds: nothing moves the plant until `arm`
            self._u = np.clip(u, self.spec.action_low, self.spec.action_high)  # the rig's own limits, always
            self._clipped = not np.array_equal(self._u, u)
            self._action_flags = flags
            self._u_tick = self.k
            if self._started_at <= k < self.k:  # late: it answered a state of this trial, now superseded
                self.missed += 1
            elif k == self.k:
                self._answered.set()

    def info(self) -> dict[str, Any]:
        """What the rig says of itself (docs/rig-protocol.md, the info reply)."""
        return {
            "protocol": self.protocol,
            "instance": p.instance_hex(self.instance),
            "rig": self.rig_id,
            "plant": self.plant,
            "state_dim": self.spec.state_dim,
            "action_dim": self.spec.action_dim,
            "ts": self.spec.ts,
            "watchdog": self.watchdog,
            "can_teleport": self.can_teleport,
            "latch": self.protocol >= 2,
            "spec": self.spec.to_dict(),
        }

    def _on_info(self, query: zenoh.Query) -> None:
        query.reply(self.keys["info"], p.encode_json(self.info()))

    def _on_control(self, query: zenoh.Query) -> None:
        try:
            cmd = p.decode_json(query.payload.to_bytes() if query.payload is not None else b"{}")
            reply = self._control(cmd)
        except (p.ProtocolError, ValueError, KeyError) as exc:
            query.reply_err(p.encode_json({"error": str(exc)}))
            return
        query.reply(self.keys["control"], p.encode_json(reply))

    def _control(self, cmd: dict[str, Any]) -> dict[str, Any]:
        name = cmd.get("cmd")
        named = cmd.get("instance")
        foreign = named is not None and p.parse_instance(named) != self.instance
        if self.protocol >= 3 and foreign and name not in p.ANY_INSTANCE_COMMANDS:
            self.foreign += 1
            raise ValueError(
                f"{name} refused: it is for instance {named}, this is {p.instance_hex(self.instance)}"
            )
        with self._lock:
            if name in ("prepare", "start") and self.latched:
                self.refused += 1
                raise ValueError(f"{name} refused: latched by an emergency stop (send arm first)")
            if name == "prepare":
                # The emulator can place its plant exactly ("teleport"); a physical rig refuses and the lab
                # drives it there with its heuristic controller.
                state = cmd.get("state")
                if state is not None and not self.can_teleport:
                    raise ValueError("prepare refused: this rig cannot teleport (can_teleport is false)")
                options = {"state": state} if state is not None else None
                self.obs, _ = self.env.reset(seed=int(self.rng.integers(2**31)), options=options)
                self._trial_ended, self._outcome = False, None
                self.mode = "safe"
            elif name == "start":
                self.mode = "running"
                self._started_at = self.k
                self._action_flags = 0
                self._u = np.zeros(self.spec.action_dim)
                self._u_tick = self.k
            elif name in ("stop", "safe", "estop"):
                self.mode = "safe"
                self._u = np.zeros(self.spec.action_dim)
                if name == "estop" and self.protocol >= 2:
                    self.latched, self.latched_at = True, time.monotonic()
            elif name == "arm" and self.protocol >= 2:
                self.latched = False
            elif name == "status":
                pass
            else:
                allowed = "prepare, start, stop, safe, status" + (
                    ", estop, arm" if self.protocol >= 2 else ""
                )
                raise ValueError(f"unknown command {name!r}; allowed: {allowed}")
            return {
                "ok": True,
                "k": self.k,
                "mode": self.mode,
                "state": self.obs.tolist(),
                "missed": self.missed,
                "malformed": self.malformed,
                "overruns": self.overruns,
                "latched": self.latched,
                "refused": self.refused,
                "actions_while_latched": self.actions_while_latched,
                "foreign": self.foreign,
                "latched_at": self.latched_at,
                "phase": self.phase,
            }

    @property
    def phase(self) -> str:
        """What the lab is doing with the rig, from its latest action's flags (emulator's own report)."""
        if self.mode != "running":
            return "idle"
        if self._action_flags & p.ACTION_DRIVE:
            return "drive"
        return "evaluation" if self._action_flags & p.ACTION_EVALUATION else "trial"

    # --- the real-time loop --------------------------------------------------------------------------
    def run(self, duration: float | None = None) -> None:
        ts = self.spec.ts
        start = time.monotonic()
        next_tick = start
        while not self._stop.is_set():
            self._tick()
            if duration is not None and time.monotonic() - start > duration:
                break
            next_tick += ts
            # Event.wait, not a spin: Zenoh's callbacks need the GIL between ticks
            self._stop.wait(max(0.0, next_tick - time.monotonic()))
            late = time.monotonic() - next_tick
            if late > self.overrun_tolerance * ts:
                next_tick = self._pause_for_stall(late)

    def _pause_for_stall(self, late: float) -> float:
        """The rig woke ``late`` seconds after its tick: its own process, or the whole machine, was stalled
        (this VM's host deschedules a vCPU for 2–110 ms, benchmarks/stall_probe.py). A physical
        plant would have moved on; an emulated one stands still with its clock, so emulated time pauses for
        the stall — the lab, stalled with it, gets back the part of the period it lost (at most ``late``,
        at most one Ts) — and the schedule restarts from now instead of catching up with a burst of
        back-to-back samples. The next state carries FLAG_RIG_OVERRUN, so the lab counts these apart from
        its own missed deadlines. Returns the new tick time."""
        self.overruns += 1
        self.stalled_seconds += late
        self._overran = True
        self._answered.wait(min(late, self.spec.ts))
        return time.monotonic()

    def _tick(self) -> None:
        flags = 0
        frame = None
        with self._lock:
            if self.mode == "running" and not self._trial_ended:
                if self.k - self._u_tick > self.watchdog:
                    u = np.zeros(self.spec.action_dim)  # the lab went quiet: safe action
                    flags |= p.FLAG_WATCHDOG | p.FLAG_SAFE
                    self.mode = "safe"
                else:
                    u = self._u
                    flags |= p.FLAG_TRIAL_RUNNING
                    if self._clipped:
                        flags |= p.FLAG_ACTION_CLIPPED
            else:
                u = np.zeros(self.spec.action_dim)
                flags |= p.FLAG_SAFE
            if not self._trial_ended:
                self.obs, _, terminated, _, info = self.env.step(u)
                if info.get("action_clipped"):
                    flags |= p.FLAG_ACTION_CLIPPED
                if info.get("velocity_limit"):
                    flags |= p.FLAG_VELOCITY_LIMIT
                if info.get("ball_visible"):
                    flags |= p.FLAG_BALL_VISIBLE
                if terminated:
                    self._trial_ended, self._outcome = True, info.get("outcome")
                frame = info.get("frame")
            if self._trial_ended:
                flags |= p.FLAG_TRIAL_ENDED
            if self.latched:
                flags |= p.FLAG_LATCHED
            if self._overran:
                flags |= p.FLAG_RIG_OVERRUN
                self._overran = False
            self.k += 1
            self._answered.clear()
            applied = np.asarray(u, dtype=np.float64)
            rig_time = time.monotonic()
            message = p.encode_state(
                self.k,
                rig_time,
                self.obs,
                flags,
                self._outcome,
                applied,
                version=self.protocol,
                instance=self.instance,
            )
            if self.record is not None:
                self.record.append((self.k, rig_time, self.obs.tolist(), applied.tolist(), flags))
            k = self.k
        self._state_pub.put(message)
        if self._camera_pub is not None and frame is not None:
            self._camera_pub.put(
                p.encode_camera(k, time.monotonic(), jpeg_bytes(frame), version=self.protocol)
            )

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.stop()
        self._token.undeclare()


def serve_command(plant: str, rig_id: str, connect: str, *extra: str) -> list[str]:
    """The command line that starts an emulated rig process (``erlab rig serve``) with this interpreter."""
    return [
        sys.executable,
        "-m",
        "backend.cli",
        "rig",
        "serve",
        "--plant",
        plant,
        "--id",
        rig_id,
        "--connect",
        connect,
        *extra,
    ]


def save_record(rig: EmulatedRig, path: str) -> None:
    """Write what the rig published and applied (``record=True``) as an .npz: k, rig_time, state, applied,
    flags, one row per sample."""
    rows = rig.record or []
    np.savez(
        path,
        k=np.array([r[0] for r in rows], np.int64),
        rig_time=np.array([r[1] for r in rows]),
        state=np.array([r[2] for r in rows]).reshape(len(rows), rig.spec.state_dim),
        applied=np.array([r[3] for r in rows]).reshape(len(rows), rig.spec.action_dim),
        flags=np.array([r[4] for r in rows], np.int64),
    )
