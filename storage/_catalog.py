"""Experiments and sweeps: what groups sessions."""

from __future__ import annotations

import json
import sqlite3
import time
from typing import Any

from storage._base import RepositoryBase, next_id
from storage._sessions import record_plant
from storage.errors import NotFoundError
from storage.records import ExperimentRecord, SweepRecord

_EXPERIMENT_COLUMNS = "id, name, plant, algorithms, runs, params, created_at"
_SWEEP_COLUMNS = "id, name, plant, algorithm, spec, points, created_at"


def _experiment(row: tuple[Any, ...]) -> ExperimentRecord:
    i, name, plant, algs, runs, params, created = row
    return ExperimentRecord(i, name, plant, json.loads(algs), runs, json.loads(params), created)


def _sweep(row: tuple[Any, ...]) -> SweepRecord:
    i, name, plant, algorithm, spec, points, created = row
    return SweepRecord(i, name, plant, algorithm, json.loads(spec), json.loads(points), created)


class CatalogStore(RepositoryBase):
    def create_experiment(
        self,
        *,
        name: str,
        plant: str,
        algorithms: list[str],
        runs: int,
        params: dict[str, Any],
        plant_identity: dict[str, Any] | None = None,
    ) -> int:
        """A new experiment; ``plant_identity`` as ``create_session``'s (its sessions record it too)."""

        def job(c: sqlite3.Connection) -> int:
            eid = next_id(c, "experiments")
            c.execute(
                f"INSERT INTO experiments ({_EXPERIMENT_COLUMNS}, plant_fingerprint) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    eid,
                    name,
                    plant,
                    json.dumps(algorithms),
                    runs,
                    json.dumps(params),
                    time.time(),
                    record_plant(c, plant_identity),
                ),
            )
            return eid

        return self._writer.run(job)

    def get_experiment(self, experiment_id: int) -> ExperimentRecord:
        rows = self._read(f"SELECT {_EXPERIMENT_COLUMNS} FROM experiments WHERE id = ?", (experiment_id,))
        if not rows:
            raise NotFoundError(f"experiment {experiment_id} does not exist")
        return _experiment(rows[0])

    def list_experiments(
        self, *, offset: int = 0, limit: int = 100
    ) -> list[tuple[ExperimentRecord, dict[str, int]]]:
        """Experiments newest first, each with its sessions counted by status."""
        rows = self._read(
            f"SELECT {_EXPERIMENT_COLUMNS} FROM experiments ORDER BY id DESC LIMIT ? OFFSET ?",
            (limit, offset),
        )
        out = []
        for row in rows:
            counts = dict(
                self._read(
                    "SELECT status, COUNT(*) FROM sessions WHERE experiment_id = ? GROUP BY status", (row[0],)
                )
            )
            out.append((_experiment(row), {str(k): int(v) for k, v in counts.items()}))
        return out

    def create_sweep(
        self,
        *,
        name: str,
        plant: str,
        algorithm: str,
        spec: dict[str, Any],
        points: list[dict[str, Any]],
        plant_identity: dict[str, Any] | None = None,
    ) -> int:
        def job(c: sqlite3.Connection) -> int:
            sweep_id = next_id(c, "sweeps")
            c.execute(
                f"INSERT INTO sweeps ({_SWEEP_COLUMNS}, plant_fingerprint) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    sweep_id,
                    name,
                    plant,
                    algorithm,
                    json.dumps(spec),
                    json.dumps(points),
                    time.time(),
                    record_plant(c, plant_identity),
                ),
            )
            return sweep_id

        return self._writer.run(job)

    def get_sweep(self, sweep_id: int) -> SweepRecord:
        rows = self._read(f"SELECT {_SWEEP_COLUMNS} FROM sweeps WHERE id = ?", (sweep_id,))
        if not rows:
            raise NotFoundError(f"sweep {sweep_id} does not exist")
        return _sweep(rows[0])

    def list_sweeps(self, *, offset: int = 0, limit: int = 100) -> list[SweepRecord]:
        rows = self._read(
            f"SELECT {_SWEEP_COLUMNS} FROM sweeps ORDER BY id DESC LIMIT ? OFFSET ?", (limit, offset)
        )
        return [_sweep(r) for r in rows]
