"""The repository: the lab's database in the language of the domain. No SQL outside ``storage/``.

One class, made of a part per resource (``_catalog``: experiments and sweeps; ``_sessions``: sessions,
their runs' epochs, placement and event log; ``_listing``: the run table's paging, sorting and grouping;
``_learning``: trajectories, samples, snapshots, evaluations; ``_media``: camera frames; ``_maintenance``:
check, vacuum, checkpoint), all on one writer thread and per-thread readers (``_base``).
"""

from __future__ import annotations

from storage._catalog import CatalogStore
from storage._learning import LearningStore
from storage._listing import ListingStore
from storage._maintenance import MaintenanceStore
from storage._media import MediaStore
from storage._sessions import SessionStore
from storage.errors import StorageError


class Repository(CatalogStore, SessionStore, ListingStore, LearningStore, MediaStore, MaintenanceStore):
    def __enter__(self) -> Repository:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


__all__ = ["Repository", "StorageError"]
