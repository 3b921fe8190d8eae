"""Sessions: create, list, inspect, control, and read their data (curve, policy map, trajectories, samples)."""

from __future__ import annotations

import asyncio
import dataclasses
import io
import time
from typing import Annotated, Any, Literal

import numpy as np
import orjson
from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import Response, StreamingResponse
from starlette.concurrency import run_in_threadpool

import plants
from backend.api.deps import (
    MAX_INT,
    NUMBERS,
    ComputeDep,
    HeavySlot,
    LabDep,
    Offset,
    OptionalIndex,
    RepoDep,
    SessionDep,
    SessionId,
    Since,
    TrajectoryIndex,
    snapshot_or_404,
)
from backend.api.errors import conflict, invalid, invalid_all, invalid_query, not_found
from backend.api.schemas import (
    CSV,
    SamplePage,
    SessionCreate,
    SessionEventOut,
    SessionOut,
    SessionPatch,
)
from backend.config import Settings
from backend.lifecycle import lifecycle
from backend.rigs.protocol import valid_id
from backend.services import plant_identity, rig_control
from backend.services.budget import estimate, over_budget, queue_refusal
from backend.services.policy_map import policy_answer
from backend.services.session_status import FINAL, Action, refusal
from backend.services.workers import KILL_AFTER, STOP_GRACE
from backend.state import LabState
from learners import ALGORITHMS, resolve
from learners.config import ConfigError
from storage import SessionRecord
from storage.export import csv_chunks, write_npz

router = APIRouter(prefix="/sessions", tags=["sessions"])


INFO_WAIT = 0.25
"""Seconds a session's creation waits for the info of a rig the directory has no answer from yet."""


def session_out(lab: LabState, rec: SessionRecord) -> SessionOut:
    """A session as the API answers it: with where it runs and, on a rig, its rig's stop acknowledgement."""
    return SessionOut.of(
        rec,
        lab.pool.placement(rec.id),
        stop_acknowledged=rig_control.stop_acknowledged(lab, rec.source),
        ingest=lab.pool.ingest_of(rec.id),
    )


def allow_on_rig(lab: LabState, session: SessionRecord) -> None:
    """409 while the session's rig has not confirmed its last emergency stop (it may not be safe)."""
    reason = rig_control.rig_refusal(lab, session.source)
    if reason is not None:
        conflict(reason)


def allow_plant(lab: LabState, session: SessionRecord) -> None:
    """409 where the session's plant is gone from this lab or is not the one it ran (its fingerprint)."""
    reason = plant_identity.run_refusal(lab.repo, session)
    if reason is not None:
        conflict(reason)


def allow(action: Action, session: SessionRecord) -> None:
    """409 unless the session's status allows ``action`` (the status machine: services/session_status)."""
    reason = refusal(action, session.id, session.status)
    if reason is not None:
        conflict(reason)


def resolve_config(
    plant: str,
    algorithm: str,
    params: dict[str, Any],
    trajectories: int | None,
    settings: Settings | None = None,
) -> dict[str, Any]:
    """The full configuration, or 422 naming the field that is wrong (or, with the lab's settings, the
    budget a run of this size would break)."""
    overrides = dict(params)
    if trajectories is not None:
        overrides["trajectories"] = trajectories
    try:
        cfg = resolve(algorithm, plant, overrides, strict=True)
    except ConfigError as exc:
        invalid_all(
            [
                ((e.field,) if e.field in ("plant", "algorithm") else ("params", e.field), str(e))
                for e in exc.errors
            ]
        )
    algo = ALGORITHMS[algorithm]
    if not algo.available():
        invalid(("algorithm",), f"{algorithm}: {algo.install or 'not installed here'}")
    config = dataclasses.asdict(cfg)
    if settings is not None:
        problem = over_budget(
            estimate(plant, config), memory_budget=settings.session_memory_budget, data_dir=settings.data_dir
        )
        if problem is not None:
            invalid(("trajectories",), problem)
    return config


