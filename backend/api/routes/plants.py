"""``GET /api/plants``: the simulated plants with their specs."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

import plants
from backend.api.deps import LabDep, SettingsDep
from backend.services.reference import reference

router = APIRouter(tags=["plants"])


@router.get("/plants")
def list_plants(lab: LabDep) -> list[dict[str, Any]]:
    """The simulated plants, then every valid rig online (from its liveliness token and the info reply the
    directory asked for in the background: a rig that does not answer is not waited for)."""
    out = [{**plants.spec(name).to_dict(), "kind": "simulated"} for name in plants.names()]
    if lab.rigs is not None:
        for rig_id in lab.rigs.online():
            entry = lab.rigs.entry(rig_id)
            info = entry.info if entry is not None else None
            if info is not None and isinstance(info.get("spec"), dict):
                out.append(
                    {
                        **info["spec"],
                        "kind": "rig",
                        "rig": rig_id,
                        "protocol": info.get("protocol"),
                        "can_teleport": bool(info.get("can_teleport", False)),
                        "conflict": entry is not None and entry.conflict,
                    }
                )
    return out


@router.get("/plants/{name}")
def get_plant(name: str) -> dict[str, Any]:
    try:
        spec = plants.spec(name)
    except ValueError as exc:
        raise HTTPException(status_code=404, detail=str(exc)) from None
    return {**spec.to_dict(), "kind": "simulated"}


@router.get("/plants/{name}/reference")
def get_reference(name: str, settings: SettingsDep) -> dict[str, Any]:
    """The near-optimal average return over the plant's X0, where tractable (computed once, cached)."""
    if name not in plants.names():
        raise HTTPException(
            status_code=404, detail=f"unknown plant {name!r}; allowed: {list(plants.names())}"
        )
    return reference(name, settings.data_dir)
