"""``GET /api/plants``: the simulated plants with their specs."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

import plants

router = APIRouter(tags=["plants"])


@router.get("/plants")
def list_plants() -> list[dict[str, Any]]:
    return [{**plants.spec(name).to_dict(), "kind": "simulated"} for name in plants.names()]


@router.get("/plants/{name}")
def get_plant(name: str) -> dict[str, Any]:
    try:
        spec = plants.spec(name)
    except ValueError as exc:
        raise HTTPException(status_code=404, detail=str(exc)) from None
    return {**spec.to_dict(), "kind": "simulated"}
