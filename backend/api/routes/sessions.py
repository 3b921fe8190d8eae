"""Sessions: create, list, inspect, control, and read their data (curve, policy map, trajectories, samples)."""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any

import numpy as np
import orjson
from fastapi import APIRouter, Query
from fastapi.responses import Response, StreamingResponse

import plants
from backend.api.deps import (
    LabDep,
    Offset,
    OptionalExperiment,
    OptionalIndex,
    RepoDep,
    SessionId,
    Since,
    TrajectoryIndex,
)
from backend.api.errors import conflict, invalid, not_found
from backend.api.schemas import CSV, Progress, SamplePage, SessionCreate, SessionOut, SessionPage
from backend.lifecycle import lifecycle
from backend.rigs.protocol import valid_id
from backend.services import rig_control
from backend.services.policy_map import policy_map
from backend.state import LabState
from learners import resolve
from learners.config import ConfigError
from storage import NotFoundError, Repository, SessionRecord
from storage.export import csv_chunks

router = APIRouter(prefix="/sessions", tags=["sessions"])

FINAL = ("finished", "stopped", "failed")


def session_out(repo: Repository, rec: SessionRecord) -> SessionOut:
    total = int(rec.config.get("trajectories", 0))
    ts = plants.spec(rec.plant).ts
    return SessionOut(
        id=rec.id,
        experiment_id=rec.experiment_id,
        plant=rec.plant,
        source=rec.source,
        algorithm=rec.algorithm,
        seed=rec.seed,
        status=rec.status,
        config=rec.config,
        created_at=rec.created_at,
        started_at=rec.started_at,
        finished_at=rec.finished_at,
        error=rec.error,
        paused_by=rec.paused_by,
        progress=Progress(
            trajectories=rec.trajectories,
            total_trajectories=total,
            samples=rec.samples,
            interaction_seconds=rec.samples * ts,
            updates=rec.updates,
            exploration=rec.exploration,
            latest_return=rec.latest_return,
        ),
    )


def load(repo: Repository, session_id: int) -> SessionRecord:
    try:
        return repo.get_session(session_id)
    except NotFoundError as exc:
        not_found(str(exc))


def resolve_config(
    plant: str, algorithm: str, params: dict[str, Any], trajectories: int | None
) -> dict[str, Any]:
    """The full configuration, or 422 naming the field that is wrong."""
    if plant not in plants.names():
        invalid(("plant",), f"unknown plant {plant!r}; allowed: {list(plants.names())}")
    overrides = dict(params)
    if trajectories is not None:
        overrides["trajectories"] = trajectories
    try:
        cfg = resolve(algorithm, plant, overrides, strict=True)
    except ConfigError as exc:
        invalid(("algorithm",) if exc.field == "algorithm" else ("params", exc.field), str(exc))
    if cfg.rbf_points is not None and len(cfg.rbf_points) != plants.spec(plant).state_dim:
        invalid(
            ("params", "rbf_points"),
            f"rbf_points: need {plants.spec(plant).state_dim} values, one per state dimension of the {plant}",
        )
    return dataclasses.asdict(cfg)


