"""Dependencies shared by routes, as ``Annotated`` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path, Query, Request

from backend.config import Settings
from backend.state import LabState
from storage import Repository


def get_lab_state(request: Request) -> LabState:
    state: LabState = request.app.state.lab
    return state


def get_app_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.lab.settings
    return settings


def get_repo(request: Request) -> Repository:
    repo: Repository = request.app.state.lab.repo
    return repo


LabDep = Annotated[LabState, Depends(get_lab_state)]
RepoDep = Annotated[Repository, Depends(get_repo)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


MAX_INT = 2**63 - 1
"""The largest integer SQLite (a signed 64-bit column) holds: ids and indices past it are 422, not a 500."""

SessionId = Annotated[int, Path(ge=1, le=MAX_INT, description="session id")]
ExperimentId = Annotated[int, Path(ge=1, le=MAX_INT, description="experiment id")]
TrajectoryIndex = Annotated[int, Path(ge=0, le=MAX_INT, description="trajectory index l")]
Offset = Annotated[int, Query(ge=0, le=MAX_INT)]
Since = Annotated[int, Query(ge=-1, le=MAX_INT, description="only points after this trajectory index")]
OptionalIndex = Annotated[int | None, Query(ge=0, le=MAX_INT)]
OptionalExperiment = Annotated[int | None, Query(ge=1, le=MAX_INT)]
