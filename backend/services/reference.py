"""Near-optimal reference returns for the dashboards' curves and the reports: value iteration, computed once
and shipped in ``reference_data/`` so the first request is answered at once; anything not shipped is
computed on first use (on the 401 × 401 grid, 5–8 s for the pendulum) and cached in the data dir.

The pendulum ships two: the 401 grid (tests/backend/test_reference_data.py recomputes it) and a fine one
with its convergence over grid doublings, its Richardson-extrapolated limit and its residual (how far the
finest grid's policy may still be from the limit). The finest shipped grid is the one served: the gaps the
reports quote are judged against it, and its residual is smaller than the smallest of them. Regenerate it
with ``python -m backend.services.reference pendulum 401 801 1601 3201`` (about 5 min and 4 GB here; the 3201 grid alone 217 s).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import plants
from learners.optimal import reference_return

GRID = 401
SHIPPED = Path(__file__).resolve().parent / "reference_data"
_lock = threading.Lock()


def shipped_path(plant: str, grid: int = GRID) -> Path:
    return SHIPPED / f"{plant}-{grid}.json"


def compute(plant: str, grid: int = GRID) -> dict[str, Any]:
    ref = reference_return(plants.spec(plant), grid)
    return {
        "plant": plant,
        "mean_return": ref.mean_return,
        "grid": grid,
        "note": f"value iteration, {grid}x{grid} grid, bilinear interpolation, average over X0",
    }


def convergence(plant: str, grids: tuple[int, ...]) -> dict[str, Any]:
    """The reference on each of ``grids`` (each the double of the last, minus one), the limit they extrapolate
    to (the error falls by a constant ratio a doubling: geometric, i.e. Richardson with a fitted order) and the
    residual of the finest: the entry shipped as the fine reference."""
    values = [reference_return(plants.spec(plant), n).mean_return for n in grids]
    return convergence_entry(plant, grids, values)


def convergence_entry(plant: str, grids: tuple[int, ...], values: list[float]) -> dict[str, Any]:
    """The fine reference's entry from the values on ``grids`` (coarse to fine)."""
    if len(values) < 3:
        raise ValueError("the extrapolation needs at least three grids")
    d1, d2 = values[-2] - values[-3], values[-1] - values[-2]
    ratio = d2 / d1
    if not 0.0 < ratio < 1.0:
        raise ValueError(f"the grids do not converge geometrically (successive changes {d1:.3g}, {d2:.3g})")
    limit = values[-1] + d2 * ratio / (1.0 - ratio)
    return {
        "plant": plant,
        "mean_return": values[-1],
        "grid": grids[-1],
        "note": f"value iteration, {grids[-1]}x{grids[-1]} grid, bilinear interpolation, average over X0",
        "convergence": [{"grid": n, "mean_return": v} for n, v in zip(grids, values, strict=True)],
        "extrapolated": limit,
        "residual": abs(limit - values[-1]),
        "residual_fraction": abs(limit - values[-1]) / abs(limit),
    }


def shipped(plant: str) -> dict[str, Any] | None:
    """The finest reference shipped for the plant, if any."""
    files = sorted(SHIPPED.glob(f"{plant}-*.json"), key=lambda p: int(p.stem.rsplit("-", 1)[1]))
    if not files:
        return None
    known: dict[str, Any] = json.loads(files[-1].read_text())
    return known


def reference(plant: str, data_dir: Path) -> dict[str, Any]:
    spec = plants.spec(plant)
    if not spec.has_reference:
        return {
            "plant": plant,
            "mean_return": None,
            "grid": None,
            "note": "no near-optimal reference: value iteration on a fine grid is not tractable for this plant",
        }
    known = shipped(plant)
    if known is not None:
        return known
    path = data_dir / f"reference-{plant}-{GRID}.json"
    with _lock:
        if path.is_file():
            cached: dict[str, Any] = json.loads(path.read_text())
            return cached
        out = compute(plant)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(out))
        tmp.replace(path)
        return out


if __name__ == "__main__":
    import sys

    name, *sizes = sys.argv[1:]
    entry = convergence(name, tuple(int(n) for n in sizes))
    shipped_path(name, entry["grid"]).write_text(json.dumps(entry, indent=1) + "\n")
    print(json.dumps(entry, indent=1))
