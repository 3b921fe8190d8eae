"""``GET /api/plants``: every registered plant with its spec, origin, version and fingerprint, and the rigs
online; ``GET /api/plant-failures``: the plug-ins and plant files that did not load, and why."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

import plants
from backend.api.deps import LabDep, SettingsDep
from backend.services import plant_identity
from backend.services.reference import reference

router = APIRouter(tags=["plants"])


@router.get("/plant-failures")
def list_plant_failures() -> list[dict[str, str]]:
    """Each plug-in or plant file that did not load (its source and the reason); the lab runs without them
    and ``/api/health`` says it is degraded."""
    plants.refresh()
    return [f.to_dict() for f in plants.failures()]


@router.get("/plants")
def list_plants(lab: LabDep) -> list[dict[str, Any]]:
    """The simulated plants, then every valid rig online (from its liveliness token and the info reply the
    directory asked for in the background: a rig that does not answer is not waited for)."""
    plants.refresh()  # a plant file added while the lab runs is listed at once
    out = [plant_identity.describe(entry) for entry in plants.REGISTRY.entries()]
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
        entry = plants.entry(name)
    except ValueError as exc:
        raise HTTPException(status_code=404, detail=str(exc)) from None
    return plant_identity.describe(entry)


@router.get("/plants/{name}/reference")
def get_reference(name: str, settings: SettingsDep) -> dict[str, Any]:
    """The near-optimal average return over the plant's X0, where tractable (computed once, cached)."""
    if name not in plants.names():
        raise HTTPException(
            status_code=404, detail=f"unknown plant {name!r}; allowed: {list(plants.names())}"
        )
    return reference(name, settings.data_dir)
