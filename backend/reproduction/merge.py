"""More runs of a stored experiment, from another lab (``erlab reproduce NAME --from FILE --only LABEL
--append --seed S``): the new runs join the stored ones as if one experiment had run them all — the
sessions, every per-session record (rollouts, evaluations, compute) and the curves, re-aggregated over all
runs. A lab numbers its sessions from 1, so the new lab's are kept apart by an offset past every stored id
(the next multiple of 100 000); runs on seeds the stored ones already used are refused (they would be the same runs twice)."""

from __future__ import annotations

from typing import Any

from backend.services.aggregate import aggregate

LAB_OFFSET = 100_000
"""The new lab's session ids move to the first multiple of this past the stored ones."""


class MergeError(ValueError):
    """The new runs cannot join the stored ones."""


def _moved(record: dict[str, Any], offset: int, key: str) -> dict[str, Any]:
    return {**record, key: record[key] + offset} if key in record else record


def append_runs(stored: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """The stored experiment with the new one's runs added (neither argument is changed)."""
    if stored["algorithms"] != new["algorithms"] or stored.get("params") != new.get("params"):
        raise MergeError(
            f"the new runs are {new['algorithms']} with {new.get('params')}, the stored ones "
            f"{stored['algorithms']} with {stored.get('params')}: not the same experiment"
        )
    for algorithm in new["algorithms"]:
        seeds = {s["seed"] for s in stored["sessions"] if s["algorithm"] == algorithm}
        again = sorted(seeds & {s["seed"] for s in new["sessions"] if s["algorithm"] == algorithm})
        if again:
            raise MergeError(f"{algorithm}: seeds {again} ran already; --seed past {max(seeds)}")
    # past every id stored (those of earlier appended labs too): the k-th lab's ids from k × LAB_OFFSET
    highest = max([s["id"] for s in stored["sessions"]], default=0)
    offset = LAB_OFFSET * (1 + highest // LAB_OFFSET)
    merged = dict(stored)
    merged["sessions"] = stored["sessions"] + [_moved(s, offset, "id") for s in new["sessions"]]
    merged["failed"] = stored.get("failed", []) + [
        _moved(f, offset, "session") for f in new.get("failed", [])
    ]
    merged["runs"] = stored["runs"] + new["runs"]
    merged["wall_seconds"] = stored.get("wall_seconds", 0.0) + new.get("wall_seconds", 0.0)
    for key in ("rollouts", "neighbourhood"):
        if key in stored or key in new:
            merged[key] = stored.get(key, []) + [_moved(r, offset, "session") for r in new.get(key, [])]
    for key in ("evaluations", "compute"):
        if key in stored or key in new:
            moved = {str(int(sid) + offset): v for sid, v in new.get(key, {}).items()}
            merged[key] = {**stored.get(key, {}), **moved}
    curves = {}
    for algorithm, curve in stored["curves"].items():
        per_run = curve["per_run"] + [
            _moved(r, offset, "session") for r in new["curves"].get(algorithm, {}).get("per_run", [])
        ]
        curves[algorithm] = {**aggregate([r["curve"] for r in per_run]), "per_run": per_run}
    merged["curves"] = curves
    return merged
