"""A database as a user keeps it: an online backup that is safe while the lab runs, a restore that checks what
it puts in place, a read-only check that reports damage instead of raising, and the lock a running lab
holds on its file (a restore and a second lab on the same file are refused while it runs).

The files that make a database are ``erlab.db`` and, while anything has it open, ``erlab.db-wal`` (its
latest commits) and ``erlab.db-shm``: a copy of ``erlab.db`` alone can lack everything since the last
checkpoint. ``backup`` writes one self-contained file.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import secrets
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

from storage._maintenance import TABLES
from storage.connection import SQLITE_HEADER
from storage.errors import DatabaseBusyError, NotADatabaseError, StorageError
from storage.schema import SCHEMA_VERSION


def inspect(path: Path) -> dict[str, Any]:
    """What a database file holds and what is wrong with it, read-only: ``ok``, ``problems`` (each a
    sentence), the schema version, row counts. Never raises for a damaged file: says so."""
    path = Path(path)
    report: dict[str, Any] = {
        "path": str(path),
        "ok": False,
        "problems": [],
        "schema_version": None,
        "rows": {},
    }
    problems: list[str] = report["problems"]
    if not path.exists():
        problems.append("no such file")
        return report
    if path.is_dir():
        problems.append("it is a directory, not a database file")
        return report
    try:
        with path.open("rb") as fh:
            header = fh.read(16)
    except OSError as exc:
        problems.append(f"cannot be read: {exc.strerror or exc}")
        return report
    if path.stat().st_size == 0:
        problems.append("it is empty (0 bytes): no tables, no data")
        return report
    if header != SQLITE_HEADER:
        problems.append(f"not an SQLite database (its first bytes are {header!r})")
        return report
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        problems.append(f"cannot be opened: {exc}")
        return report
    with contextlib.closing(conn):
        try:
            report["schema_version"] = int(conn.execute("PRAGMA user_version").fetchone()[0])
            integrity = [r[0] for r in conn.execute("PRAGMA integrity_check(20)").fetchall()]
        except sqlite3.Error as exc:
            problems.append(f"damaged: {exc}")
            return report
        if integrity != ["ok"]:
            problems += [f"damaged: {line}" for line in integrity]
        version = report["schema_version"]
        if version == 0:
            problems.append("it holds no ER Lab schema")
        elif version > SCHEMA_VERSION:
            problems.append(f"schema version {version}, newer than this ER Lab's {SCHEMA_VERSION}")
        for table in TABLES:
            try:
                report["rows"][table] = int(conn.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0])
            except sqlite3.Error as exc:
                problems.append(f"table {table}: {exc}")
        with contextlib.suppress(sqlite3.Error):
            report["samples"] = int(conn.execute("SELECT COALESCE(SUM(count), 0) FROM samples").fetchone()[0])
    report["ok"] = not problems
    return report


def backup(source: Path, dest: Path, *, progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Copy ``source`` to the new file ``dest`` with SQLite's online backup (consistent while the lab
    writes: WAL readers see one commit), check the copy, then put it in place in one step. The copy's
    ``inspect`` report."""
    source, dest = Path(source), Path(dest)
    found = inspect(source)
    if not found["ok"]:
        raise NotADatabaseError(f"{source} cannot be backed up: {'; '.join(found['problems'])}")
    if dest.exists():
        raise StorageError(f"{dest} exists: a backup never overwrites a file (choose a new name)")
    dest.parent.mkdir(parents=True, exist_ok=True)
    partial = dest.with_name(f".{dest.name}.{secrets.token_hex(4)}.partial")
    try:
        src = sqlite3.connect(f"file:{source}?mode=ro", uri=True)
        out = sqlite3.connect(partial)
        try:
            src.backup(
                out,
                pages=4096,
                progress=(lambda _s, left, total: progress(total - left, total)) if progress else None,
            )
            out.execute("PRAGMA journal_mode = DELETE")  # one self-contained file
        finally:
            out.close()
            src.close()
        copied = inspect(partial)
        if not copied["ok"]:
            raise StorageError(f"the backup of {source} does not check out: {'; '.join(copied['problems'])}")
        os.replace(partial, dest)
    except sqlite3.Error as exc:
        raise StorageError(f"backup of {source} failed: {exc}") from exc
    finally:
        partial.unlink(missing_ok=True)
    copied["path"] = str(dest)
    return copied


def restore(backup_file: Path, target: Path) -> dict[str, Any]:
    """Put ``backup_file`` in place of the database ``target`` (refused while a lab runs on it): the backup
    is checked first, and the old file is kept beside it as ``<name>.before-restore-<n>`` with its own -wal
    and -shm (they belong to it, not to the restored one). The restored file's report."""
    backup_file, target = Path(backup_file), Path(target)
    found = inspect(backup_file)
    if not found["ok"]:
        raise NotADatabaseError(f"{backup_file} is not a backup to restore: {'; '.join(found['problems'])}")
    with ServerLock(target, purpose="restore"):
        staged = target.with_name(f".{target.name}.{secrets.token_hex(4)}.restoring")
        kept: Path | None = None
        try:
            src = sqlite3.connect(f"file:{backup_file}?mode=ro", uri=True)
            out = sqlite3.connect(staged)
            try:
                src.backup(out)
            finally:
                out.close()
                src.close()
            if target.exists():
                n = 1
                while target.with_name(f"{target.name}.before-restore-{n}").exists():
                    n += 1
                kept = target.with_name(f"{target.name}.before-restore-{n}")
                os.replace(target, kept)
            for suffix in ("-wal", "-shm"):
                # they belong to the file put aside (a crash may have left commits in its -wal): moved with it
                old = Path(f"{target}{suffix}")
                if old.exists() and kept is not None:
                    os.replace(old, f"{kept}{suffix}")
                old.unlink(missing_ok=True)
            os.replace(staged, target)
        finally:
            staged.unlink(missing_ok=True)
    restored = inspect(target)
    restored["previous"] = None if kept is None else str(kept)
    return restored


class ServerLock:
    """An exclusive lock on ``<database>.lock`` (the kernel drops it when its holder dies, kill -9 too):
    the running lab holds it, so a second lab or a restore on the same file is refused with the reason."""

    def __init__(self, db_path: Path, *, purpose: str = "serve") -> None:
        self.path = Path(f"{db_path}.lock")
        self.purpose = purpose
        self._fd: int | None = None

    def __enter__(self) -> ServerLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise DatabaseBusyError(
                f"{self.path.with_suffix('')} is in use by a running lab ({holder}): stop it first"
                if self.purpose == "restore"
                else f"another lab already runs on {self.path.with_suffix('')} ({holder}): one lab per database"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *_: object) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the lock
            self._fd = None
