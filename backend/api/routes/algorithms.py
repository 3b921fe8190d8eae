"""``GET /api/algorithms``: each algorithm with its hyperparameters — type, range, default per plant, doc —
and whether it can run here (the deep baselines need their optional install)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

import plants
from learners import ALGORITHMS, describe
from learners.baselines import BASELINES, INSTALL, available

router = APIRouter(tags=["algorithms"])


@router.get("/algorithms")
def list_algorithms() -> list[dict[str, Any]]:
    return [
        {
            "name": name,
            "summary": info.summary,
            "installed": name not in BASELINES or available(),
            "install": INSTALL if name in BASELINES and not available() else None,
            "hyperparameters": {plant: describe(name, plant) for plant in plants.names()},
        }
        for name, info in ALGORITHMS.items()
    ]
