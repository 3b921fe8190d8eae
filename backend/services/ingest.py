"""How the steps of sessions that run elsewhere (Ray nodes) reach the lab's one SQLite file, with
backpressure end to end and a report of the load.

- **Where the session runs**, a ``StepOutbox``: each step arrives already in the storage layout
  (``storage.steps``: the node encodes, the lab decodes nothing), with the short notices the lab publishes
  for it. The outbox is bounded (``OUTBOX_BYTES``): when it is full the session waits before its next step
  (its time waiting is counted and reported), so a lab that falls behind slows its sessions down instead of
  letting their backlog grow in the nodes' memory. Nothing is dropped but the live feed (state frames,
  stage progress: only the latest ``MESSAGE_BACKLOG`` are kept).
- **In the lab**, ``Ingest.commit``: one drain of one session — at most ``DRAIN_BYTES`` of steps — goes to
  the writer as one job, which groups it with the other sessions' into one transaction (``storage.writer``);
  the drain's thread waits for the commit before it drains again, so the lab holds at most one drain per
  session: its memory is bounded by sessions × ``DRAIN_BYTES``. ``Ingest.report`` tells the load (steps/s
  committed, commit latency, lag, sessions waiting), ``/api/health`` and the dashboard show it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from storage import Repository
from storage.steps import StepRows

OUTBOX_BYTES = 2 * 2**20
"""Bytes of steps a session's outbox holds before the session waits (~100 pendulum steps)."""
DRAIN_BYTES = 512 * 2**10
"""Bytes of steps one drain takes at most (at least one step): what the lab holds per session."""
MESSAGE_BACKLOG = 64
"""Live-feed messages kept while the lab drains slowly (the oldest go first: a view wants the latest)."""
WINDOW_SECONDS = 10.0
"""The window of the steps/s the report gives."""
LATENCIES_KEPT = 2000
"""Commit latencies the report's percentiles are taken over (the latest)."""

SNAPSHOT_EVERY_STEPS = 10
SNAPSHOT_EVERY_SECONDS = 1.0
"""A session on a node sends a snapshot with its step when SNAPSHOT_EVERY_STEPS steps or
SNAPSHOT_EVERY_SECONDS seconds have passed since its last one, and always with its last step (finished,
paused or stopped): a resume after a lost node collects again at most the steps of one second or of 9
steps (bit-exact all the same); a snapshot with every step was a quarter of the commit cost."""
DRAIN_WAIT = 0.2
"""Seconds a drain waits for a session's first item."""
DRAIN_GATHER = 0.25
"""Seconds a drain collects items after the first: each call costs the session's node some CPU."""
Notice = tuple[str, dict[str, Any]]
"""(kind, data) as the lab's event hub publishes it for the session."""


@dataclass
class SessionStep:
    """One step of a session: its rows, and what the lab publishes once they are committed."""

    rows: StepRows
    notices: list[Notice] = field(default_factory=list)


@dataclass
class Drained:
    """What one drain of a session's outbox hands the lab."""

    steps: list[SessionStep]
    messages: list[Notice]
    """The live feed since the last drain (published at once, not stored)."""
    oldest_age: float = 0.0
    """Seconds the oldest of ``steps`` waited in the outbox."""
    waited: float = 0.0
    """Seconds the session has waited for room in its outbox so far (all drains)."""
    waiting: bool = False
    """The session waits for room now."""
    backlog: int = 0
    """Steps left in the outbox after this drain."""


