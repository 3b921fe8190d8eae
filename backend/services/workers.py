"""Learner workers: one spawned process per running session, a pool sized to the CPU count, a queue for
the rest. Workers write their own records (one writer per process, WAL lets them share the file) and send
event summaries back over a multiprocessing queue; a monitor thread fans them out to the hub and notices
workers that die. ``backend.services.ray_pool.RayPool`` runs simulated sessions on a Ray cluster instead,
through the same queue and monitor (``_launch`` and ``_has_room`` are what it changes)."""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue as queue_mod
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from backend.lifecycle import lifecycle
from backend.services.hub import EventHub
from backend.services.worker_process import RigLink, worker_main
from storage import NotFoundError, Repository

Message = tuple[str, int, dict[str, Any]]
log = logging.getLogger(__name__)


class Flag(Protocol):
    """A pause or stop signal to one worker (a multiprocessing event, or a message to a Ray actor)."""

    def set(self) -> None: ...

    def is_set(self) -> bool: ...


class Worker(Protocol):
    """What runs one session: a local process, or a lab thread that drives a Ray actor."""

    @property
    def pid(self) -> int | None: ...

    @property
    def exitcode(self) -> int | None: ...

    def is_alive(self) -> bool: ...

    def join(self, timeout: float | None = None) -> None: ...

    def terminate(self) -> None: ...


@dataclass
class _Running:
    process: Worker
    pause: Flag
    stop: Flag
    experiment_id: int | None
    source: str = "simulated"
    requeue: Callable[[], bool] = lambda: False
    """After it ended: whether the session goes back in the queue (its Ray node was lost)."""
    placement: dict[str, Any] | None = None
    """Where it runs: executor, host, node."""


