"""Rigs as a resource: what each rig id says and does now, and a stop for a rig whatever runs on it."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from backend.api.deps import LabDep, Offset
from backend.api.errors import not_found
from backend.api.schemas import RigOut, RigSafeOut
from backend.rigs.directory import RigEntry
from backend.rigs.protocol import OUTCOMES
from backend.services.rig_control import estop_rig, stop_session
from backend.state import LabState

router = APIRouter(prefix="/rigs", tags=["rigs"])


def rig_out(lab: LabState, entry: RigEntry) -> RigOut:
    info = entry.info or {}
    state = entry.last_state
    stop = lab.stops.status(entry.rig) if lab.stops is not None else None
    return RigOut.model_validate(
        {
            "rig": entry.rig,
            "valid": entry.valid,
            "id_valid": entry.id_valid,
            "online": entry.online,
            "conflict": entry.conflict,
            "instances": entry.instance_count,
            "problem": entry.problem
            or (f"{entry.instances} rigs answer for this id" if entry.conflict else None),
            "plant": info.get("plant"),
            "protocol": info.get("protocol"),
            "can_teleport": info.get("can_teleport"),
            "watchdog": info.get("watchdog"),
            "ts": info.get("ts"),
            "session": lab.pool.running_on(f"rig:{entry.rig}"),
            "stop": None if stop is None else stop.view(),
            "last_state": None
            if state is None
            else {
                "k": state.k,
                "rig_time": state.rig_time,
                "state": state.state.tolist(),
                "flags": state.flags,
                "applied": None if state.applied is None else state.applied.tolist(),
                "outcome": state.outcome if state.outcome in OUTCOMES.values() else None,
                "age_s": None if entry.last_state_at is None else round(_age(entry), 3),
            },
        }
    )


def _age(entry: RigEntry) -> float:
    import time

    return time.monotonic() - (entry.last_state_at or 0.0)


def _entry(lab: LabState, rig_id: str) -> RigEntry:
    entry = lab.rigs.entry(rig_id) if lab.rigs is not None else None
    if entry is None:
        not_found(f"rig {rig_id!r} is not known (never seen online)")
    return entry


@router.get("", response_model=list[RigOut])
def list_rigs(
    lab: LabDep, offset: Offset = 0, limit: Annotated[int, Query(ge=1, le=1000)] = 100
) -> list[RigOut]:
    """Rig ids seen since the lab started (at most ``directory.MAX_RIGS``, the longest offline making room
    for new ones), by id, a page at a time: online or not, valid or not, in conflict or not."""
    if lab.rigs is None:
        return []
    return [rig_out(lab, e) for e in lab.rigs.entries(offset, limit)]


@router.get("/{rig_id}", response_model=RigOut)
def get_rig(rig_id: str, lab: LabDep) -> RigOut:
    return rig_out(lab, _entry(lab, rig_id))


@router.post("/{rig_id}/safe", response_model=RigSafeOut)
def make_safe(rig_id: str, lab: LabDep) -> RigSafeOut:
    """The emergency stop of a rig: the session driving it is stopped, the rig latched safe, sessions
    waiting for it are paused."""
    entry = _entry(lab, rig_id)
    session = lab.pool.running_on(f"rig:{rig_id}")
    if session is not None:
        ms = stop_session(lab, session)
    else:
        # a rig whose info is wrong gets its stop too: only an id that cannot be a key expression does not
        ms = estop_rig(lab, rig_id) if entry.id_valid else None
    stop = lab.stops.status(rig_id) if lab.stops is not None and entry.id_valid else None
    confirmed = stop is not None and stop.confirmed
    return RigSafeOut(
        rig=rig_id, acknowledged=confirmed, stop_acknowledged=confirmed, safe_ms=ms, stopped_session=session
    )
