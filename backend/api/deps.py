"""Dependencies shared by routes, as ``Annotated`` aliases."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query, Request

from backend.api.errors import conflict, not_found
from backend.config import Settings
from backend.services.compute import ComputePool
from backend.state import LabState
from storage import ExperimentRecord, NotFoundError, Repository, SessionRecord, Snapshot, SweepRecord


def get_lab_state(request: Request) -> LabState:
    state: LabState = request.app.state.lab
    return state


def get_compute(request: Request) -> ComputePool:
    compute = request.app.state.lab.compute
    assert isinstance(compute, ComputePool)
    return compute


def get_app_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.lab.settings
    return settings


def get_repo(request: Request) -> Repository:
    repo: Repository = request.app.state.lab.repo
    return repo


LabDep = Annotated[LabState, Depends(get_lab_state)]


def heavy_slot(request: Request) -> Iterator[None]:
    """A slot of the lab's heavy reads for the request's time, or 503 with Retry-After when all are taken."""
    lab: LabState = request.app.state.lab
    if not lab.heavy.acquire(blocking=False):
        raise HTTPException(
            status_code=503,
            detail=f"the lab is answering {lab.settings.heavy_reads} heavy reads already: retry in a second",
            headers={"Retry-After": "1"},
        )
    try:
        yield
    finally:
        lab.heavy.release()


HeavySlot = Annotated[None, Depends(heavy_slot)]
"""Declared by the routes that compute or read much (policy maps, rollouts, sample pages, exports)."""
RepoDep = Annotated[Repository, Depends(get_repo)]
ComputeDep = Annotated[ComputePool, Depends(get_compute)]
"""The processes heavy reads compute in."""
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


MAX_INT = 2**63 - 1
"""The largest integer SQLite (a signed 64-bit column) holds: ids and indices past it are 422, not a 500."""

SessionId = Annotated[int, Path(ge=1, le=MAX_INT, description="session id")]
ExperimentId = Annotated[int, Path(ge=1, le=MAX_INT, description="experiment id")]
SweepId = Annotated[int, Path(ge=1, le=MAX_INT, description="sweep id")]
TrajectoryIndex = Annotated[int, Path(ge=0, le=MAX_INT, description="trajectory index l")]
Offset = Annotated[int, Query(ge=0, le=MAX_INT)]
Since = Annotated[int, Query(ge=-1, le=MAX_INT, description="only points after this trajectory index")]
OptionalIndex = Annotated[int | None, Query(ge=0, le=MAX_INT)]
NUMBERS = r"^[-+]?[0-9.]+([eE][-+]?[0-9]+)?(,[-+]?[0-9.]+([eE][-+]?[0-9]+)?)*$"
"""A query value of comma-separated decimal numbers (a state): schema-checked, so a fuzzer knows the form."""
OptionalExperiment = Annotated[int | None, Query(ge=1, le=MAX_INT)]


def session_or_404(session_id: SessionId, repo: RepoDep) -> SessionRecord:
    try:
        return repo.get_session(session_id)
    except NotFoundError as exc:
        not_found(str(exc))


SessionDep = Annotated[SessionRecord, Depends(session_or_404)]
"""The session named by the path's ``session_id``, or 404."""


def experiment_or_404(experiment_id: ExperimentId, repo: RepoDep) -> ExperimentRecord:
    try:
        return repo.get_experiment(experiment_id)
    except NotFoundError as exc:
        not_found(str(exc))


ExperimentDep = Annotated[ExperimentRecord, Depends(experiment_or_404)]
"""The experiment named by the path's ``experiment_id``, or 404."""


def sweep_or_404(sweep_id: SweepId, repo: RepoDep) -> SweepRecord:
    try:
        return repo.get_sweep(sweep_id)
    except NotFoundError as exc:
        not_found(str(exc))


SweepDep = Annotated[SweepRecord, Depends(sweep_or_404)]
"""The sweep named by the path's ``sweep_id``, or 404."""


def snapshot_or_404(repo: Repository, session: SessionRecord, l: int | None = None) -> Snapshot:
    """The session's snapshot after trajectory l (default: the latest); 404 for an l it has none at, 409
    when it has none yet (the session exists, it has not learned anything: ask again later)."""
    snap = repo.latest_snapshot(session.id) if l is None else repo.snapshot_at(session.id, l)
    if snap is None:
        if l is None:
            conflict(f"session {session.id} has no policy snapshot yet: it has not learned from a trajectory")
        not_found(f"session {session.id} has no policy snapshot at l = {l}")
    return snap
