"""``GET /api/algorithms``: each algorithm with its hyperparameters — type, range, default per plant, doc —
and whether it can run here (the deep baselines need their optional install)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

import plants
from learners import ALGORITHMS, describe

router = APIRouter(tags=["algorithms"])


@router.get("/algorithms")
def list_algorithms() -> list[dict[str, Any]]:
    """Every registered algorithm (the built-ins and the plug-ins'), with its origin."""
    out = []
    for name, algo in ALGORITHMS.items():
        installed = algo.available()
        out.append(
            {
                "name": name,
                "summary": algo.summary,
                "installed": installed,
                "install": None if installed else algo.install,
                "origin": algo.origin.to_dict(),
                "hyperparameters": {plant: describe(name, plant) for plant in plants.names()},
            }
        )
    return out