class WorkerPool:
    def __init__(
        self,
        db_path: Path,
        repo: Repository,
        hub: EventHub,
        size: int | None = None,
        link: RigLink | None = None,
    ) -> None:
        self.db_path = db_path
        self.link = link or RigLink()
        self.repo = repo
        self.hub = hub
        self.size = size or os.cpu_count() or 1
        self._ctx = mp.get_context("spawn")
        # One BLAS thread per worker (spawned children inherit the environment): the pool already runs a
        # worker per core, and BLAS threads of different workers spinning for each other made LSPI ~10x slower.
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        self._events: Any = self._ctx.Queue()
        self._running: dict[int, _Running] = {}
        self._waiting: deque[int] = deque()
        self._resubmit: set[int] = set()
        self._origins: dict[int, tuple[str, int | None]] = {}
        self.on_state: Callable[[int, list[float]], None] | None = None
        self._lock = threading.Lock()
        self._closing = False
        self._monitor = threading.Thread(target=self._monitor_loop, name="erlab-worker-monitor", daemon=True)
        self._monitor.start()

    # --- commands ----------------------------------------------------------------------------------
    def submit(self, session_id: int) -> str:
        """Queue a session to run; it starts when a worker slot is free. Returns 'queued'."""
        with self._lock:
            if session_id in self._waiting:
                return "queued"
            running = self._running.get(session_id)
            if running is not None:
                winding_down = running.pause.is_set() or running.stop.is_set()
                if not winding_down:
                    try:
                        winding_down = self.repo.get_session(session_id).status not in ("running", "queued")
                    except NotFoundError:
                        return "running"
                if not winding_down:
                    return "running"
                # resumed while its last worker is still winding down: run again once that one has ended
                self._resubmit.add(session_id)
            else:
                self._waiting.append(session_id)
        self.repo.set_status(session_id, "queued")
        self._publish("status", session_id, {"status": "queued"})
        self._start_waiting()
        return "queued"

    def pause(self, session_id: int, *, paused_by: str = "user", reason: str | None = None) -> bool:
        return self._signal(session_id, "pause", paused_by=paused_by, reason=reason)

    def stop(self, session_id: int) -> bool:
        return self._signal(session_id, "stop")

    def running_on(self, source: str) -> int | None:
        """The session whose worker drives this rig source now, or None."""
        with self._lock:
            return next((sid for sid, r in self._running.items() if r.source == source), None)

    def waiting_for(self, source: str) -> list[int]:
        """Queued sessions that will run on this rig source."""
        with self._lock:
            waiting = list(self._waiting)
        out = []
        for sid in waiting:
            try:
                if self.repo.get_session(sid).source == source:
                    out.append(sid)
            except NotFoundError:
                continue
        return out

    def publish_status(self, session_id: int, status: str, **data: Any) -> None:
        self._publish("status", session_id, {"status": status, **data})

    def _signal(
        self, session_id: int, which: str, *, paused_by: str = "user", reason: str | None = None
    ) -> bool:
        with self._lock:
            if session_id in self._waiting:
                self._waiting.remove(session_id)
                dequeued = True
            else:
                dequeued = False
            running = self._running.get(session_id)
        if dequeued:
            if which == "pause":
                self.repo.set_status(session_id, "paused", error=reason, paused_by=paused_by)
                self._publish(
                    "status", session_id, {"status": "paused", "paused_by": paused_by, "error": reason}
                )
            else:
                self.repo.set_status(session_id, "stopped")
                self._publish("status", session_id, {"status": "stopped"})
            return True
        if running is None:
            return False
        getattr(running, which).set()
        return True

    def wait_ended(self, session_id: int, timeout: float) -> bool:
        """Wait until a session's worker has ended and been reaped (a stopped one finishes its step first);
        True when no worker is left for it."""
        deadline = time.monotonic() + timeout
        with self._lock:
            running = self._running.get(session_id)
        if running is not None:
            running.process.join(timeout)
        while self.is_active(session_id):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def is_active(self, session_id: int) -> bool:
        with self._lock:
            return session_id in self._running or session_id in self._waiting

    def state(self) -> dict[str, Any]:
        with self._lock:
            return {
                "size": self.size,
                "running": sorted(self._running),
                "queued": list(self._waiting),
                "pids": {str(sid): r.process.pid for sid, r in self._running.items()},
            }

    # --- machinery ---------------------------------------------------------------------------------
    def _start_waiting(self) -> None:
        while True:
            with self._lock:
                if self._closing or not self._waiting or not self._any_room():
                    return
                busy_rigs = {r.source for r in self._running.values() if r.source.startswith("rig:")}
                session_id, experiment_id, source = -1, None, ""
                # first in line whose rig (if any) is free: one controller per rig, ever
                for candidate in list(self._waiting):
                    origin = self._origin(candidate)
                    if origin is None:
                        self._waiting.remove(candidate)
                        continue
                    if origin[0] in busy_rigs or not self._has_room(origin[0]):
                        continue
                    session_id, (source, experiment_id) = candidate, origin
                    self._waiting.remove(candidate)
                    self._origins.pop(candidate, None)
                    break
                if session_id < 0:
                    return
                # started under the lock, so the monitor never sees an entry whose worker has not started
                self._running[session_id] = self._launch(session_id, experiment_id, source)

    def _origin(self, session_id: int) -> tuple[str, int | None] | None:
        """A queued session's (source, experiment id), read once (a long queue is looked through often),
        or None when it was deleted."""
        if session_id not in self._origins:
            try:
                rec = self.repo.get_session(session_id)
            except NotFoundError:
                return None
            self._origins[session_id] = (rec.source, rec.experiment_id)
        return self._origins[session_id]

    def _has_room(self, source: str) -> bool:
        """Whether a session from ``source`` may start now (called under the lock)."""
        return len(self._running) < self.size

    def _any_room(self) -> bool:
        """Whether any session may start now: the queue is not looked through when none can."""
        return len(self._running) < self.size

    def _launch(self, session_id: int, experiment_id: int | None, source: str) -> _Running:
        """Start the worker of one session (called under the lock)."""
        pause, stop = self._ctx.Event(), self._ctx.Event()
        process = self._ctx.Process(
            target=worker_main,
            args=(str(self.db_path), session_id, pause, stop, self._events, self.link),
            name=f"erlab-session-{session_id}",
            daemon=True,
        )
        process.start()
        placement = {"executor": "local", "host": socket.gethostname(), "pid": process.pid}
        return _Running(process, pause, stop, experiment_id, source, placement=placement)

    def placement(self, session_id: int) -> dict[str, Any] | None:
        """Where a running session runs (executor, host, and the Ray node or the local pid), or None."""
        with self._lock:
            running = self._running.get(session_id)
            return None if running is None or running.placement is None else dict(running.placement)

    def _publish(self, kind: str, session_id: int, data: dict[str, Any]) -> None:
        if kind == "status":
            lifecycle(
                f"session.{data.get('status')}",
                level="error" if data.get("status") == "failed" else "info",
                session=session_id,
                paused_by=data.get("paused_by"),
                reason=data.get("error"),
                safe_ms=data.get("safe_ms"),
            )
        if kind == "state" and self.on_state is not None:
            with contextlib.suppress(Exception):  # the 3D view must never disturb the pool
                self.on_state(session_id, data["x"])
        message = {"type": kind, "session": session_id, **data}
        self.hub.publish(f"session:{session_id}", message)
        with self._lock:
            running = self._running.get(session_id)
        experiment_id = running.experiment_id if running else None
        if experiment_id is None and kind == "status":
            try:
                experiment_id = self.repo.get_session(session_id).experiment_id
            except NotFoundError:
                experiment_id = None
        if experiment_id is not None:
            self.hub.publish(f"experiment:{experiment_id}", message)

    def _monitor_loop(self) -> None:
        while True:
            try:
                if not self._monitor_once():
                    return
            except Exception:  # the monitor must outlive any one bad event or worker
                log.exception("worker monitor")

    def _monitor_once(self) -> bool:
        """One round: forward an event or reap ended workers. False when the pool is closed and idle."""
        try:
            kind, session_id, data = self._events.get(timeout=0.05)
            self._publish(kind, session_id, data)
            return True
        except queue_mod.Empty:
            pass
        except (EOFError, OSError):
            return False
        self._reap()
        return not (self._closing and not self._running)

    def _reap(self) -> None:
        with self._lock:
            done = [(sid, r) for sid, r in self._running.items() if not r.process.is_alive()]
        for session_id, running in done:
            running.process.join()
            # drain what the worker sent before it ended, so the final status is published in order
            while True:
                try:
                    kind, sid, data = self._events.get_nowait()
                except queue_mod.Empty:
                    break
                self._publish(kind, sid, data)
            code = running.process.exitcode
            with self._lock:
                self._running.pop(session_id, None)
                if session_id in self._resubmit or running.requeue():
                    self._resubmit.discard(session_id)
                    self._waiting.append(session_id)
                    resubmitted = True
                else:
                    resubmitted = False
            if resubmitted:
                self.repo.set_status(session_id, "queued")
                self._publish("status", session_id, {"status": "queued"})
            if code != 0:
                try:
                    status = self.repo.get_session(session_id).status
                except NotFoundError:
                    status = None
                if status in ("running", "queued"):
                    reason = f"worker process ended with {'signal ' + str(-code) if code and code < 0 else 'exit code ' + str(code)}"
                    self.repo.set_status(session_id, "failed", error=reason)
                    self._publish("status", session_id, {"status": "failed", "error": reason})
        if done:
            self._start_waiting()

    def shutdown(self, timeout: float = 30.0) -> None:
        """Ask every worker to stop after its current step, wait, then end the stragglers."""
        with self._lock:
            self._closing = True
            waiting = list(self._waiting)
            self._waiting.clear()
            running = list(self._running.items())
        for session_id in waiting:
            self.repo.set_status(session_id, "interrupted")
        for _, r in running:
            r.pause.set()
        deadline = time.monotonic() + timeout
        for _, r in running:
            r.process.join(max(0.0, deadline - time.monotonic()))
            if r.process.is_alive():
                r.process.terminate()
                r.process.join(5)
        self._monitor.join(5)
        for session_id, _ in running:
            try:
                if self.repo.get_session(session_id).status in ("running", "paused"):
                    self.repo.set_status(session_id, "interrupted")
            except NotFoundError:
                pass
