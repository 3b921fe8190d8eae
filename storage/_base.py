"""What every part of the repository stands on: the one writer, a bounded pool of read connections, and
the helpers their SQL shares."""

from __future__ import annotations

import contextlib
import json
import queue
import sqlite3
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from storage.connection import BUSY_TIMEOUT_MS, open_reader, translate
from storage.errors import FencedError, NotFoundError, StorageError
from storage.writer import Writer


def event(
    c: sqlite3.Connection,
    session_id: int | None,
    level: str,
    kind: str,
    message: str,
    data: dict[str, Any] | None = None,
) -> None:
    """One line of a session's event log, in the transaction of what it tells."""
    c.execute(
        "INSERT INTO events (session_id, at, level, kind, message, data) VALUES (?, ?, ?, ?, ?, ?)",
        (session_id, time.time(), level, kind, message, None if data is None else json.dumps(data)),
    )


def fence(c: sqlite3.Connection, session_id: int, epoch: int | None) -> None:
    """Refuse, inside the write's own transaction, a write of a run that no longer owns the session: every
    start or resume takes a new epoch (``begin_run``), so a worker left over from an earlier one (an
    orphan of a crashed server, a node thought lost) is stopped at its next write. ``None``: the server's
    own write, not a run's."""
    if epoch is None:
        return
    row = c.execute("SELECT epoch FROM sessions WHERE id = ?", (session_id,)).fetchone()
    if row is None:
        raise NotFoundError(f"session {session_id} does not exist")
    if int(row[0]) != epoch:
        raise FencedError(
            f"session {session_id}: a write of run epoch {epoch} was refused; run epoch {int(row[0])} "
            "owns the session now"
        )


def next_id(c: sqlite3.Connection, table: str) -> int:
    """The next id of ``table``, never one handed out before (deleted ones included)."""
    row = c.execute(
        f"UPDATE id_sequence SET last = MAX(last, (SELECT COALESCE(MAX(id), 0) FROM {table})) + 1 "
        "WHERE name = ? RETURNING last",
        (table,),
    ).fetchone()
    return int(row[0])


READERS = 8
"""Read connections a repository keeps at most: a burst of 400 requests on anyio's 40 threads held one per
thread that had ever read, freed only by the garbage collector (database descriptors 89 -> 409)."""


class _Readers:
    """A bounded pool of read-only connections, each borrowed for one query (a reader may wait for one)."""

    def __init__(self, path: Path, busy_timeout_ms: int, size: int) -> None:
        self.path, self.busy_timeout_ms = path, busy_timeout_ms
        self._idle: queue.LifoQueue[sqlite3.Connection] = queue.LifoQueue()
        self._slots = threading.BoundedSemaphore(size)

    @contextlib.contextmanager
    def borrowed(self) -> Iterator[sqlite3.Connection]:
        with self._slots:
            try:
                conn = self._idle.get_nowait()
            except queue.Empty:
                conn = open_reader(self.path, self.busy_timeout_ms)
            try:
                yield conn
            except BaseException:
                conn.close()  # not handed out again: whatever broke may have broken it
                raise
            self._idle.put(conn)

    def close(self) -> None:
        while True:
            try:
                self._idle.get_nowait().close()
            except queue.Empty:
                return


class RepositoryBase:
    """Writes go through the single ``Writer`` thread, one transaction each; reads borrow read-only
    connections from a bounded pool, and see consistent WAL snapshots while the writer writes."""

    def __init__(self, path: Path | str, *, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> None:
        self.path = Path(path)
        self.busy_timeout_ms = busy_timeout_ms
        self._writer = Writer(self.path, busy_timeout_ms)
        self._readers = _Readers(self.path, busy_timeout_ms, READERS)

    def close(self) -> None:
        self._writer.close()
        self._readers.close()

    @property
    def writer_queue(self) -> int:
        """Writes waiting for the writer now."""
        return self._writer.queued

    def _read(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        try:
            with self._readers.borrowed() as conn:
                return conn.execute(sql, args).fetchall()
        except sqlite3.OperationalError as exc:
            if "disk I/O error" not in str(exc):
                raise translate(exc, self.path, self.busy_timeout_ms) from exc
            # The WAL was removed under this read-only connection (it cannot recreate it), and under the
            # pool's idle ones too: drop them and read again, once, on a fresh one. (The cause seen here was
            # this process dropping its own locks by reading the file's header: no longer done, see
            # ``connection._check_header``; kept for a WAL removed by hand or by another tool.)
            self._readers.close()
            try:
                with self._readers.borrowed() as conn:
                    return conn.execute(sql, args).fetchall()
            except sqlite3.Error as again:
                raise translate(again, self.path, self.busy_timeout_ms) from again
        except sqlite3.Error as exc:
            raise translate(exc, self.path, self.busy_timeout_ms) from exc


__all__ = ["RepositoryBase", "StorageError", "event", "fence", "next_id"]
