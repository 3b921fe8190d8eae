"""The lab side of a rig: a ``Plant`` (learners.plant) that drives a rig over Zenoh in real time.

Each ``step`` publishes the action for the latest state and waits for the next one; the learner computes
the next action as soon as a state arrives, so the control loop answers within the sample period while
learning itself only runs between trials, with the rig holding safe. Trials start as on the paper's real
pendulum (IV-A3): from a state reached by applying ±u_max for random intervals, or — for evaluation — from
a state of X0 reached with a heuristic controller (``PendulumReacher``); a rig that can teleport may be
placed there instead.

Safety is layered: every command and action first checks the session's ``halt`` (the lab's emergency
stop), and the rig itself latches safe on ``estop`` and refuses to start until ``arm`` — which this class
sends once, when a worker opens the rig for a session a user started or resumed. A state that shows the rig
safe in the middle of a trial (its watchdog fired, or it stopped by itself) ends the trial as a fault: the
loop keeps its samples but does not learn from them, and the worker pauses the session with the reason."""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Any, Protocol

import numpy as np
import zenoh

import plants
from backend.rigs import protocol as p
from backend.rigs.info import info_problem
from backend.rigs.instances import distinct, rig_instances
from backend.rigs.realtime import RealtimeScheduling
from backend.rigs.timing import CounterJump, TrialTiming
from learners.plant import Plant


class RigError(RuntimeError):
    """The rig broke the protocol: the session fails with the reason."""


class RigOffline(RigError):  # noqa: N818 (it reads as the state it reports)
    """The rig stopped answering (no state within the timeout): the session pauses and resumes by itself
    when the rig is back."""


class RigHold(RigError):  # noqa: N818
    """The rig refused a command, went safe, or timing broke down: the session pauses with the reason and
    waits for a user's resume."""


class RigConflict(RigHold):
    """Two rigs answer for one id: the session pauses until one goes away, then resumes by itself."""


class Halted(Exception):  # noqa: N818
    """The session was stopped: nothing more may be sent to the rig for it."""


class HaltFlag(Protocol):
    def is_set(self) -> bool: ...


SAFE_COMMANDS = ("safe", "estop", "stop", "status")
"""Commands that never move the plant, and so are sent even after a halt."""


