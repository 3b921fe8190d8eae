"""Near-optimal reference returns for the dashboards' curves, computed once and cached in the data dir."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import plants
from learners.optimal import reference_return

GRID = 401
_lock = threading.Lock()


def reference(plant: str, data_dir: Path) -> dict[str, Any]:
    spec = plants.spec(plant)
    if spec.state_dim != 2 or spec.episodic:
        return {
            "plant": plant,
            "mean_return": None,
            "grid": None,
            "note": "no near-optimal reference: value iteration on a fine grid is not tractable for this plant",
        }
    path = data_dir / f"reference-{plant}-{GRID}.json"
    with _lock:
        if path.is_file():
            cached: dict[str, Any] = json.loads(path.read_text())
            return cached
        ref = reference_return(spec, GRID)
        out = {
            "plant": plant,
            "mean_return": ref.mean_return,
            "grid": GRID,
            "note": f"value iteration, {GRID}x{GRID} grid, bilinear interpolation, average over X0",
        }
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(out))
        tmp.replace(path)
        return out
