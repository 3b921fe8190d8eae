"""The one writer: a thread that owns the write connection and runs queued jobs, each in its own
``BEGIN IMMEDIATE … COMMIT`` transaction. A job either commits whole or not at all.

**Group commit.** Jobs submitted with ``group=True`` (the steps of sessions that run elsewhere) that wait
one behind the other run in one transaction, each inside a savepoint of its own: a job that raises is
rolled back alone and gets its exception, the others commit together, and each gets its result only once
the transaction's COMMIT returned. With many sessions committing at once, the cost of a transaction (the
WAL append and its sync, the lock) is shared by up to ``GROUP_MAX`` jobs instead of paid by each."""

from __future__ import annotations

import queue
import sqlite3
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from storage.connection import BUSY_TIMEOUT_MS, open_writer, translate
from storage.errors import StorageError

T = TypeVar("T")
Job = Callable[[sqlite3.Connection], Any]
GROUP_MAX = 32
"""Jobs one group commit takes at most: its transaction stays within the writer's page cache (32 drains
of at most 512 KiB each); 32 committed ~7% more steps a second than 256 (benchmarks/ingest.py)."""
WRITER_CACHE_KIB = 65_536
"""The writer connection's page cache: SQLite's default 2 MiB made a group commit spill pages to the WAL
before its COMMIT; 64 MiB cut the writer's CPU per pendulum step by ~25% (16 and 256 MiB did less)."""
CHECKPOINT_EVERY = 0.05
"""Seconds between the checkpointer's passes while commits come in."""
CHECKPOINT_THREAD = True
"""False: SQLite's own checkpoint inside the writer's commits, as before (benchmarks/ingest.py measures
the difference)."""
WAL_RESTART_BYTES = 128 * 2**20
"""WAL size past which the writer itself restarts the WAL between two transactions (a WAL under unbroken
load is never rewound otherwise: a 100 MB flood left a 120 MB WAL), and to which the file is cut back
after (``journal_size_limit``). The WAL stays within this and ~32 MiB more: the checkpointer sees the
size at its next pass, and group commits of up to 16 MiB each go on meanwhile. The restart makes the writer copy what the
checkpointer has not yet: at 100 synthetic sessions 32 MiB cost 19% of the steps/s, 128 MiB 12% (3 runs
each, benchmarks/ingest.py's load; the steps/s without a bound are not sustainable: the checkpoint falls
behind). The checkpointer cannot: a writer that commits back to back starves any
other connection of the write lock."""
RESTART_WAIT_MS = 100
"""How long the writer's WAL restart waits for readers still on old frames (it tries again later)."""
_STOP = object()


class _Checkpointer:
    """Copies the WAL back into the database file on a thread and connection of its own, so that the
    writer never does (SQLite's automatic checkpoint, off on the writer's connection, ran inside the
    COMMIT that crossed 1 000 pages: about half of a pendulum step's commit cost). PASSIVE passes never
    block the writer; past ``WAL_RESTART_BYTES`` it asks the writer to restart the WAL (``restart_wanted``),
    which has little left to copy by then."""

    def __init__(self, path: Path, busy_timeout_ms: int) -> None:
        self.path, self.busy_timeout_ms = path, busy_timeout_ms
        self._committed = threading.Event()
        self._closing = False
        self.passes = 0
        self.restart_wanted = False
        self.last_error: str | None = None
        self._thread = threading.Thread(target=self._run, name=f"erlab-checkpoint:{path.name}", daemon=True)
        self._thread.start()

    def committed(self) -> None:
        self._committed.set()

    def _run(self) -> None:
        conn = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        try:
            conn.execute(f"PRAGMA busy_timeout = {int(self.busy_timeout_ms)}")
            restart_frames = WAL_RESTART_BYTES // int(conn.execute("PRAGMA page_size").fetchone()[0])
            while not self._closing:
                self._committed.wait()
                self._committed.clear()
                if self._closing:
                    break
                try:
                    _busy, frames, _copied = conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
                    if frames > restart_frames:
                        self.restart_wanted = True
                    self.passes += 1
                    self.last_error = None
                except sqlite3.Error as exc:  # a full disk, a busy file: the next pass tries again
                    self.last_error = str(exc)
                time.sleep(CHECKPOINT_EVERY)
        finally:
            conn.close()

    def close(self) -> None:
        self._closing = True
        self._committed.set()
        self._thread.join()


@dataclass
class _Queued:
    job: Job
    future: Future[Any]
    group: bool


@dataclass
class WriterStats:
    """What the writer has done since it opened (read by the lab's ingest report)."""

    transactions: int = 0
    jobs: int = 0
    busy_seconds: float = 0.0
    """Seconds the writer spent in transactions (the rest it waited for work)."""


