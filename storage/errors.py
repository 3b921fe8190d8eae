"""What can go wrong with a lab database, each with a message that names the file."""

from __future__ import annotations


class StorageError(Exception):
    """Base of every storage failure."""


class NotADatabaseError(StorageError):
    """The file exists but is not an SQLite database (or is damaged beyond opening)."""


class NewerSchemaError(StorageError):
    """The database was written by a newer ER Lab; it is left untouched."""


class DatabaseBusyError(StorageError):
    """Another process held the write lock longer than the busy timeout."""


class ReadOnlyError(StorageError):
    """The file or its directory cannot be written."""


class NotFoundError(StorageError):
    """An experiment or session id that does not exist."""


class FencedError(StorageError):
    """A write of a run that no longer owns its session (a newer start or resume took a new epoch): the
    stale writer must stop; nothing of the write was stored."""


class DiskFullError(StorageError):
    """The disk (or its quota) has no room for the write: nothing of it was stored."""