class StepOutbox:
    """A session's bounded outbox, where it runs: ``put_step`` waits while it is full."""

    def __init__(self, *, limit_bytes: int = OUTBOX_BYTES, drain_bytes: int = DRAIN_BYTES) -> None:
        self.limit_bytes, self.drain_bytes = limit_bytes, drain_bytes
        self._steps: deque[tuple[SessionStep, int, float]] = deque()
        self._messages: deque[Notice] = deque(maxlen=MESSAGE_BACKLOG)
        self._bytes = 0
        self._waited = 0.0
        self._waiting_since: float | None = None
        self._ended = False
        self._ready = threading.Condition()

    @property
    def held_bytes(self) -> int:
        with self._ready:
            return self._bytes

    def put_step(self, step: SessionStep) -> None:
        """Queue a step; while the outbox is full (and not empty: a step larger than the bound still
        goes), wait for the lab to drain it."""
        size = step.rows.nbytes
        with self._ready:
            if self._steps and self._bytes + size > self.limit_bytes:
                self._waiting_since = time.monotonic()
                self._ready.wait_for(lambda: not self._steps or self._bytes + size <= self.limit_bytes)
                self._waited += time.monotonic() - self._waiting_since
                self._waiting_since = None
            self._steps.append((step, size, time.monotonic()))
            self._bytes += size
            self._ready.notify_all()

    def put_message(self, kind: str, data: dict[str, Any]) -> None:
        """A live-feed message: never waits (a full feed drops its oldest)."""
        with self._ready:
            self._messages.append((kind, data))
            self._ready.notify_all()

    def end(self) -> None:
        """The session ended: a drain returns at once from now on."""
        with self._ready:
            self._ended = True
            self._ready.notify_all()

    def reset(self) -> None:
        with self._ready:
            self._steps.clear()
            self._messages.clear()
            self._bytes, self._waited, self._ended = 0, 0.0, False

    def drain(self, wait: float, gather: float = 0.0) -> Drained:
        """Up to ``drain_bytes`` of steps (at least one if any) and the live feed: waits up to ``wait``
        seconds for the first item, then ``gather`` seconds for more (or the end, or a full drain) — a
        session costs a few calls a second however many steps it makes."""
        with self._ready:
            if not self._steps and not self._messages:
                self._ready.wait(wait)
            if (self._steps or self._messages) and not self._ended and self._bytes < self.drain_bytes:
                # gather ends early when there is a drain's worth, when the session ended, or when it waits
                # for room (a small outbox must not hold it for the whole gather)
                self._ready.wait_for(
                    lambda: self._ended or self._bytes >= self.drain_bytes or self._waiting_since is not None,
                    gather,
                )
            now = time.monotonic()
            steps: list[SessionStep] = []
            taken = 0
            oldest = now - self._steps[0][2] if self._steps else 0.0
            while self._steps and (not steps or taken + self._steps[0][1] <= self.drain_bytes):
                step, size, _ = self._steps.popleft()
                steps.append(step)
                taken += size
            self._bytes -= taken
            messages = list(self._messages)
            self._messages.clear()
            waiting = self._waiting_since is not None
            waited = self._waited + (now - self._waiting_since if self._waiting_since is not None else 0.0)
            self._ready.notify_all()
            return Drained(steps, messages, oldest, waited, waiting, len(self._steps))


@dataclass
class _SessionLoad:
    lag: float = 0.0
    waiting: bool = False
    waited: float = 0.0
    backlog: int = 0