def source_of(lab: LabState, plant: str, source: str | dict[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """('simulated' or 'rig:<id>', rig options), or 422 naming what is wrong."""
    if source is None or source == "simulated":
        return "simulated", {}
    if not isinstance(source, dict) or "rig" not in source or set(source) - {"rig", "teleport"}:
        invalid(("source",), "source: 'simulated' or {'rig': '<id>', 'teleport': false}")
    rig_id = str(source["rig"])
    if not valid_id(rig_id):
        invalid(("source", "rig"), f"rig id {rig_id!r} is invalid: 1-64 ASCII letters, digits, '-' or '_'")
    if lab.rigs is None or not lab.rigs.is_online(rig_id):
        online = [] if lab.rigs is None else lab.rigs.online()
        invalid(("source", "rig"), f"rig {rig_id!r} is not online; online rigs: {online}")
    entry = lab.rigs.refresh(rig_id)
    info = entry.info if entry is not None and entry.instances else None
    if info is None:
        invalid(("source", "rig"), f"rig {rig_id!r} does not answer its info query")
    if entry is not None and entry.conflict:
        invalid(("source", "rig"), f"rig {rig_id!r} conflict: {entry.instances} rigs answer for this id")
    if info.get("plant") != plant:
        invalid(("plant",), f"rig {rig_id!r} is a {info.get('plant')}, not a {plant}")
    teleport = source.get("teleport", False)
    if not isinstance(teleport, bool):
        invalid(("source", "teleport"), "teleport: true or false")
    can_teleport = bool(info.get("can_teleport", False))
    if teleport and not can_teleport:
        invalid(("source", "teleport"), f"rig {rig_id!r} cannot teleport (its info says can_teleport: false)")
    if not teleport and plant == "manipulator":
        # the lab has a procedure to drive the pendulum to a start (IV-A3), and the goalkeeper sets up its
        # own shots; for the manipulator it has none, so its evaluation starts need a rig that places them
        invalid(
            ("source", "teleport"),
            f"rig {rig_id!r}: the lab cannot drive a manipulator to its evaluation states; "
            + ("create the session with teleport: true" if can_teleport else "this rig cannot teleport"),
        )
    return f"rig:{rig_id}", {"teleport": teleport}


@router.post("", status_code=201, response_model=SessionOut)
def create_session(body: SessionCreate, lab: LabDep) -> SessionOut:
    config = resolve_config(body.plant, body.algorithm, body.params, body.trajectories)
    source, rig_options = source_of(lab, body.plant, body.source)
    if rig_options:
        config["rig"] = rig_options
    repo = lab.repo
    sid = repo.create_session(
        plant=body.plant, algorithm=body.algorithm, config=config, seed=body.seed, source=source
    )
    lifecycle("session.created", session=sid, plant=body.plant, algorithm=body.algorithm, source=source)
    return session_out(repo, repo.get_session(sid))


@router.get("", response_model=SessionPage)
def list_sessions(
    repo: RepoDep,
    status: str | None = None,
    plant: str | None = None,
    algorithm: str | None = None,
    experiment: OptionalExperiment = None,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> SessionPage:
    items = repo.list_sessions(
        status=status, plant=plant, algorithm=algorithm, experiment_id=experiment, offset=offset, limit=limit
    )
    return SessionPage(items=[session_out(repo, r) for r in items], offset=offset, limit=limit)


@router.get("/{session_id}", response_model=SessionOut)
def get_session(session_id: SessionId, repo: RepoDep) -> SessionOut:
    return session_out(repo, load(repo, session_id))


@router.post("/{session_id}/start", response_model=SessionOut)
def start_session(session_id: SessionId, lab: LabDep) -> SessionOut:
    rec = load(lab.repo, session_id)
    if rec.status not in ("created",):
        conflict(f"session {session_id} is {rec.status}; only a created session can be started (use resume)")
    lab.pool.submit(session_id)
    lifecycle("session.started", session=session_id)
    return session_out(lab.repo, lab.repo.get_session(session_id))


@router.post("/{session_id}/resume", response_model=SessionOut)
def resume_session(session_id: SessionId, lab: LabDep) -> SessionOut:
    rec = load(lab.repo, session_id)
    if rec.status not in ("paused", "interrupted"):
        conflict(f"session {session_id} is {rec.status}; only a paused or interrupted session can be resumed")
    lab.pool.submit(session_id)
    lifecycle("session.resumed", session=session_id, by="user")
    return session_out(lab.repo, lab.repo.get_session(session_id))


@router.post("/{session_id}/pause", response_model=SessionOut)
def pause_session(session_id: SessionId, lab: LabDep) -> SessionOut:
    rec = load(lab.repo, session_id)
    if rec.status not in ("queued", "running") or not lab.pool.pause(session_id):
        conflict(f"session {session_id} is {rec.status}; only a queued or running session can be paused")
    return session_out(lab.repo, lab.repo.get_session(session_id))


@router.post("/{session_id}/stop", response_model=SessionOut)
def stop_session(session_id: SessionId, lab: LabDep) -> SessionOut:
    rec = load(lab.repo, session_id)
    if rec.status in FINAL:
        if rec.source.startswith("rig:") and lab.pool.running_on(rec.source) == session_id:
            rig_control.stop_session(
                lab, session_id
            )  # stopped, but its worker still winds down: the rig is told again
        conflict(f"session {session_id} is already {rec.status}")
    # the emergency stop: halt the worker, latch the rig safe, mark it stopped — in that order
    rig_control.stop_session(lab, session_id)
    return session_out(lab.repo, lab.repo.get_session(session_id))


@router.delete("/{session_id}", status_code=204)
def delete_session(session_id: SessionId, lab: LabDep) -> None:
    rec = load(lab.repo, session_id)
    if rec.status in ("queued", "running"):
        conflict(f"session {session_id} is {rec.status}; stop it before deleting")
    # stopped, but its worker may still be finishing a step (a learning stage): let it end first
    if lab.pool.is_active(session_id) and not lab.pool.wait_ended(session_id, timeout=30):
        conflict(f"session {session_id} is {rec.status} but its worker has not ended yet; try again")
    lab.repo.delete_session(session_id)


@router.get("/{session_id}/curve")
async def get_curve(session_id: SessionId, repo: RepoDep, since: Since = -1) -> list[dict[str, Any]]:
    # the hottest route (every open page polls or resyncs it): two indexed reads, done on the event loop
    # instead of a thread hop
    points = repo.curve(session_id, since=since)
    if not points and not repo.session_exists(session_id):
        not_found(f"session {session_id} does not exist")
    return points


@router.get("/{session_id}/policy")
def get_policy(
    session_id: SessionId,
    repo: RepoDep,
    l: OptionalIndex = None,
    resolution: Annotated[int, Query(ge=2, le=400)] = 50,
    dims: str = "0,1",
    fixed: str | None = None,
) -> dict[str, Any]:
    rec = load(repo, session_id)
    snap = repo.latest_snapshot(session_id) if l is None else repo.snapshot_at(session_id, l)
    if snap is None:
        not_found(f"session {session_id} has no policy snapshot" + ("" if l is None else f" at l = {l}"))
    try:
        parts = [int(d) for d in dims.split(",")]
        if len(parts) != 2:
            raise ValueError(f"dims: two comma-separated state dimensions, got {dims!r}")
        dim_pair = (parts[0], parts[1])
        fixed_values = None if fixed is None else [float(v) for v in fixed.split(",")]
        points = rec.config.get("rbf_points")
        out = policy_map(
            rec.plant,
            snap.theta,
            rbf_points=None if points is None else tuple(points),
            dims=dim_pair,
            resolution=resolution,
            fixed=fixed_values,
        )
    except ValueError as exc:
        raise_query(str(exc))
    return {"l": snap.l, "interaction_time": snap.interaction_time, **out}


def raise_query(message: str) -> None:
    from fastapi import HTTPException

    raise HTTPException(status_code=422, detail=[{"loc": ["query"], "msg": message, "type": "value_error"}])


@router.get("/{session_id}/trajectories/{l}")
def get_trajectory(session_id: SessionId, l: TrajectoryIndex, repo: RepoDep) -> dict[str, Any]:
    rec = load(repo, session_id)
    blocks = repo.blocks(session_id, from_l=l, to_l=l)
    if not blocks:
        not_found(f"session {session_id} has no trajectory {l}")
    b = blocks[0]
    meta = next((t for t in repo.trajectories(session_id) if t["l"] == l), {})
    ts = plants.spec(rec.plant).ts
    return {
        "l": l,
        "first_k": b.first_k,
        "t": [i * ts for i in range(b.count + 1)],
        "states": [*b.x.tolist(), b.x_next[-1].tolist()],
        "actions": b.u.tolist(),
        "rewards": b.r.tolist(),
        "outcome": meta.get("outcome"),
        "timing": meta.get("timing"),
        "fault": meta.get("fault"),
        "learned_from": meta.get("learned_from", True),
        "action_source": meta.get("action_source"),
        "applied_differs": None if b.applied_differs is None else b.applied_differs.tolist(),
    }


@router.get("/{session_id}/samples", response_model=SamplePage)
def get_samples(
    session_id: SessionId,
    repo: RepoDep,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=100_000)] = 1000,
) -> Response:
    load(repo, session_id)
    total, arrays = repo.sample_page(session_id, offset, limit)
    cols = ("k", "l", "tau", "x", "u", "x_next", "r")
    # the arrays encoded straight from numpy (orjson): the route's generic serialization turned up to
    # 100 000 × 8 numbers into Python objects and validated each (166 ms for 60 000 samples)
    payload = {
        "total": total,
        "offset": offset,
        "samples": {c: np.ascontiguousarray(arrays[c]) for c in cols},
    }
    return Response(orjson.dumps(payload, option=orjson.OPT_SERIALIZE_NUMPY), media_type="application/json")


@router.get("/{session_id}/export", response_class=StreamingResponse, responses=CSV)
def export(
    session_id: SessionId, repo: RepoDep, format: str = "csv", what: str = "samples"
) -> StreamingResponse:
    load(repo, session_id)
    if format != "csv":
        raise_query(
            f"format: only 'csv' over HTTP (npz: `erlab export {session_id} --format npz`), got {format!r}"
        )
    if what not in ("samples", "curve", "trajectories"):
        raise_query(f"what: 'samples', 'curve' or 'trajectories', got {what!r}")
    return StreamingResponse(
        csv_chunks(repo, session_id, what),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="session-{session_id}-{what}.csv"'},
    )
