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
    paused_by: str | None = Field(
        default=None,
        description="why a paused session is paused: user, rig, rig_offline, rig_conflict (these two resume "
        "by themselves when the rig is back), estop",
    )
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


class RigStateOut(BaseModel):
    k: int
    rig_time: float
    state: list[float]
    flags: int
    applied: list[float] | None = Field(description="what the rig applied before this state (protocol 2)")
    outcome: str | None
    age_s: float | None = Field(description="seconds since this state arrived")


class RigOut(BaseModel):
    rig: str
    valid: bool = Field(
        description="the id is 1-64 ASCII letters, digits, '-' or '_'; no session runs on an invalid one"
    )
    online: bool
    conflict: bool = Field(description="more than one rig answers for this id: no session starts or goes on")
    instances: int = Field(description="how many rigs answered the latest info query")
    problem: str | None
    plant: str | None
    protocol: int | None
    can_teleport: bool | None
    watchdog: int | None
    ts: float | None
    session: int | None = Field(description="the session driving the rig now")
    last_state: RigStateOut | None


class RigSafeOut(BaseModel):
    rig: str
    acknowledged: bool
    safe_ms: float | None = Field(description="milliseconds until the rig acknowledged the stop")
    stopped_session: int | None
