"""Room kept back on the database's disk, so a full disk can still be said in the database.

When the disk fills, the write that met it is rolled back, and so would be every later one — the status
that says why a session ended too: it stayed ``running`` with no worker. A file of ``RESERVE_BYTES`` beside
the database (``<db>.reserve``, never part of a copy) is given back at that moment, so the lab can record
the session as failed with the reason; it is made again when the disk has room."""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

RESERVE_BYTES = 2 << 20
"""Enough for the pages of a few status and log writes (and their WAL frames) many times over."""

ROOM_TO_REMAKE = 8 * RESERVE_BYTES
"""Free space the disk must have before the reserve is taken again (never the last of it)."""


def reserve_path(db_path: Path) -> Path:
    return Path(f"{db_path}.reserve")


def hold(db_path: Path) -> bool:
    """Make the reserve if it is missing and the disk has room; whether it is held now."""
    path = reserve_path(db_path)
    if path.exists():
        return True
    with contextlib.suppress(OSError):
        if shutil.disk_usage(path.parent).free < ROOM_TO_REMAKE:
            return False
        partial = path.with_name(path.name + ".part")
        with partial.open("wb") as fh:
            os.posix_fallocate(fh.fileno(), 0, RESERVE_BYTES)  # blocks really taken, not a sparse file
        partial.replace(path)
        return True
    return False


def give_back(db_path: Path) -> bool:
    """Free the reserve for the writes that record a full disk; whether there was one."""
    try:
        reserve_path(db_path).unlink()
        return True
    except FileNotFoundError:
        return False
