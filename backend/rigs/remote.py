"""The lab side of a rig: a ``Plant`` (learners.plant) that drives a rig over Zenoh in real time.

Each ``step`` publishes the action for the latest state and waits for the next one; the learner computes
the next action as soon as a state arrives, so the control loop answers within the sample period while
learning itself only runs between trials, with the rig holding safe. Trials start as on the paper's real
pendulum (IV-A3): from a state reached by applying ±u_max for random intervals, or — for evaluation — from
a state of X0 reached with a heuristic controller (``PendulumReacher``)."""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Any

import numpy as np
import zenoh

import plants
from backend.rigs import protocol as p
from backend.rigs.realtime import RealtimeScheduling
from plants.heuristics import PendulumReacher, random_excitation


class RigError(RuntimeError):
    """The rig broke the protocol or refused a command."""


class RigOffline(RigError):  # noqa: N818 (it reads as the state it reports)
    """The rig stopped answering (no state within the timeout)."""


class RemotePlant:
    MISSED_TIMES_KEPT = 50  # per trial: enough to place the misses in time, bounded for the database

    def __init__(
        self,
        session: zenoh.Session,
        rig_id: str,
        *,
        prefix: str = p.DEFAULT_PREFIX,
        timeout: float = 1.0,
        teleport: bool = False,
        realtime: RealtimeScheduling | None = None,
    ) -> None:
        self.rig_id = rig_id
        self.keys = p.keys(rig_id, prefix)
        self._session = session
        self.timeout = timeout
        self.teleport = teleport
        self.realtime = realtime
        """Real-time scheduling while a trial runs (from reset to finish_trial); batch work stays normal."""
        # A session that has just connected learns the rig's declarations a moment later: retry briefly.
        deadline = time.monotonic() + 3 * timeout
        while True:
            try:
                self.info = self._query("info", None)
                break
            except RigOffline:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        if self.info.get("protocol") != p.PROTOCOL_VERSION:
            raise RigError(
                f"rig {rig_id} speaks protocol version {self.info.get('protocol')}, this lab speaks {p.PROTOCOL_VERSION}"
            )
        try:
            self.spec = plants.spec(str(self.info.get("plant")))
        except ValueError as exc:
            raise RigError(f"rig {rig_id}: {exc}") from None
        if (
            self.info.get("state_dim") != self.spec.state_dim
            or self.info.get("action_dim") != self.spec.action_dim
        ):
            raise RigError(
                f"rig {rig_id}: state/action sizes {self.info.get('state_dim')}/{self.info.get('action_dim')} do not match {self.spec.name}"
            )
        self._cond = threading.Condition()
        self._latest: p.StateMessage | None = None
        self._received_at = 0.0
        self._error: str | None = None
        self._sub = session.declare_subscriber(self.keys["state"], self._on_state)
        self._pub = session.declare_publisher(self.keys["action"])
        self._k = 0
        self._x = np.zeros(self.spec.state_dim)
        self._start_trial_stats()

    # --- wire ----------------------------------------------------------------------------------------
    def _query(self, what: str, payload: dict[str, Any] | None) -> dict[str, Any]:
        key = self.keys["info" if what == "info" else "control"]
        replies = self._session.get(
            key, payload=None if payload is None else p.encode_json(payload), timeout=self.timeout * 3
        )
        for reply in replies:
            if reply.ok is None:
                err = reply.err
                text = err.payload.to_bytes().decode(errors="replace") if err is not None else "error"
                raise RigError(f"rig {self.rig_id} refused {payload}: {text}")
            answer = p.decode_json(reply.ok.payload.to_bytes())
            if not isinstance(answer, dict):
                raise RigError(f"rig {self.rig_id}: malformed reply {answer!r}")
            return answer
        raise RigOffline(f"rig {self.rig_id} offline")

    def _on_state(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        try:
            msg = p.decode_state(sample.payload.to_bytes(), self.spec.state_dim)
        except p.ProtocolError as exc:
            with self._cond:
                self._error = f"rig {self.rig_id} sent a malformed state: {exc}"
                self._cond.notify_all()
            return
        with self._cond:
            self._latest = msg
            self._received_at = now
            self._cond.notify_all()

    def _wait_after(self, k: int) -> p.StateMessage:
        deadline = time.monotonic() + self.timeout
        with self._cond:
            while True:
                if self._error is not None:
                    raise RigError(self._error)
                if self._latest is not None and self._latest.k > k:
                    return self._latest
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise RigOffline(f"rig {self.rig_id} offline (no state for {self.timeout:.1f} s)")
                self._cond.wait(remaining)

    def command(self, cmd: str, **args: Any) -> dict[str, Any]:
        return self._query("control", {"cmd": cmd, **args})

    def go_safe(self) -> None:
        self.command("safe")

    def go_safe_quietly(self) -> None:
        """Best effort, for when the rig may already be gone."""
        if self.realtime is not None:
            self.realtime.leave()
        with contextlib.suppress(Exception):  # nothing more can be done for a rig that is gone
            self._session.get(self.keys["control"], payload=p.encode_json({"cmd": "safe"}), timeout=0.2)

    # --- Plant ---------------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, state: np.ndarray | None = None) -> np.ndarray:
        if self.realtime is not None:
            self.realtime.enter()
        if state is not None and self.teleport:
            self.command("prepare", state=[float(v) for v in state])
        elif state is None and self.spec.name != "pendulum":
            self.command("prepare")  # a new shot, or a new random start
        self.command("start")
        msg = self._wait_after(self._latest.k if self._latest is not None else -1)
        self._k, self._x = msg.k, msg.state
        if self.spec.name == "pendulum" and not self.teleport:
            if state is None:
                # the paper's way to random starts on the real rig: ±u_max for random intervals
                for u in random_excitation(rng, ts=self.spec.ts):
                    self._drive(np.array([u]))
            else:
                reacher = PendulumReacher(target=(float(state[0]), float(state[1])))
                for _ in range(int(10 / self.spec.ts)):
                    if reacher.reached(self._x):
                        break
                    self._drive(np.array([reacher.action(self._x)]))
        self._start_trial_stats()
        return self._x.copy()

    def _drive(self, u: np.ndarray) -> p.StateMessage:
        self._pub.put(p.encode_action(self._k, u))
        msg = self._wait_after(self._k)
        self._k, self._x = msg.k, msg.state
        return msg

    def step(self, u: np.ndarray) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        x = self._x
        received = self._received_at
        sent = time.monotonic()
        self._pub.put(p.encode_action(self._k, u))
        self._latencies.append(sent - received)
        with self._cond:
            if self._latest is not None and self._latest.k > self._k:
                self._note_missed(1, self._latest.rig_time)  # the next state came before the action went out
        msg = self._wait_after(self._k)
        if msg.k > self._k + 1:
            self._note_missed(msg.k - self._k - 1, msg.rig_time)
        self._arrivals.append(self._received_at)
        if msg.flags & p.FLAG_RIG_OVERRUN:
            self._overruns += 1
        self._k, self._x = msg.k, msg.state
        reward = -float(x @ (self.spec.reward_state_weights * x) + u @ (self.spec.reward_action_weights * u))
        terminated = bool(msg.flags & p.FLAG_TRIAL_ENDED)
        return msg.state.copy(), reward, terminated, {"outcome": msg.outcome, "flags": msg.flags, "k": msg.k}

    def _start_trial_stats(self) -> None:
        self._latencies: list[float] = []
        self._arrivals: list[float] = []
        self._missed = 0
        self._missed_at: list[float] = []  # rig time of the state that showed each miss
        self._overruns = 0

    def _note_missed(self, count: int, rig_time: float) -> None:
        self._missed += count
        if len(self._missed_at) < self.MISSED_TIMES_KEPT:
            self._missed_at.append(round(rig_time, 4))

    def finish_trial(self) -> dict[str, Any]:
        """Put the rig in safe mode and return the trial's timing statistics."""
        self.go_safe()
        if self.realtime is not None:
            self.realtime.leave()
        lat = np.array(self._latencies) * 1000
        periods = np.diff(np.array(self._arrivals)) * 1000 if len(self._arrivals) > 1 else np.zeros(0)
        ts_ms = self.spec.ts * 1000
        return {
            "samples": len(self._latencies),
            "latency_ms_p50": float(np.percentile(lat, 50)) if lat.size else None,
            "latency_ms_p99": float(np.percentile(lat, 99)) if lat.size else None,
            "latency_ms_max": float(lat.max()) if lat.size else None,
            "period_ms_mean": float(periods.mean()) if periods.size else None,
            "jitter_ms_std": float(periods.std()) if periods.size else None,
            "jitter_ms_max": float(np.abs(periods - ts_ms).max()) if periods.size else None,
            "missed_deadlines": int(self._missed),
            "missed_at_rig_time": list(self._missed_at),
            "rig_overruns": int(self._overruns),
        }

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()
