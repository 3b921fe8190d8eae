"""A database of finished runs for the run table's tests: real rows in a real SQLite file, written through
the repository before a lab opens it (running 30 sessions would take minutes for what only needs rows)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from learners import resolve
from storage import Repository

ALPHAS = (0.1, 0.2, 0.3, 0.5)


def latest_return(i: int) -> float:
    """Run i's (0-based) latest average return."""
    return -1000.0 + 10 * i


def write_finished_runs(db: Path, runs: int, *, sweep: str | None = None) -> list[int]:
    """``runs`` finished pendulum runs, each with two evaluations: α cycles through ALPHAS, run i's latest
    return is ``latest_return(i)``, every third run is tagged ``paper``. With ``sweep``, the runs are the
    points of a sweep of that name over α (one experiment a value). Their ids, in order."""
    with Repository(db) as repo:
        points: dict[float, int] = {}
        if sweep is not None:
            for alpha in ALPHAS:
                points[alpha] = repo.create_experiment(
                    name=f"{sweep}: alpha={alpha}",
                    plant="pendulum",
                    algorithms=["er-q-samples"],
                    runs=1,
                    params={"alpha": alpha},
                )
            repo.create_sweep(
                name=sweep,
                plant="pendulum",
                algorithm="er-q-samples",
                spec={"metric": "final"},
                points=[{"params": {"alpha": a}, "experiment": e} for a, e in points.items()],
            )
        ids = []
        for i in range(runs):
            alpha = ALPHAS[i % len(ALPHAS)]
            config = dataclasses.asdict(
                resolve("er-q-samples", "pendulum", {"alpha": alpha, "trajectories": 2})
            )
            sid = repo.create_session(
                plant="pendulum",
                algorithm="er-q-samples",
                config=config,
                seed=i,
                experiment_id=points.get(alpha),
            )
            for l, value in ((0, -1500.0 + i), (1, latest_return(i))):
                repo.add_evaluation(sid, l=l, interaction_time=3.0 * l, average_return=value, returns=[value])
            repo.set_status(sid, "finished")
            if i % 3 == 0:
                repo.annotate(sid, tags=["paper"])
            ids.append(sid)
        return ids
