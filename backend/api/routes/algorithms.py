"""``GET /api/algorithms``: each algorithm with its hyperparameters — type, range, default per plant, doc."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

import plants
from learners import ALGORITHMS, describe

router = APIRouter(tags=["algorithms"])


@router.get("/algorithms")
def list_algorithms() -> list[dict[str, Any]]:
    return [
        {
            "name": name,
            "summary": info.summary,
            "hyperparameters": {plant: describe(name, plant) for plant in plants.names()},
        }
        for name, info in ALGORITHMS.items()
    ]
