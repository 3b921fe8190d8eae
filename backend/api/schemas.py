"""Request and response bodies of the API."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class SessionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    plant: str = Field(description="pendulum, manipulator or goalkeeper")
    algorithm: str = Field(description="one of GET /api/algorithms")
    params: dict[str, Any] = Field(default_factory=dict, description="hyperparameter overrides")
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    trajectories: int | None = Field(default=None, ge=1, le=100_000)
    source: str | dict[str, Any] | None = Field(
        default=None, description="'simulated' (default) or {'rig': id}"
    )


class ExperimentCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    plant: str
    algorithms: list[str] = Field(min_length=1, max_length=20)
    runs: int = Field(ge=1, le=100)
    params: dict[str, Any] = Field(default_factory=dict)
    trajectories: int | None = Field(default=None, ge=1, le=100_000)
    seed: int = Field(default=0, ge=0, le=2**31 - 1, description="seed of the first run; run i uses seed + i")
    start: bool = Field(default=True, description="queue every session at once")
    source: str | dict[str, Any] | None = Field(
        default=None,
        description="'simulated' (default), {'rig': id} or {'rig': [id, ...]}: the k-th session on rig k mod "
        "the count; "
        "a rig runs one session at a time, the others wait in the queue",
    )


class Progress(BaseModel):
    trajectories: int
    total_trajectories: int
    samples: int
    interaction_seconds: float
    updates: int
    exploration: dict[str, float]
    latest_return: float | None


class SessionOut(BaseModel):
    id: int
    experiment_id: int | None
    plant: str
    source: str
    algorithm: str
    seed: int
    status: str
    config: dict[str, Any]
    created_at: float
    started_at: float | None
    finished_at: float | None
    error: str | None
    progress: Progress


class SessionPage(BaseModel):
    items: list[SessionOut]
    offset: int
    limit: int


class ExperimentOut(BaseModel):
    id: int
    name: str
    plant: str
    algorithms: list[str]
    runs: int
    params: dict[str, Any]
    created_at: float
    sessions: list[SessionOut]
