"""Near-optimal reference returns for the dashboards' curves: computed once by value iteration (5–8 s for
the pendulum's 401×401 grid) and shipped in ``reference_data/`` (tests/backend/test_reference_data.py
recomputes it), so the first request is answered at once; anything not shipped is computed on first use
and cached in the data dir."""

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


def reference(plant: str, data_dir: Path) -> dict[str, Any]:
    spec = plants.spec(plant)
    if spec.state_dim != 2 or spec.episodic:
        return {
            "plant": plant,
            "mean_return": None,
            "grid": None,
            "note": "no near-optimal reference: value iteration on a fine grid is not tractable for this plant",
        }
    shipped = shipped_path(plant)
    if shipped.is_file():
        known: dict[str, Any] = json.loads(shipped.read_text())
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
