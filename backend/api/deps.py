"""Dependencies shared by routes, as ``Annotated`` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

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
