"""Crash-safe SQLite record of every session: samples, trajectories, snapshots, evaluations, events.

Public face::

    from storage import Repository, SampleBlock, Snapshot
    with Repository("var/erlab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={...}, seed=0)
        repo.add_trajectory(sid, block)          # one transaction: the trajectory row and its samples
        arrays = repo.load_samples(sid)          # contiguous arrays for the learner

The layout of the sample blobs is documented in ``storage/schema.py``.
"""

from storage._listing import ListingError, SessionFilter, SessionGroup
from storage._media import MAX_CAMERA_FRAMES
from storage.errors import (
    DatabaseBusyError,
    DiskFullError,
    FencedError,
    NewerSchemaError,
    NotADatabaseError,
    NotFoundError,
    ReadOnlyError,
    StorageError,
)
from storage.records import (
    SESSION_STATUSES,
    ExperimentRecord,
    SampleBlock,
    SessionRecord,
    Snapshot,
    SweepRecord,
)
from storage.repository import Repository
from storage.schema import SCHEMA_VERSION

__all__ = [
    "MAX_CAMERA_FRAMES",
    "SCHEMA_VERSION",
    "SESSION_STATUSES",
    "DatabaseBusyError",
    "DiskFullError",
    "ExperimentRecord",
    "FencedError",
    "ListingError",
    "NewerSchemaError",
    "NotADatabaseError",
    "NotFoundError",
    "ReadOnlyError",
    "Repository",
    "SampleBlock",
    "SessionFilter",
    "SessionGroup",
    "SessionRecord",
    "Snapshot",
    "StorageError",
    "SweepRecord",
]