class RemotePlant(Plant):
    """A rig over Zenoh as the learner loop's ``Plant``: one trial at a time, in real time."""

    def __init__(
        self,
        session: zenoh.Session,
        rig_id: str,
        *,
        prefix: str = p.DEFAULT_PREFIX,
        timeout: float = 1.0,
        teleport: bool = False,
        realtime: RealtimeScheduling | None = None,
        halt: HaltFlag | None = None,
        missed_limit: float = 0.05,
    ) -> None:
        self.rig_id = rig_id
        self.keys = p.keys(rig_id, prefix)
        self._session = session
        self.timeout = timeout
        self.teleport = teleport
        self.realtime = realtime
        """Real-time scheduling while a trial runs (from reset to finish_trial); batch work stays normal."""
        self.halt = halt
        self.missed_limit = missed_limit
        """The fraction of a trial's samples whose deadline may be missed before the session pauses."""
        self.pending_hold: str | None = None
        """Set when a trial or evaluation rollout broke the timing limit: the worker pauses after the step
        (and clears it before the next)."""
        # A session that has just connected learns the rig's declarations a moment later: retry briefly.
        deadline = time.monotonic() + 3 * timeout
        while True:
            answers = rig_instances(session, self.keys["info"], timeout * 3)
            if answers or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        if not answers:
            raise RigOffline(f"rig {rig_id} offline")
        if distinct(answers) > 1:
            raise RigConflict(f"rig {rig_id} conflict: {distinct(answers)} rigs answer for this id")
        self.info = answers[0]
        version = self.info.get("protocol")
        if version not in p.SUPPORTED_VERSIONS:
            raise RigError(
                f"rig {rig_id} speaks protocol version {version}, this lab speaks {list(p.SUPPORTED_VERSIONS)}"
            )
        problem = info_problem(rig_id, self.info)
        if problem is not None:
            raise RigError(f"rig {rig_id} is invalid: {problem}")
        self.version: int = int(version)
        self.instance: int | None = p.parse_instance(self.info.get("instance")) if self.version >= 3 else None
        """The rig instance this session is bound to (protocol 3): states from any other are a twin's, and
        every action and command names it, so that no other instance acts on them."""
        self.spec = plants.spec(str(self.info.get("plant")))
        self.can_teleport = bool(self.info.get("can_teleport", False))
        if teleport and not self.can_teleport:
            raise RigHold(f"rig {rig_id} cannot teleport (its info says can_teleport: false)")
        self.verified = self.version >= 2
        """Version 2 rigs report the action they applied; a version 1 rig's actions are the lab's word."""
        self._cond = threading.Condition()
        self._latest: p.StateMessage | None = None
        self._received_at = 0.0
        self._error: RigError | None = None
        self._sub = session.declare_subscriber(self.keys["state"], self._on_state)
        # the rig's camera (a goalkeeper's): the newest JPEG, shown by the dashboard; not a control input
        self._frame: bytes | None = None
        self._camera = (
            session.declare_subscriber(self.keys["camera"], self._on_camera) if self.spec.has_camera else None
        )
        self._pub = session.declare_publisher(self.keys["action"])
        # A client's publisher drops its puts until the router has told it of a matching subscriber: wait for
        # the rig's, or the first actions of a trial would be lost and its watchdog fire.
        deadline = time.monotonic() + 3 * timeout
        while not self._pub.matching_status.matching:  # type: ignore[attr-defined]  # (the stub says bool)
            if time.monotonic() > deadline:
                raise RigOffline(f"rig {rig_id} offline: no subscriber for its actions is known to this lab")
            time.sleep(0.01)
        self._k = 0
        self._tau = 0
        """Transitions of the running trial so far."""
        self._rig_time = 0.0
        self._x = np.zeros(self.spec.state_dim)
        self._action_flags = 0
        self._rig_missed_at_start: Any = None
        self._watchdog_fired = False
        self._in_trial = False
        self._evaluating = False
        self._start_trial_stats()

    # --- wire ----------------------------------------------------------------------------------------
    def _check_halt(self) -> None:
        if self.halt is not None and self.halt.is_set():
            raise Halted(f"session stopped: nothing more is sent to rig {self.rig_id}")

    def _query(self, payload: dict[str, Any]) -> dict[str, Any]:
        if self.instance is not None:
            payload = {**payload, "instance": p.instance_hex(self.instance)}
        # every rig answering for the id replies (a twin refuses a command naming another instance): two
        # repliers are a conflict, whatever they answered
        replies = list(
            self._session.get(
                self.keys["control"],
                payload=p.encode_json(payload),
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=self.timeout * 3,
            )
        )
        repliers = {str(r.replier_id.zid) for r in replies if r.replier_id is not None}
        if len(repliers) > 1:
            raise RigConflict(f"rig {self.rig_id} conflict: {len(repliers)} rigs answer for this id")
        for reply in replies:
            if reply.ok is None:
                err = reply.err
                text = err.payload.to_bytes().decode(errors="replace") if err is not None else "error"
                with contextlib.suppress(p.ProtocolError):
                    decoded = p.decode_json(text.encode())
                    if isinstance(decoded, dict) and "error" in decoded:
                        text = str(decoded["error"])
                raise RigHold(f"rig {self.rig_id} refused {payload.get('cmd')}: {text}")
            answer = p.decode_json(reply.ok.payload.to_bytes())
            if not isinstance(answer, dict):
                raise RigError(f"rig {self.rig_id}: malformed reply {answer!r}")
            return answer
        raise RigOffline(f"rig {self.rig_id} offline (no reply to {payload.get('cmd')})")

    def _on_camera(self, sample: zenoh.Sample) -> None:
        with contextlib.suppress(p.ProtocolError):  # a malformed frame is dropped: the camera only informs
            _k, _t, jpeg = p.decode_camera(sample.payload.to_bytes())
            self._frame = jpeg

    def _on_state(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        try:
            msg = p.decode_state(sample.payload.to_bytes(), self.spec.state_dim, self.spec.action_dim)
        except p.ProtocolError as exc:
            with self._cond:
                self._error = RigError(f"rig {self.rig_id} sent a malformed state: {exc}")
                self._cond.notify_all()
            return
        with self._cond:
            if self.instance is not None and msg.instance != self.instance:
                # protocol 3: a state from another instance of this id is a twin's, whatever its counter; it
                # is never taken for the bound rig's
                if self._error is None:
                    self._error = RigConflict(
                        f"rig {self.rig_id} conflict: a second rig (instance {p.instance_hex(msg.instance or 0)}) "
                        f"publishes under this id beside the session's (instance {p.instance_hex(self.instance)})"
                    )
                self._cond.notify_all()
                return
            if self._latest is not None and msg.k <= self._latest.k and self._error is None:
                # one rig's k only grows: a k that repeats or goes back is a second rig with this id
                # (or one that restarted under the lab's feet); either way the trial cannot go on
                self._error = RigConflict(
                    f"rig {self.rig_id} conflict: its sample counter went from {self._latest.k} to {msg.k} "
                    "(two rigs answering for one id, or a rig restart)"
                )
            if msg.flags & p.FLAG_WATCHDOG:
                self._watchdog_fired = True  # flagged on one state only: the latest may just say safe
            self._latest = msg
            self._received_at = now
            self._cond.notify_all()

    def _wait_after(self, k: int) -> p.StateMessage:
        deadline = time.monotonic() + self.timeout
        with self._cond:
            while True:
                if self._error is not None:
                    raise self._error
                if self._latest is not None and self._latest.k > k:
                    return self._latest
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise RigOffline(f"rig {self.rig_id} offline (no state for {self.timeout:.1f} s)")
                self._cond.wait(remaining)

    def command(self, cmd: str, **args: Any) -> dict[str, Any]:
        if cmd not in SAFE_COMMANDS:
            self._check_halt()
        return self._query({"cmd": cmd, **args})

    def arm(self) -> None:
        """Release the rig's emergency-stop latch for this session (version 2 rigs latch; v1 rigs do not)."""
        if self.version < 2:
            return
        self.command("arm")
        if self.halt is not None and self.halt.is_set():
            # the stop came while the arm was on its way: latch again, so the stop stays final
            self.go_safe_quietly(latch=True)
            self._check_halt()

    def go_safe(self) -> None:
        self.command("safe")

    def go_safe_quietly(self, *, latch: bool = False) -> None:
        """Best effort, for when the rig may already be gone."""
        if self.realtime is not None:
            self.realtime.leave()
        cmd = "estop" if latch and self.version >= 2 else "safe"
        with contextlib.suppress(Exception):  # nothing more can be done for a rig that is gone
            list(self._session.get(self.keys["control"], payload=p.encode_json({"cmd": cmd}), timeout=0.2))

    def _publish(self, u: np.ndarray) -> None:
        self._check_halt()
        self._pub.put(
            p.encode_action(self._k, u, self._action_flags, version=self.version, instance=self.instance or 0)
        )

    def _safe_reason(self, msg: p.StateMessage) -> str | None:
        """Why a state shows the rig not running a trial it should be running, or None."""
        if msg.flags & (p.FLAG_TRIAL_RUNNING | p.FLAG_TRIAL_ENDED):
            return None
        if msg.flags & p.FLAG_LATCHED:
            return f"rig {self.rig_id} is latched by an emergency stop"
        if msg.flags & p.FLAG_WATCHDOG or self._watchdog_fired:
            return f"rig {self.rig_id} watchdog fired: no action for {self.info.get('watchdog', '?')} samples"
        return f"rig {self.rig_id} went safe by itself (flags {msg.flags})"

    # --- Plant ---------------------------------------------------------------------------------------
    def _check_alone(self) -> None:
        """Before each trial: one instance answers for the id. A twin that publishes no states (or whose
        counter runs above the rig's) shows here, and the session pauses as a conflict, not as something
        else; with protocol 3 it could not have acted on the session's commands or actions anyway."""
        answers = rig_instances(self._session, self.keys["info"], self.timeout)
        if distinct(answers) > 1:
            raise RigConflict(f"rig {self.rig_id} conflict: {distinct(answers)} rigs answer for this id")
        with self._cond:
            if self._error is not None:
                raise self._error

    def reset(self, rng: np.random.Generator, state: np.ndarray | None = None) -> np.ndarray:
        self._check_halt()
        self._check_alone()
        if self.realtime is not None:
            self.realtime.enter()
        self._evaluating = state is not None
        place = state is not None and self.teleport and self.can_teleport
        if place:
            assert state is not None
            self.command("prepare", state=[float(v) for v in state])
        elif self.spec.rig_start is None:
            self.command("prepare")  # a new shot, or a new random start: the rig's own procedure
        reply = self.command("start")
        self._watchdog_fired = False
        self._rig_missed_at_start = reply.get("missed")
        msg = self._wait_after(max(int(reply.get("k", -1)), self._latest.k if self._latest else -1))
        self._k, self._x, self._rig_time = msg.k, msg.state, msg.rig_time
        self._in_trial = True
        starts = self.spec.rig_start
        if starts is not None and not place:
            self._action_flags = p.ACTION_DRIVE
            if state is None:
                # the paper's way to random starts on the real rig (the pendulum's: ±u_max for random intervals)
                for u in starts.excitation(rng, ts=self.spec.ts):
                    self._drive(np.array([u]))
            else:
                reacher = starts.reacher(state)
                for _ in range(int(10 / self.spec.ts)):
                    if reacher.reached(self._x):
                        break
                    self._drive(np.array([reacher.action(self._x)]))
        self._action_flags = p.ACTION_EVALUATION if self._evaluating else 0
        self._start_trial_stats()
        return self._x.copy()

    def _drive(self, u: np.ndarray) -> p.StateMessage:
        self._publish(u)
        msg = self._wait_after(self._k)
        reason = self._safe_reason(msg)
        if reason is not None:
            raise RigHold(f"{reason} while the lab drove it to a start")
        self._k, self._x, self._rig_time = msg.k, msg.state, msg.rig_time
        return msg

    def step(self, u: np.ndarray) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        x, rig_time = self._x, self._rig_time
        received = self._received_at
        sent = time.monotonic()
        self._publish(u)
        with self._cond:
            newer = self._latest if self._latest is not None and self._latest.k > self._k else None
        self._timing.answered(
            sent - received,
            next_state_came_first=newer is not None,
            rig_time=0.0 if newer is None else newer.rig_time,
        )
        msg = self._wait_after(self._k)
        tau, self._tau = self._tau, self._tau + 1
        jump: str | None = None
        try:
            broken = self._timing.transition(tau, self._k, msg.k, rig_time, msg.rig_time)
        except CounterJump as exc:
            broken, jump = str(exc), f"rig {self.rig_id}: {exc}"
        self._timing.arrivals.append(self._received_at)
        if msg.flags & p.FLAG_RIG_OVERRUN:
            self._timing.overruns += 1
        self._k, self._x, self._rig_time = msg.k, msg.state, msg.rig_time
        applied = msg.applied if msg.applied is not None else u
        if msg.applied is not None and not np.array_equal(msg.applied, u):
            self._timing.applied_differs += 1
        # the reward of the transition the plant really made: the action it applied, not the one sent
        reward = float(self.spec.reward(x, applied))
        terminated = bool(msg.flags & p.FLAG_TRIAL_ENDED)
        info: dict[str, Any] = {"outcome": msg.outcome, "flags": msg.flags, "k": msg.k}
        frame, self._frame = self._frame, None
        if frame is not None:
            info["frame_jpeg"] = frame
            info["ball_visible"] = bool(msg.flags & p.FLAG_BALL_VISIBLE)
        if msg.applied is not None:
            info["applied"] = msg.applied.copy()
        if broken is not None:
            info["broken"] = broken  # stored, kept out of replay
        fault = self._safe_reason(msg) or jump  # the rig's own word on why first (its watchdog fired)
        if fault is not None:
            if self._evaluating:
                raise RigHold(f"{fault} during an evaluation rollout")
            info["fault"] = fault
            terminated = True
        return msg.state.copy(), reward, terminated, info

    def _start_trial_stats(self) -> None:
        watchdog = self.info.get("watchdog")
        jump_limit = int(watchdog) if isinstance(watchdog, int) and watchdog >= 1 else 10
        self._timing = TrialTiming(ts=self.spec.ts, jump_limit=max(2, jump_limit))
        self._tau = 0

    def finish_trial(self) -> dict[str, Any]:
        """Put the rig in safe mode and return the trial's timing statistics."""
        self._in_trial = False
        status = self.command("safe")
        if self.realtime is not None:
            self.realtime.leave()
        record = self._timing.summary(
            rig_late_actions=_delta(status.get("missed"), self._rig_missed_at_start), verified=self.verified
        )
        what = "an evaluation rollout" if self._evaluating else "the trial"
        over = TrialTiming.over_limit(record, self.missed_limit, what)
        if over is not None:
            self.pending_hold = f"rig {self.rig_id}: {over}"
        return record

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()
        if self._camera is not None:
            self._camera.undeclare()


def _delta(now: Any, then: Any) -> int | None:
    return int(now) - int(then) if isinstance(now, int) and isinstance(then, int) else None