def source_of(lab: LabState, plant: str, source: str | dict[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """('simulated' or 'rig:<id>', rig options), or 422 naming what is wrong."""
    if source is None or source == "simulated":
        return "simulated", {}
    if not isinstance(source, dict) or "rig" not in source or set(source) - {"rig", "teleport"}:
        invalid(("source",), "source: 'simulated' or {'rig': '<id>', 'teleport': false}")
    rig_id = str(source["rig"])
    if not valid_id(rig_id):
        invalid(("source", "rig"), f"rig id {rig_id!r} is invalid: 1-64 ASCII letters, digits, '-' or '_'")
    unconfirmed = rig_control.rig_refusal(lab, f"rig:{rig_id}")
    if unconfirmed is not None:
        invalid(("source", "rig"), unconfirmed)
    listed = lab.rigs.entry(rig_id) if lab.rigs is not None else None
    if listed is not None and listed.info_problem is not None:
        invalid(("source", "rig"), f"rig {rig_id!r} is invalid: {listed.info_problem}")
    if lab.rigs is None or not lab.rigs.is_online(rig_id):
        online = [] if lab.rigs is None else lab.rigs.online()
        invalid(("source", "rig"), f"rig {rig_id!r} is not online; online rigs: {online}")
    # what the directory asked in the background (every second); asked now, briefly, only for a rig it has
    # no answer from yet: a silent rig must not hold a request for seconds
    entry = lab.rigs.entry(rig_id)
    if entry is None or entry.info is None or not entry.instances:
        entry = lab.rigs.refresh(rig_id, timeout=INFO_WAIT)
    info = entry.info if entry is not None and entry.instances else None
    if info is None:
        invalid(("source", "rig"), f"rig {rig_id!r} does not answer its info query")
    if entry is not None and entry.info_problem is not None:
        invalid(("source", "rig"), f"rig {rig_id!r} is invalid: {entry.info_problem}")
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
    if not teleport and not plants.spec(plant).rig_reaches_eval_states:
        # the lab drives the pendulum to a start (IV-A3) and the goalkeeper sets up its own shots; for the
        # manipulator it has no procedure, so its evaluation starts need a rig that places them
        invalid(
            ("source", "teleport"),
            f"rig {rig_id!r}: the lab cannot drive a {plant} to its evaluation states; "
            + ("create the session with teleport: true" if can_teleport else "this rig cannot teleport"),
        )
    return f"rig:{rig_id}", {"teleport": teleport}


@router.post("", status_code=201, response_model=SessionOut)
def create_session(body: SessionCreate, lab: LabDep) -> SessionOut:
    config = resolve_config(body.plant, body.algorithm, body.params, body.trajectories, lab.settings)
    source, rig_options = source_of(lab, body.plant, body.source)
    if rig_options:
        config["rig"] = rig_options
    repo = lab.repo
    sid = repo.create_session(
        plant=body.plant,
        algorithm=body.algorithm,
        config=config,
        seed=body.seed,
        source=source,
        plant_identity=plant_identity.identity(body.plant),
    )
    lifecycle("session.created", session=sid, plant=body.plant, algorithm=body.algorithm, source=source)
    return session_out(lab, repo.get_session(sid))


@router.get("/{session_id}", response_model=SessionOut)
def get_session(session: SessionDep, lab: LabDep) -> SessionOut:
    return session_out(lab, session)


def room_in_queue(lab: LabState) -> None:
    """503 with Retry-After when the lab's queue is full."""
    refused = queue_refusal(lab.pool.queued(), 1, limit=lab.settings.max_queued_sessions)
    if refused is not None:
        raise HTTPException(status_code=503, detail=refused, headers={"Retry-After": "30"})


@router.patch("/{session_id}", response_model=SessionOut)
def annotate_session(session: SessionDep, body: SessionPatch, lab: LabDep) -> SessionOut:
    """Name, tag or annotate a run, in any status (the user's words, not the run's data)."""
    given = body.model_dump(exclude_unset=True)
    if "tags" in given:
        given["tags"] = list(dict.fromkeys(t.strip() for t in given["tags"]))  # each once, in order
    if "name" in given:
        given["name"] = (given["name"] or "").strip() or None
    lab.repo.annotate(session.id, **given)
    lab.hub.publish("sessions", {"type": "changed", "ids": [session.id]})  # other pages' run tables
    return session_out(lab, lab.repo.get_session(session.id))


@router.post("/{session_id}/start", response_model=SessionOut)
def start_session(session: SessionDep, lab: LabDep) -> SessionOut:
    allow("start", session)
    allow_plant(lab, session)
    allow_on_rig(lab, session)
    room_in_queue(lab)
    lab.pool.submit(session.id)
    lifecycle("session.started", session=session.id)
    return session_out(lab, lab.repo.get_session(session.id))


@router.post("/{session_id}/resume", response_model=SessionOut)
def resume_session(session: SessionDep, lab: LabDep) -> SessionOut:
    allow("resume", session)
    allow_plant(lab, session)
    allow_on_rig(lab, session)
    room_in_queue(lab)
    lab.pool.submit(session.id)
    lifecycle("session.resumed", session=session.id, by="user")
    return session_out(lab, lab.repo.get_session(session.id))


@router.post("/{session_id}/pause", response_model=SessionOut)
def pause_session(session: SessionDep, lab: LabDep) -> SessionOut:
    allow("pause", session)
    if not lab.pool.pause(session.id):
        conflict(f"session {session.id} has ended meanwhile; there is nothing to pause")
    return session_out(lab, lab.repo.get_session(session.id))


@router.post("/{session_id}/stop", response_model=SessionOut)
def stop_session(session: SessionDep, lab: LabDep) -> SessionOut:
    winding_down = session.source.startswith("rig:") and lab.pool.running_on(session.source) == session.id
    if session.status in FINAL and winding_down:
        rig_control.stop_session(
            lab, session.id
        )  # stopped, but its worker still winds down: tell the rig again
    allow("stop", session)
    # the emergency stop: halt the worker, latch the rig safe, mark it stopped — in that order
    rig_control.stop_session(lab, session.id)
    return session_out(lab, lab.repo.get_session(session.id))


@router.delete("/{session_id}", status_code=204)
async def delete_session(session: SessionDep, lab: LabDep) -> None:
    allow("delete", session)
    # Stopped, but its worker may still be finishing a step (a learning stage): it ends within the pool's
    # stop grace and kill delay, whatever it does. Waited for without holding a thread (a DELETE held one
    # for 30 s); the rows then go in the writer's own time.
    deadline = time.monotonic() + STOP_GRACE + KILL_AFTER + 2.0
    while lab.pool.is_active(session.id):
        if time.monotonic() > deadline:
            raise HTTPException(
                status_code=409,
                detail=f"session {session.id} is {session.status} but its worker has not ended yet; try again",
                headers={"Retry-After": "2"},
            )
        await asyncio.sleep(0.02)
    await run_in_threadpool(lab.repo.delete_session, session.id)


@router.get("/{session_id}/events", response_model=list[SessionEventOut])
def get_events(
    rec: SessionDep,
    repo: RepoDep,
    since: Annotated[int, Query(ge=0, le=MAX_INT, description="only lines after this id")] = 0,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
) -> list[dict[str, Any]]:
    """The session's lifecycle, oldest first: every status with its reason, each run's epoch and
    placement, interruptions and who resumed it."""
    return repo.events(rec.id, since_id=since, limit=limit)


@router.get("/{session_id}/curve")
async def get_curve(
    session_id: SessionId,
    repo: RepoDep,
    since: Since = -1,
    compute: Annotated[
        bool,
        Query(description="each point also with the updates made by then and the compute (wall) seconds"),
    ] = False,
) -> list[dict[str, Any]]:
    # the hottest route (every open page polls or resyncs it): two indexed reads, done on the event loop
    # instead of a thread hop
    points = repo.curve(session_id, since=since, compute=compute)
    if not points and not repo.session_exists(session_id):
        not_found(f"session {session_id} does not exist")
    return points


@router.get("/{session_id}/metrics")
def get_metrics(rec: SessionDep, repo: RepoDep, since: Since = -1) -> dict[str, Any]:
    """Every series the session's learning stages reported (a learner's own scalars — loss, TD error,
    updates —, the exploration's strength, the replay set's size, the stage's seconds), each by
    trajectory l and interaction time, as the curve is; ``since``: only after trajectory l."""
    ts = plant_identity.spec_of(repo, rec).ts
    series = repo.metrics(rec.id, since=since)
    return {
        "names": sorted(series),
        "series": {
            name: {
                "l": s["l"],
                "interaction_time": [None if k is None else k * ts for k in s["k"]],
                "value": s["value"],
            }
            for name, s in series.items()
        },
    }


@router.get("/{session_id}/policy", response_model=dict[str, Any])
def get_policy(
    rec: SessionDep,
    lab: LabDep,
    repo: RepoDep,
    _slot: HeavySlot,
    compute: ComputeDep,
    l: OptionalIndex = None,
    resolution: Annotated[int, Query(ge=2, le=400)] = 50,
    dims: Annotated[
        str, Query(pattern=r"^[0-9]{1,2},[0-9]{1,2}$", description="two state dimensions")
    ] = "0,1",
    fixed: Annotated[
        str | None, Query(pattern=NUMBERS, max_length=400, description="the other dimensions' values")
    ] = None,
) -> Response:
    snap = snapshot_or_404(repo, rec, l)
    allow_plant(lab, rec)
    try:
        parts = [int(d) for d in dims.split(",")]
        if len(parts) != 2:
            raise ValueError(f"dims: two comma-separated state dimensions, got {dims!r}")
        answer = compute.run(
            policy_answer,
            rec.plant,
            rec.algorithm,
            rec.config,
            snap.theta,
            header={"l": snap.l, "interaction_time": snap.interaction_time},
            dims=(parts[0], parts[1]),
            resolution=resolution,
            fixed=None if fixed is None else [float(v) for v in fixed.split(",")],
        )
    except ValueError as exc:
        invalid_query(str(exc))
    return Response(answer, media_type="application/json")


@router.get("/{session_id}/trajectories/{l}")
def get_trajectory(rec: SessionDep, l: TrajectoryIndex, repo: RepoDep) -> dict[str, Any]:
    blocks = repo.blocks(rec.id, from_l=l, to_l=l)
    if not blocks:
        not_found(f"session {rec.id} has no trajectory {l}")
    b = blocks[0]
    meta = next((t for t in repo.trajectories(rec.id) if t["l"] == l), {})
    ts = plant_identity.spec_of(repo, rec).ts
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
        # per sample: not one sampling period, kept out of replay (the timing's `broken` says why)
        "broken": None if b.broken is None else b.broken.tolist(),
    }


SAMPLE_COLUMNS = ("k", "l", "tau", "x", "u", "x_next", "r", "broken")
MAX_READ = 2_000_000
"""Most samples one page reads (limit × every): ~130 MB of columns at most, transient."""


@router.get("/{session_id}/samples", response_model=SamplePage)
def get_samples(
    rec: SessionDep,
    repo: RepoDep,
    _slot: HeavySlot,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=100_000)] = 1000,
    every: Annotated[
        int, Query(ge=1, le=1_000_000, description="every this-many-th sample from offset (a thinned view)")
    ] = 1,
    fields: Annotated[
        str | None,
        Query(max_length=60, description="comma-separated columns of k, l, tau, x, u, x_next, r, broken"),
    ] = None,
) -> Response:
    """A page of the stored samples; ``every`` and ``fields`` take only what a view draws (the visited
    states' dots: 600 states, not all 60 000 samples with every column)."""
    cols: tuple[str, ...] = SAMPLE_COLUMNS
    if fields is not None:
        cols = tuple(f.strip() for f in fields.split(",") if f.strip())
        unknown = sorted(set(cols) - set(SAMPLE_COLUMNS))
        if unknown or not cols:
            invalid_query(f"fields: columns of {', '.join(SAMPLE_COLUMNS)}; got {fields!r}")
    if limit * every > MAX_READ:
        invalid_query(f"limit × every: at most {MAX_READ} samples read a page, asked {limit * every}")
    total, arrays = repo.sample_page(rec.id, offset, (limit - 1) * every + 1)
    arrays = {c: a[::every] for c, a in arrays.items()}
    # the arrays encoded straight from numpy (orjson): the route's generic serialization turned up to
    # 100 000 × 8 numbers into Python objects and validated each (166 ms for 60 000 samples)
    payload = {
        "total": total,
        "offset": offset,
        "every": every,
        "samples": {c: np.ascontiguousarray(arrays[c]) for c in cols},
    }
    return Response(orjson.dumps(payload, option=orjson.OPT_SERIALIZE_NUMPY), media_type="application/json")


@router.get("/{session_id}/export", response_class=StreamingResponse, responses=CSV)
def export(
    rec: SessionDep,
    repo: RepoDep,
    _slot: HeavySlot,
    format: Literal["csv", "npz"] = "csv",
    what: Literal["samples", "curve", "trajectories", "metrics"] = "samples",
) -> Response:
    if format == "npz":
        # numpy's .npz is a zip written in one piece: built in memory (a sample page's bound applies to the
        # session as a whole: its stored size was checked against the budget at creation)
        buffer = io.BytesIO()
        write_npz(repo, rec.id, what, buffer)
        return Response(
            buffer.getvalue(),
            media_type="application/zip",
            headers={"Content-Disposition": f'attachment; filename="session-{rec.id}-{what}.npz"'},
        )
    return StreamingResponse(
        csv_chunks(repo, rec.id, what),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="session-{rec.id}-{what}.csv"'},
    )
