"""Probes that watch or drive a rig from a Zenoh peer of their own, as a separate process would:
``python -m tests.backend.fakes.probes KIND ENDPOINT RIG [SECONDS or COUNT]``; each prints one JSON line.

- ``watchdog``: starts a trial, answers five states, then goes quiet; prints every state's flags.
- ``camera``: prepares a shot, waits for COUNT camera frames (the fourth argument); prints [count, the first
  bytes of the last, in hex].
- ``states``: prints "ready", records (k, arrival time, flags) of every state for SECONDS, prints them.
- ``status``: prints the rig's ``status`` answer.
- ``attack``: what an outsider tried on a rig (issue 25): re-arm and start it, send it actions, publish a
  state with the largest counter and a camera frame under its key, pose as a rig under a new id; prints
  whether it connected and which commands got an answer.

Each waits for the rig's first state (routing between peers takes a moment to set up) instead of sleeping.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import numpy as np
import zenoh

from backend.rigs import protocol as p
from tests.backend.fakes.rigs import _session
from tests.polling import poll_until


def _control(session: zenoh.Session, keys: dict[str, str], **cmd: Any) -> dict[str, Any]:
    def answer() -> dict[str, Any] | None:
        for reply in session.get(keys["control"], payload=p.encode_json(cmd), timeout=3):
            if reply.ok is not None:
                decoded: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
                return decoded
        return None

    return poll_until(answer, 20, f"an answer to {cmd}", 0.1)


def attack(endpoint: str, rig_id: str) -> dict[str, Any]:
    """Everything issue 25 found an outsider could do to a rig, tried once each; what got an answer."""
    try:
        session = _session(endpoint)
    except Exception as exc:  # zenoh's ZError: the router refused the link
        return {"connected": False, "error": str(exc)[:200]}
    keys = p.keys(rig_id)
    try:
        answers = {}
        for cmd in ("arm", "start", "status"):  # re-arm and drive a latched rig
            replies = session.get(keys["control"], payload=p.encode_json({"cmd": cmd}), timeout=1.0)
            answers[cmd] = [r.ok is not None for r in replies]
        for k in range(50):
            session.put(keys["action"], p.encode_action(k, np.array([-3.0])))
        # a state with the largest counter (it paused sessions as a twin), a forged camera frame, and a rig
        # posed under a new id
        session.put(keys["state"], p.encode_state(2**64 - 1, 0.0, np.zeros(2), 0, None, np.zeros(1)))
        session.put(keys["camera"], p.encode_camera(1, 0.0, b"\xff\xd8" + bytes(1000)))
        posed = p.keys("attacked-posed")
        token = session.liveliness().declare_token(posed["alive"])
        for k in range(50):
            session.put(posed["state"], p.encode_state(k, 0.0, np.zeros(2), 0, None, np.zeros(1)))
            time.sleep(0.01)
        token.undeclare()
        return {"connected": True, "answers": answers}
    finally:
        session.close()


def main() -> None:
    kind, endpoint, rig_id = sys.argv[1:4]
    seconds = float(sys.argv[4]) if len(sys.argv) > 4 else 2.0  # a count of frames for ``camera``
    if kind == "attack":
        print(json.dumps(attack(endpoint, rig_id)), flush=True)
        return
    session = _session(endpoint)
    keys = p.keys(rig_id)
    seen: list[Any] = []
    try:
        if kind == "camera":
            session.declare_subscriber(
                keys["camera"], lambda m: seen.append(p.decode_camera(m.payload.to_bytes())[2])
            )
            # the rig films while a shot is under way (about a second): prepare a fresh one, then wait for
            # a count of frames, not a time (a loaded host slows the rig's rate)
            _control(session, keys, cmd="prepare")
            poll_until(lambda: len(seen) >= int(seconds), 30, f"{int(seconds)} camera frames")
            print(json.dumps([len(seen), seen[-1][:2].hex()]), flush=True)
            return
        states: list[Any] = []

        def on_state(m: zenoh.Sample) -> None:
            msg = p.decode_state(m.payload.to_bytes(), 2)
            states.append((msg.k, time.monotonic(), msg.flags))

        session.declare_subscriber(keys["state"], on_state)
        poll_until(lambda: states, 20, "the rig's first state")
        if kind == "watchdog":
            _control(session, keys, cmd="prepare", state=[0.0, 0.0])
            _control(session, keys, cmd="start")
            for k in range(5):  # answer a few states, then go quiet
                session.put(keys["action"], p.encode_action(k, np.array([3.0])))
                time.sleep(0.005)
            poll_until(lambda: any(f & p.FLAG_WATCHDOG for _, _, f in states), 20, "the watchdog")
            start = len(states)
            poll_until(lambda: len(states) > start + 20, 20, "states after the watchdog")
            print(json.dumps([f for _, _, f in states]), flush=True)
        elif kind == "states":
            states.clear()
            print("ready", flush=True)
            time.sleep(seconds)  # the test freezes the rig meanwhile
            print(json.dumps(states), flush=True)
        elif kind == "status":
            print(json.dumps(_control(session, keys, cmd="status")), flush=True)
        else:
            raise SystemExit(f"unknown probe {kind!r}")
    finally:
        session.close()  # an open session keeps the process alive


if __name__ == "__main__":
    main()
