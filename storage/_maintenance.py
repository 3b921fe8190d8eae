"""Keeping the file healthy: its integrity check and counts, compaction, a WAL checkpoint."""

from __future__ import annotations

import sqlite3
from typing import Any

from storage._base import RepositoryBase

TABLES = (
    "experiments",
    "sweeps",
    "sessions",
    "trajectories",
    "samples",
    "snapshots",
    "evaluations",
    "events",
)


class MaintenanceStore(RepositoryBase):
    def check(self) -> dict[str, Any]:
        """Integrity check, schema version and row counts."""
        rows = self._read("PRAGMA integrity_check")
        counts = {table: int(self._read(f"SELECT COUNT(*) FROM {table}")[0][0]) for table in TABLES}
        samples = int(self._read("SELECT COALESCE(SUM(count), 0) FROM samples")[0][0])
        version = int(self._read("PRAGMA user_version")[0][0])
        return {
            "integrity": [r[0] for r in rows],
            "ok": rows == [("ok",)],
            "schema_version": version,
            "rows": counts,
            "samples": samples,
        }

    def vacuum(self) -> None:
        def job(c: sqlite3.Connection) -> None:
            c.execute("COMMIT")  # VACUUM cannot run inside a transaction
            c.execute("VACUUM")
            c.execute("BEGIN")

        self._writer.run(job)

    def checkpoint(self) -> None:
        def job(c: sqlite3.Connection) -> None:
            c.execute("COMMIT")
            c.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            c.execute("BEGIN")

        self._writer.run(job)