class Writer:
    def __init__(self, path: Path, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> None:
        self.path = Path(path)
        self.busy_timeout_ms = busy_timeout_ms
        self._conn = open_writer(self.path, busy_timeout_ms)  # raises in the caller's thread on a bad file
        self._conn.execute(f"PRAGMA cache_size = -{WRITER_CACHE_KIB}")
        self._conn.execute(f"PRAGMA journal_size_limit = {WAL_RESTART_BYTES}")
        self._checkpointer: _Checkpointer | None = None
        if CHECKPOINT_THREAD:
            self._conn.execute("PRAGMA wal_autocheckpoint = 0")  # the checkpointer's job, off this thread
            self._checkpointer = _Checkpointer(self.path, busy_timeout_ms)
        self._jobs: queue.Queue[_Queued | object] = queue.Queue()
        self._held: deque[_Queued | object] = deque()  # taken from the queue while grouping, not run yet
        self._thread = threading.Thread(target=self._run, name=f"erlab-writer:{self.path.name}", daemon=True)
        self._closed = False
        self.stats = WriterStats()
        self._thread.start()

    def _next(self, block: bool) -> _Queued | object | None:
        if self._held:
            return self._held.popleft()
        try:
            return self._jobs.get(block=block)
        except queue.Empty:
            return None

    def _run(self) -> None:
        conn = self._conn
        while True:
            item = self._next(block=True)
            if item is _STOP:
                break
            assert isinstance(item, _Queued)
            batch = [item]
            while item.group and len(batch) < GROUP_MAX:
                following = self._next(block=False)
                if following is None:
                    break
                if not isinstance(following, _Queued) or not following.group:
                    self._held.appendleft(following)  # runs next, alone (or ends the writer)
                    break
                batch.append(following)
            batch = [q for q in batch if q.future.set_running_or_notify_cancel()]
            if batch:
                self._transaction(conn, batch)
        conn.close()

    def _transaction(self, conn: sqlite3.Connection, batch: list[_Queued]) -> None:
        started = time.monotonic()
        grouped = len(batch) > 1 or batch[0].group
        outcomes: list[tuple[bool, Any]] = []
        try:
            conn.execute("BEGIN IMMEDIATE")
            try:
                for queued in batch:
                    if grouped:
                        conn.execute("SAVEPOINT job")
                    try:
                        result = queued.job(conn)
                    except Exception as exc:
                        if not grouped or not conn.in_transaction:
                            raise  # alone, or SQLite ended the whole transaction (a full disk, an I/O error)
                        conn.execute("ROLLBACK TO job")
                        conn.execute("RELEASE job")
                        outcomes.append((False, exc))
                        continue
                    if grouped:
                        conn.execute("RELEASE job")
                    outcomes.append((True, result))
                conn.execute("COMMIT")
                if self._checkpointer is not None:
                    self._checkpointer.committed()
                    if self._checkpointer.restart_wanted:
                        self._restart_wal(conn)
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
        except sqlite3.Error as exc:
            failure: BaseException = translate(exc, self.path, self.busy_timeout_ms)
            for queued in batch:
                queued.future.set_exception(failure)
            return
        except BaseException as exc:
            for queued in batch:
                queued.future.set_exception(exc)
            return
        finally:
            self.stats.transactions += 1
            self.stats.jobs += len(batch)
            self.stats.busy_seconds += time.monotonic() - started
        for queued, (ok, value) in zip(batch, outcomes, strict=True):
            if ok:
                queued.future.set_result(value)
            elif isinstance(value, sqlite3.Error):
                queued.future.set_exception(translate(value, self.path, self.busy_timeout_ms))
            else:
                queued.future.set_exception(value)

    def _restart_wal(self, conn: sqlite3.Connection) -> None:
        """Between two transactions: copy what is left of the WAL and let the next one start it over."""
        assert self._checkpointer is not None
        self._checkpointer.restart_wanted = False
        # a reader on old frames (an export streaming) makes RESTART wait: briefly, not the writes' timeout
        conn.execute(f"PRAGMA busy_timeout = {RESTART_WAIT_MS}")
        try:
            conn.execute("PRAGMA wal_checkpoint(RESTART)")
        except sqlite3.Error as exc:  # readers still on old frames, a full disk: the checkpointer asks again
            self._checkpointer.last_error = str(exc)
        finally:
            conn.execute(f"PRAGMA busy_timeout = {int(self.busy_timeout_ms)}")

    def submit(self, job: Callable[[sqlite3.Connection], T], *, group: bool = False) -> Future[T]:
        if self._closed:
            raise StorageError(f"{self.path}: the writer is closed")
        future: Future[T] = Future()
        self._jobs.put(_Queued(job, future, group))
        return future

    def run(self, job: Callable[[sqlite3.Connection], T], *, group: bool = False) -> T:
        """Submit and wait for the job's result (or its exception)."""
        return self.submit(job, group=group).result()

    @property
    def queued(self) -> int:
        """Jobs waiting for the writer now."""
        return self._jobs.qsize() + len(self._held)

    def close(self) -> None:
        """Finish every queued job, then close the connection."""
        if self._closed:
            return
        self._closed = True
        self._jobs.put(_STOP)
        self._thread.join()
        if self._checkpointer is not None:
            self._checkpointer.close()