class Ingest:
    """The lab's side: commits drains into the repository (``commit``, from any number of threads at
    once) and publishes their notices: ``publish(session id, [(kind, data), …])``, once per drain (a queue
    operation per notice cost the lab a fifth of its ingest rate)."""

    def __init__(self, repo: Repository, publish: Callable[[int, list[Notice]], None]) -> None:
        self.repo, self.publish = repo, publish
        self._lock = threading.Lock()
        self._committed: deque[tuple[float, int]] = deque()  # (when, steps) within the window
        self._latencies: deque[float] = deque(maxlen=LATENCIES_KEPT)
        self._sessions: dict[int, _SessionLoad] = {}
        self._in_flight: dict[int, tuple[float, int]] = {}  # session -> (when its commit began, bytes)
        self.peak_in_flight_bytes = 0
        self.steps_total = 0

    def commit(self, session_id: int, epoch: int | None, drained: Drained) -> None:
        """Store a drain's steps (one job, grouped with other sessions'), then publish what they say.
        Raises what the repository raises (``FencedError``: another run owns the session; nothing of it
        was stored)."""
        if drained.messages:
            self.publish(session_id, drained.messages)
        load = self._load(session_id)
        load.waiting, load.waited, load.backlog = drained.waiting, drained.waited, drained.backlog
        if not drained.steps:
            load.lag = 0.0
            return
        began = time.monotonic()
        size = sum(s.rows.nbytes for s in drained.steps)
        with self._lock:
            self._in_flight[session_id] = (began, size)
            held = sum(b for _, b in self._in_flight.values())
            self.peak_in_flight_bytes = max(self.peak_in_flight_bytes, held)
        try:
            self.repo.add_steps(session_id, [s.rows for s in drained.steps], epoch=epoch)
        finally:
            with self._lock:
                self._in_flight.pop(session_id, None)
        done = time.monotonic()
        with self._lock:
            self._latencies.append(done - began)
            self._committed.append((done, len(drained.steps)))
            self.steps_total += len(drained.steps)
        load.lag = drained.oldest_age + (done - began)
        self.publish(session_id, [notice for step in drained.steps for notice in step.notices])

    def _load(self, session_id: int) -> _SessionLoad:
        with self._lock:
            return self._sessions.setdefault(session_id, _SessionLoad())

    def forget(self, session_id: int) -> None:
        """The session's run ended here."""
        with self._lock:
            self._sessions.pop(session_id, None)

    def session(self, session_id: int) -> dict[str, Any] | None:
        """The session's ingest now (None: it is not drained by this lab)."""
        with self._lock:
            load = self._sessions.get(session_id)
            flight = self._in_flight.get(session_id)
        if load is None:
            return None
        lag = max(load.lag, 0.0 if flight is None else time.monotonic() - flight[0])
        return {
            "lag_s": round(lag, 3),
            "waiting_for_lab": load.waiting,
            "waited_s": round(load.waited, 3),
            "backlog_steps": load.backlog,
        }

    def report(self) -> dict[str, Any]:
        """The lab's ingest load: steps/s committed over the last ``WINDOW_SECONDS``, commit latency
        percentiles (ms), the largest lag of any session (s), how many sessions wait for the lab, and what
        waits for the writer."""
        now = time.monotonic()
        with self._lock:
            while self._committed and now - self._committed[0][0] > WINDOW_SECONDS:
                self._committed.popleft()
            recent = sum(n for _, n in self._committed)
            latencies = np.array(self._latencies) if self._latencies else np.zeros(1)
            ids = list(self._sessions)
            held = sum(b for _, b in self._in_flight.values())
        loads = [self.session(sid) for sid in ids]
        present = [load for load in loads if load is not None]
        return {
            "steps_per_s": round(recent / WINDOW_SECONDS, 1),
            "steps_total": self.steps_total,
            "commit_ms_p50": round(float(np.percentile(latencies, 50)) * 1e3, 2),
            "commit_ms_p99": round(float(np.percentile(latencies, 99)) * 1e3, 2),
            "lag_s": max((load["lag_s"] for load in present), default=0.0),
            "sessions": len(present),
            "waiting_for_lab": sum(1 for load in present if load["waiting_for_lab"]),
            "writer_queue": self.repo.writer_queue,
            "in_flight_bytes": held,
        }


def drain_session(
    ingest: Ingest,
    session_id: int,
    epoch: int | None,
    drain: Callable[[float, float], Drained],
    finished: Callable[[], bool],
) -> None:
    """The lab's loop for one session that runs elsewhere: commit its drains until it has finished, then
    what is left in its outbox (in bounded drains). ``drain(wait, gather)`` is the remote call."""
    while True:
        ingest.commit(session_id, epoch, drain(DRAIN_WAIT, DRAIN_GATHER))
        if finished():
            break
    while True:
        last = drain(0.0, 0.0)
        ingest.commit(session_id, epoch, last)
        if not last.backlog:
            return
