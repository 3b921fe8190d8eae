"""Learner workers: one spawned process per running session, a pool sized to the CPU count, a queue for
the rest. ``backend.services.ray_pool.RayPool`` runs simulated sessions on a Ray cluster instead, through
the same queue and monitor (``_launch`` and ``_has_room`` are what it changes).

Who owns a session is a mechanism here, not a convention:

- every start or resume takes a new **run epoch** in the database (``Repository.begin_run``); the worker's
  every write carries it and a stale run's write is refused, so no crash can give a session two writers;
- each worker has **its own channel** (a pipe read by a thread of its own, ``worker_link``), so a worker
  killed mid-message breaks only its own, and its slot is freed when its process is gone, whatever state
  its channel is in;
- workers are **bound to the server's life** (a death signal and a lifeline pipe): none outlives a crash;
- a worker that died (a signal, the OOM killer, a storage or OS error) leaves its session **interrupted**
  with the reason, resumable bit-exact from its stored rows, and resumed once by the pool itself for a
  cause outside the session; ``failed`` is for what a resume would repeat (a configuration, a rig's data).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue as queue_mod
import signal
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from backend.lifecycle import lifecycle
from backend.services import provenance
from backend.services.camera_log import CameraLog
from backend.services.hub import EventHub
from backend.services.session_status import FINAL
from backend.services.worker_link import EXIT_ORPHANED, default_death_signal, read_channel
from backend.services.worker_process import (
    EXIT_DISK_FULL,
    EXIT_FENCED,
    EXIT_INFRASTRUCTURE,
    RigLink,
    WorkerJob,
    worker_main,
)
from storage import NotFoundError, Repository, StorageError, reserve

Message = tuple[str, int, dict[str, Any]]
BATCH = "batch"
"""The kind of a message that carries several: {"notices": [(kind, data), …]} of one session."""
log = logging.getLogger(__name__)
ROW_CHANGES = ("status", "trajectory", "evaluation")
"""The kinds of message that change a session's row in the run table: each is also published, as the
session's id, on the lab-wide topic ``sessions`` (the table's stream, backend/api/routes/stream.py)."""

AUTO_RESUMES = 1
"""How many times in a row the pool resumes a session by itself after its worker died for a cause outside
the session; after that it stays interrupted until a user resumes it."""
EXIT_GRACE = 10.0
"""Seconds a worker may take to exit after it reported its run's end before it is terminated (and, 5 s
later, killed): a process that said it is done must not hold its slot."""
STOP_GRACE = 5.0
"""Seconds a worker may take to end after a stop (it finishes its step cooperatively) before it is
terminated: a stop always ends the worker."""
KILL_AFTER = 3.0
"""Seconds after a termination before the lab kills a worker that still runs."""
STALL_SECONDS = 5.0
"""Sessions waiting this long while the pool has room for them make ``health`` say degraded."""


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
    epoch: int | None = None
    """The run epoch it writes under."""
    channel: threading.Thread | None = None
    """The thread that reads its own channel (local workers)."""
    lifeline: Any = None
    """The write end of its lifeline: held while it runs, closed when it has ended."""
    ended_at: float | None = None
    """When it reported its run's end (a final status, a pause): it should exit soon after."""
    stop_at: float | None = None
    """When a stop was asked for: the worker must end within ``STOP_GRACE`` seconds."""
    signalled: list[str] = field(default_factory=list)
    """How the pool ended it when it would not end by itself: 'terminated', 'killed'."""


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
        # what the workers' channel readers (and the Ray drains) hand over: in this process only, so no
        # worker, dead or alive, holds a lock of it
        self._events: queue_mod.Queue[Message] = queue_mod.Queue()
        self._running: dict[int, _Running] = {}
        self._waiting: deque[int] = deque()
        self._resubmit: set[int] = set()
        self._origins: dict[int, tuple[str, int | None]] = {}
        self._auto_resumed: dict[int, int] = {}
        self._launch_error: str | None = None
        self._stalled_since: float | None = None
        self.on_state: Callable[[int, list[float]], None] | None = None
        self.camera_log = CameraLog(repo)
        self._lock = threading.Lock()
        self._closing = False
        # Every worker is started from this one long-lived thread: Linux's parent-death signal follows the
        # thread that forked, and the request threads that call submit() come and go.
        self._launcher = ThreadPoolExecutor(max_workers=1, thread_name_prefix="erlab-launcher")
        self._monitor = threading.Thread(target=self._monitor_loop, name="erlab-worker-monitor", daemon=True)
        self._monitor.start()

    # --- commands ----------------------------------------------------------------------------------
    def submit(self, session_id: int, *, by: str = "user") -> str:
        """Queue a session to run; it starts when a worker slot is free. Returns 'queued'. ``by``: 'user' (a
        start or resume asked for), or 'lab' (the pool or a supervisor resuming it by itself)."""
        with self._lock:
            if by == "user":
                self._auto_resumed.pop(session_id, None)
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

    def queued(self) -> int:
        """Sessions waiting for a worker slot."""
        with self._lock:
            return len(self._waiting)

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

    def publish(self, session_id: int, kind: str, data: dict[str, Any]) -> None:
        """A message of the lab's own on a session's live stream (an alarm)."""
        self._publish(kind, session_id, data)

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
            # a resume asked for while the last worker wound down is cancelled by a pause or a stop: a
            # stopped session was queued again, and ran to its end, once that worker had ended
            self._resubmit.discard(session_id)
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
        if which == "stop":
            running.stop_at = running.stop_at or time.monotonic()
        return True

    def is_active(self, session_id: int) -> bool:
        with self._lock:
            return session_id in self._running or session_id in self._waiting

    def state(self) -> dict[str, Any]:
        with self._lock:
            out: dict[str, Any] = {
                "size": self.size,
                "running": sorted(self._running),
                "queued": list(self._waiting),
                "pids": {str(sid): r.process.pid for sid, r in self._running.items()},
            }
        problems = self.problems()
        out["status"] = "degraded" if problems else "ok"
        if problems:
            out["problems"] = problems
        return out

    def problems(self) -> list[str]:
        """What keeps the pool from doing its work now (empty: nothing): ``/api/health`` says degraded."""
        out = []
        if not self._monitor.is_alive() and not self._closing:
            out.append("the worker monitor has stopped: ended workers are not reaped")
        with self._lock:
            launch_error, stalled_since, waiting = self._launch_error, self._stalled_since, len(self._waiting)
        if launch_error is not None and waiting:
            out.append(f"cannot start a worker: {launch_error}; {waiting} sessions wait")
        elif stalled_since is not None and time.monotonic() - stalled_since > STALL_SECONDS:
            out.append(
                f"{waiting} sessions have waited {time.monotonic() - stalled_since:.0f} s while the pool "
                "has room for them"
            )
        return out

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
                try:
                    self._running[session_id] = self._launch(session_id, experiment_id, source)
                    self._launch_error = None
                except NotFoundError:
                    continue  # deleted meanwhile
                except (OSError, StorageError) as exc:  # no descriptors, processes or database now
                    self._waiting.appendleft(session_id)
                    if self._launch_error is None:
                        log.error("cannot start the worker of session %s: %s", session_id, exc)
                    self._launch_error = f"{type(exc).__name__}: {exc}"
                    return  # tried again at the monitor's next round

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

    def _startable(self, session_id: int) -> bool:
        """Whether a queued session could start now: its rig (if any) is free and there is room for it
        (called under the lock)."""
        origin = self._origins.get(session_id)
        if origin is None:
            return False
        busy_rigs = {r.source for r in self._running.values() if r.source.startswith("rig:")}
        return origin[0] not in busy_rigs and self._has_room(origin[0])

    def _has_room(self, source: str) -> bool:
        """Whether a session from ``source`` may start now (called under the lock)."""
        return len(self._running) < self.size

    def _any_room(self) -> bool:
        """Whether any session may start now: the queue is not looked through when none can."""
        return len(self._running) < self.size

    def _launch(self, session_id: int, experiment_id: int | None, source: str) -> _Running:
        """Start the worker of one session under a new run epoch, with its own channel and lifeline
        (called under the lock)."""
        pause, stop = self._ctx.Event(), self._ctx.Event()
        opened: list[Any] = []
        try:
            reader, writer = self._ctx.Pipe(duplex=False)
            opened += [reader, writer]
            life_read, life_write = self._ctx.Pipe(duplex=False)
            opened += [life_read, life_write]
            reserve.hold(Path(self.db_path))  # taken again once the disk has room
            epoch = self.repo.begin_run(session_id)
            job = WorkerJob(
                db_path=str(self.db_path),
                session_id=session_id,
                epoch=epoch,
                server_pid=os.getpid(),
                death_signal=default_death_signal(source),
                link=self.link,
            )
            process = self._ctx.Process(
                target=worker_main,
                args=(job, pause, stop, writer, life_read),
                name=f"erlab-session-{session_id}",
                daemon=True,
            )
            base = {"executor": "local", **provenance.here(), "host": socket.gethostname()}
            with contextlib.suppress(StorageError):
                self.repo.set_placement(session_id, base, epoch=epoch)
            self._launcher.submit(process.start).result()
        except BaseException:
            for end in opened:
                end.close()
            raise
        # the worker holds the other ends now: the server's copies would keep its pipes from ever ending
        writer.close()
        life_read.close()
        channel = threading.Thread(
            target=read_channel,
            args=(reader, self._events.put),
            name=f"erlab-channel-{session_id}",
            daemon=True,
        )
        channel.start()
        placement = {**base, "pid": process.pid}
        with contextlib.suppress(StorageError):
            # after the machine and code (stored before the worker started, which adds its kernels to them)
            self.repo.add_to_placement(session_id, {"pid": process.pid}, epoch=epoch, logged=False)
        return _Running(
            process,
            pause,
            stop,
            experiment_id,
            source,
            placement=placement,
            epoch=epoch,
            channel=channel,
            lifeline=life_write,
        )

    def ingest_of(self, session_id: int) -> dict[str, Any] | None:
        """How the lab keeps up with a session that runs elsewhere (lag, whether it waits for the lab), or
        None: a local worker writes its own steps."""
        return None

    def placement(self, session_id: int) -> dict[str, Any] | None:
        """Where a running session runs now (executor, host, and the Ray node or the local pid), or None
        (the stored ``SessionRecord.placement`` says where its last run went)."""
        with self._lock:
            running = self._running.get(session_id)
            return None if running is None or running.placement is None else dict(running.placement)

    def _publish(self, kind: str, session_id: int, data: dict[str, Any]) -> None:
        if kind in ("camera_frame", "trajectory", "status"):
            with contextlib.suppress(Exception):  # the camera's log keeps media, never the samples' way
                self.camera_log.note(kind, session_id, data)
        if kind == "camera_frame":
            return  # kept for replays; the live view has the state feed's frames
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
        if kind in ROW_CHANGES:
            self.hub.publish("sessions", {"type": "changed", "ids": [session_id]})
        with self._lock:
            running = self._running.get(session_id)
            if running is not None and kind == "status" and data.get("status") != "running":
                running.ended_at = running.ended_at or time.monotonic()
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
            if kind == BATCH:  # the notices of a drain committed for a session on a node: one queue item
                for each_kind, each in data["notices"]:
                    self._publish(each_kind, session_id, each)
            else:
                self._publish(kind, session_id, data)
            return True
        except queue_mod.Empty:
            pass
        self._reap()
        self._end_lingering()
        if self._launch_error is not None or self._stall_check():
            self._start_waiting()
        return not (self._closing and not self._running)

    def _stall_check(self) -> bool:
        """Whether sessions wait while the pool has room (noted for ``problems``)."""
        with self._lock:
            stalled = (
                not self._closing and self._any_room() and any(self._startable(sid) for sid in self._waiting)
            )
            if not stalled:
                self._stalled_since = None
            elif self._stalled_since is None:
                self._stalled_since = time.monotonic()
            return stalled

    def _end_lingering(self) -> None:
        """A worker that does not end when it should is ended by the lab: one asked to stop that is still
        running ``STOP_GRACE`` seconds later (deep in a learning stage: a stop is checked between steps), or
        one that reported its run's end and has not exited ``EXIT_GRACE`` seconds later (a stuck flush, a
        hung library). Terminated first, killed ``KILL_AFTER`` seconds later; the session's log says which.
        Nothing is lost: every record is its own transaction, and the status is written already."""
        now = time.monotonic()
        with self._lock:
            late = []
            for sid, r in self._running.items():
                due = [t + grace for t, grace in ((r.ended_at, EXIT_GRACE), (r.stop_at, STOP_GRACE)) if t]
                if due and now > min(due) and r.process.is_alive():
                    late.append((sid, r, now - min(due)))
        for session_id, running, overdue in late:
            why = "asked to stop" if running.stop_at is not None else "its run ended"
            if "terminated" not in running.signalled:
                running.signalled.append("terminated")
                running.process.terminate()
            elif overdue > KILL_AFTER and "killed" not in running.signalled:
                running.signalled.append("killed")
                pid = running.process.pid
                if pid is not None:
                    with contextlib.suppress(OSError):
                        os.kill(pid, signal.SIGKILL)
            else:
                continue
            what = running.signalled[-1]
            log.warning("worker of session %s %s: %s", session_id, why, what)
            with contextlib.suppress(StorageError, NotFoundError):
                self.repo.log_event(
                    session_id,
                    "warning",
                    "worker",
                    f"worker {what} by the lab: it was {why} and had not ended",
                    {"action": what, "pid": running.process.pid},
                )

    def _reap(self) -> None:
        with self._lock:
            done = [(sid, r) for sid, r in self._running.items() if not r.process.is_alive()]
        for session_id, running in done:
            running.process.join()
            if running.channel is not None:
                running.channel.join(1.0)  # what the worker sent before it ended (a cut message ends it)
            if running.lifeline is not None:
                running.lifeline.close()
            # publish what the worker sent before it ended, so its final status comes out in order
            while True:
                try:
                    kind, sid, data = self._events.get_nowait()
                except queue_mod.Empty:
                    break
                self._publish(kind, sid, data)
            self._ended(session_id, running)
        if done:
            self._start_waiting()

    def _ended(self, session_id: int, running: _Running) -> None:
        """After a worker has ended: queue its session again if a resume asked for it meanwhile, or if its
        run died; a dead run's session becomes interrupted with the reason (and is fenced out first)."""
        code = running.process.exitcode
        try:
            status = self.repo.get_session(session_id).status
        except NotFoundError:
            status = None
        except StorageError:
            status = "running"  # cannot tell: treat it as a run that died
        if code == EXIT_DISK_FULL:
            self._record_disk_full(session_id, status)
            status = "failed"
        died = code not in (0, EXIT_FENCED) and status in ("running", "queued", "interrupted")
        if died and status != "interrupted":
            reason = (
                f"worker process ended with signal {-code}"
                if code is not None and code < 0
                else f"worker process ended with exit code {code}"
            )
            if running.signalled:
                reason += f" ({' then '.join(running.signalled)} by the lab)"
            with contextlib.suppress(StorageError, NotFoundError):
                self.repo.fence_out(session_id, reason)
                self.repo.set_status(session_id, "interrupted", error=reason)
            self._publish("status", session_id, {"status": "interrupted", "error": reason})
        outside_cause = code is not None and (code < 0 or code in (EXIT_INFRASTRUCTURE, EXIT_ORPHANED))
        with self._lock:
            self._running.pop(session_id, None)
            requeue = session_id in self._resubmit or running.requeue()
            self._resubmit.discard(session_id)
        if requeue:
            # never again what has ended for good (a stop is final, whatever was asked before it)
            with contextlib.suppress(StorageError, NotFoundError):
                requeue = self.repo.get_session(session_id).status not in FINAL
        with self._lock:
            auto = (
                not requeue
                and died
                and outside_cause
                and not self._closing
                and self._auto_resumed.get(session_id, 0) < AUTO_RESUMES
            )
            if auto:
                self._auto_resumed[session_id] = self._auto_resumed.get(session_id, 0) + 1
            if requeue or auto:
                self._waiting.append(session_id)
        if auto:
            with contextlib.suppress(StorageError, NotFoundError):
                self.repo.log_event(
                    session_id,
                    "warning",
                    "resume",
                    "resumed by the lab after its worker died",
                    {"by": "lab", "exit_code": code},
                )
            lifecycle("session.resumed", session=session_id, by="lab", exit_code=code)
        if requeue or auto:
            with contextlib.suppress(StorageError, NotFoundError):
                self.repo.set_status(session_id, "queued")
            self._publish("status", session_id, {"status": "queued"})

    def _record_disk_full(self, session_id: int, status: str | None) -> None:
        """A run met a full disk: its session fails with the reason, written with the room the disk's reserve
        gives back (every write was rolled back at that point, the worker's last status too). Not resumed by
        the lab: it would meet the same disk; the user resumes it once space is freed."""
        reserve.give_back(Path(self.db_path))
        reason = (
            f"the disk is full: {self.db_path} could not grow (the last trajectory was not stored; what was "
            "committed before is kept); free space on its disk, then resume the session"
        )
        lifecycle("session.failed", session=session_id, reason=reason)
        if status == "failed":
            return  # the worker said it itself
        with contextlib.suppress(StorageError, NotFoundError):
            self.repo.fence_out(session_id, reason)
            self.repo.set_status(session_id, "failed", error=reason)
            self.repo.log_event(session_id, "error", "storage", reason, {"cause": "disk_full"})
        self._publish("status", session_id, {"status": "failed", "error": reason})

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
        self._launcher.shutdown(wait=False)
        for session_id, _ in running:
            try:
                if self.repo.get_session(session_id).status in ("running", "paused"):
                    self.repo.set_status(session_id, "interrupted")
            except NotFoundError:
                pass
