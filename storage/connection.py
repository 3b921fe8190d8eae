"""Opening a lab database: checks before touching, then WAL, synchronous=NORMAL, foreign keys, busy timeout."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from storage.errors import (
    DatabaseBusyError,
    DiskFullError,
    NewerSchemaError,
    NotADatabaseError,
    ReadOnlyError,
    StorageError,
)
from storage.schema import MIGRATIONS, SCHEMA_VERSION

SQLITE_HEADER = b"SQLite format 3\x00"
BUSY_TIMEOUT_MS = 5000
PAGE_SIZE = 16384
"""The page size of a new database: a pendulum step's ~21 KB of sample blobs spans 2 pages instead of 6, and
its commit costs ~25% less (benchmarks/ingest.py). A file made before keeps its 4 KiB pages (SQLite
changes a WAL database's page size only by a rebuild)."""


def _check_header(path: Path) -> None:
    """What the file's metadata tells before SQLite opens it. Its bytes are not read here: closing any
    descriptor of a database file drops every POSIX lock this process holds on it — its SQLite connections'
    shared locks too — and another process's connection, closing, then takes itself for the last one and
    deletes the WAL that this process still writes into (its commits lost to every other reader). SQLite
    reads the header itself (``not_a_database``)."""
    if not path.exists():
        return
    if path.is_dir():
        raise NotADatabaseError(f"{path} is a directory, not a database file; nothing was changed")
    if path.stat().st_size == 0:
        # never re-created silently: an empty file where a database was is damage (a truncation, a copy
        # that went wrong), and a new database there would hide it
        raise NotADatabaseError(
            f"{path} is empty (0 bytes); nothing was changed: restore a backup (erlab db restore), or move it "
            "away to start a new database"
        )


def not_a_database(path: Path) -> NotADatabaseError:
    """The error for a file SQLite refused as not a database (no connection of it is open any more: its
    first bytes can be read for the message without dropping a lock)."""
    try:
        with path.open("rb") as fh:
            header = fh.read(16)
    except OSError:
        header = b""
    if header == SQLITE_HEADER:
        return NotADatabaseError(f"{path} is damaged (its SQLite header is intact); nothing was changed")
    return NotADatabaseError(
        f"{path} is not an SQLite database (its first bytes are {header[:16]!r}); nothing was changed"
    )


def _first_read(conn: sqlite3.Connection, path: Path) -> int:
    """The schema version, the connection's first read: a file that is not a database fails here, before
    anything is written to it."""
    try:
        return int(conn.execute("PRAGMA user_version").fetchone()[0])
    except sqlite3.DatabaseError as exc:
        if "not a database" not in str(exc):
            raise
        conn.close()
        raise not_a_database(path) from None


def translate(exc: sqlite3.Error, path: Path, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> StorageError:
    """An sqlite3 error as the storage error a caller can act on."""
    text = str(exc)
    if "locked" in text or "busy" in text:
        return DatabaseBusyError(f"{path} is locked by another writer (waited {busy_timeout_ms} ms): {text}")
    if "readonly" in text or "read-only" in text:
        return ReadOnlyError(f"{path} cannot be written: {text}")
    if "disk is full" in text or "No space left" in text:
        return DiskFullError(f"{path}: the disk is full (nothing of the write was stored): {text}")
    if "not a database" in text or "malformed" in text:
        return NotADatabaseError(f"{path} is damaged or not a database: {text}")
    return StorageError(f"{path}: {text}")


def _configure(conn: sqlite3.Connection, busy_timeout_ms: int) -> None:
    conn.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms)}")
    conn.execute("PRAGMA foreign_keys = ON")


def open_writer(path: Path, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> sqlite3.Connection:
    """The single write connection: checks the file, migrates it forward, sets WAL."""
    path = Path(path)
    _check_header(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
        _configure(conn, busy_timeout_ms)
        version = _first_read(conn, path)
    except sqlite3.Error as exc:
        raise translate(exc, path, busy_timeout_ms) from exc
    except OSError as exc:
        raise ReadOnlyError(f"{path} cannot be opened: {exc}") from exc
    if version > SCHEMA_VERSION:
        conn.close()
        raise NewerSchemaError(
            f"{path} has schema version {version}, newer than this ER Lab's {SCHEMA_VERSION}; "
            "upgrade ER Lab to open it (the file was not changed)"
        )
    try:
        if version == 0:
            conn.execute(f"PRAGMA page_size = {PAGE_SIZE}")  # a new file: before its first table
        mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if mode != "wal":
            raise StorageError(f"{path}: could not switch to WAL (journal_mode is {mode})")
        conn.execute("PRAGMA synchronous = NORMAL")
        for target in range(version, SCHEMA_VERSION):
            conn.execute("BEGIN IMMEDIATE")
            try:
                for statement in MIGRATIONS[target].split(";"):
                    if statement.strip():
                        conn.execute(statement)
                conn.execute(f"PRAGMA user_version = {target + 1}")
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
    except sqlite3.Error as exc:
        conn.close()
        raise translate(exc, path, busy_timeout_ms) from exc
    except UnicodeDecodeError as exc:  # a damaged page read back as text (a schema or pragma answer)
        conn.close()
        raise NotADatabaseError(f"{path} is damaged: a page could not be read ({exc})") from exc
    return conn


def open_reader(path: Path, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> sqlite3.Connection:
    """A read-only connection (any number may be open while the writer writes)."""
    path = Path(path)
    _check_header(path)
    if not path.exists():
        raise StorageError(f"{path} does not exist")
    try:
        conn = sqlite3.connect(
            f"file:{path}?mode=ro", uri=True, isolation_level=None, check_same_thread=False
        )
        _configure(conn, busy_timeout_ms)
        version = _first_read(conn, path)
    except sqlite3.Error as exc:
        raise translate(exc, path) from exc
    if version > SCHEMA_VERSION:
        conn.close()
        raise NewerSchemaError(
            f"{path} has schema version {version}, newer than this ER Lab's {SCHEMA_VERSION}"
        )
    return conn
