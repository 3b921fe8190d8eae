"""What every part of the repository stands on: the one writer, per-thread read connections, and the
helpers their SQL shares."""

from __future__ import annotations

import json
import sqlite3
import threading
import time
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


class RepositoryBase:
    """Writes go through the single ``Writer`` thread, one transaction each; reads use read-only
    connections, one per calling thread, and see consistent WAL snapshots while the writer writes."""

    def __init__(self, path: Path | str, *, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> None:
        self.path = Path(path)
        self.busy_timeout_ms = busy_timeout_ms
        self._writer = Writer(self.path, busy_timeout_ms)
        self._local = threading.local()

    def close(self) -> None:
        self._writer.close()

    def _reader(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = open_reader(self.path, self.busy_timeout_ms)
            self._local.conn = conn
        return conn

    def _read(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        try:
            return self._reader().execute(sql, args).fetchall()
        except sqlite3.OperationalError as exc:
            if "disk I/O error" not in str(exc):
                raise translate(exc, self.path, self.busy_timeout_ms) from exc
            # Another process's last connection checkpointed and removed the WAL index under this
            # read-only connection (it cannot recreate it): open a fresh one and read again, once.
            self._local.conn = None
            try:
                return self._reader().execute(sql, args).fetchall()
            except sqlite3.Error as again:
                raise translate(again, self.path, self.busy_timeout_ms) from again
        except sqlite3.Error as exc:
            raise translate(exc, self.path, self.busy_timeout_ms) from exc


__all__ = ["RepositoryBase", "StorageError", "event", "fence", "next_id"]
