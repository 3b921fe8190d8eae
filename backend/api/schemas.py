"""Request and response bodies of the API."""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

import plants
from backend.services.session_status import Action, allowed_actions
from storage import ExperimentRecord, SessionRecord


def _sampling_time(rec: SessionRecord) -> float:
    """The session's Ts: as recorded with its plant, else the registered plant's (0 where neither is)."""
    if rec.plant_ts is not None:
        return rec.plant_ts
    try:
        return plants.spec(rec.plant).ts
    except plants.PlantError:
        return 0.0


def _replace_schema(schema: dict[str, Any]) -> Any:
    def apply(field_schema: dict[str, Any]) -> None:
        field_schema.clear()
        field_schema.update(schema)

    return apply


_SESSION_SOURCE = {
    "description": "'simulated' (default) or {'rig': id, 'teleport': false}",
    "anyOf": [
        {"type": "string", "enum": ["simulated"]},
        {
            "type": "object",
            "properties": {"rig": {"type": "string", "minLength": 1}, "teleport": {"type": "boolean"}},
            "required": ["rig"],
            "additionalProperties": False,
        },
        {"type": "null"},
    ],
}


class SessionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    plant: str = Field(min_length=1, max_length=64, description="a registered plant: one of GET /api/plants")
    algorithm: str = Field(
        min_length=1, max_length=64, description="a registered algorithm: one of GET /api/algorithms"
    )
    params: dict[str, Any] = Field(default_factory=dict, description="hyperparameter overrides")
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    trajectories: int | None = Field(default=None, ge=1, le=100_000)
    source: str | dict[str, Any] | None = Field(
        default=None, json_schema_extra=_replace_schema(_SESSION_SOURCE)
    )


class ExperimentCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    plant: str = Field(min_length=1, max_length=64, description="a registered plant: one of GET /api/plants")
    algorithms: list[str] = Field(
        min_length=1,
        max_length=20,
        description="registered algorithms: each one of GET /api/algorithms",
        json_schema_extra={"items": {"type": "string", "minLength": 1, "maxLength": 64}, "uniqueItems": True},
    )
    runs: int = Field(ge=1, le=100)
    params: dict[str, Any] = Field(default_factory=dict)
    trajectories: int | None = Field(default=None, ge=1, le=100_000)
    seed: int = Field(default=0, ge=0, le=2**31 - 1, description="seed of the first run; run i uses seed + i")
    start: bool = Field(default=True, description="queue every session at once")
    source: str | dict[str, Any] | None = Field(
        default=None,
        json_schema_extra=_replace_schema(
            {
                "description": "'simulated' (default), {'rig': id} or {'rig': [id, ...]}: the k-th session on rig "
                "k mod the count; a rig runs one session at a time, the others wait in the queue",
                "anyOf": [
                    *_SESSION_SOURCE["anyOf"][:1],
                    {
                        "type": "object",
                        "properties": {
                            "rig": {
                                "anyOf": [
                                    {"type": "string", "minLength": 1},
                                    {
                                        "type": "array",
                                        "items": {"type": "string", "minLength": 1},
                                        "minItems": 1,
                                        "uniqueItems": True,
                                    },
                                ]
                            },
                            "teleport": {"type": "boolean"},
                        },
                        "required": ["rig"],
                        "additionalProperties": False,
                    },
                    {"type": "null"},
                ],
            }
        ),
    )


class Progress(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    trajectories: int
    total_trajectories: int
    samples: int
    interaction_seconds: float
    updates: int
    exploration: dict[str, float]
    latest_return: float | None
    best_return: float | None = Field(description="the best evaluation's average return so far")


class IngestOut(BaseModel):
    lag_s: float = Field(description="seconds its latest committed step waited from being made to committed")
    waiting_for_lab: bool = Field(
        description="the session waits for the lab before its next step: its outbox on the node is full"
    )
    waited_s: float = Field(description="seconds it has waited for the lab so far, this run")
    backlog_steps: int = Field(description="steps made on the node and not yet drained by the lab")


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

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
    plant_fingerprint: str | None = Field(
        default=None,
        description="the fingerprint of the exact plant it was created on (spec and code); null for sessions "
        "older than the lab's plant records",
    )
    plant_origin: dict[str, Any] | None = Field(
        default=None,
        description="where that plant came from: kind (built-in, plugin, plant file), name, version",
    )
    progress: Progress
    actions: list[Action] = Field(description="what the session's status allows now (POST …/start, …)")
    placement: dict[str, Any] | None = Field(
        default=None,
        description="where it runs now, or where its last run went (kept after it ended): executor (local "
        "or ray), host, and the Ray node or the local pid",
    )
    stop_acknowledged: bool | None = Field(
        default=None,
        description="a rig session: whether its rig acknowledged its latest emergency stop (its states show "
        "the latch); false: not (yet): it is sent again until they do, an alarm is raised, and no session "
        "starts or resumes on the rig meanwhile; null: no stop of its rig asked for",
    )
    epoch: int = Field(
        default=0,
        description="the run epoch that owns the session: every start or resume takes the next one, and a "
        "write of an earlier run is refused (GET …/events lists them)",
    )
    ingest: IngestOut | None = Field(
        default=None,
        description="a session running on a Ray node: how the lab keeps up with its steps (null for a local "
        "worker, which writes its own)",
    )
    name: str | None = Field(default=None, description="the user's name for the run (PATCH to set)")
    tags: list[str] = Field(default_factory=list, description="the user's tags (PATCH to set)")
    notes: str = Field(default="", description="the user's notes (PATCH to set)")
    experiment_name: str | None = Field(
        default=None, description="the name of its experiment (a sweep point's: '<sweep>: <its settings>')"
    )
    sweep_id: int | None = Field(default=None, description="the sweep whose point its experiment is")

    @classmethod
    def of(
        cls,
        rec: SessionRecord,
        placement: dict[str, Any] | None = None,
        *,
        stop_acknowledged: bool | None = None,
        ingest: dict[str, Any] | None = None,
    ) -> SessionOut:
        """The stored session with what follows from it: its progress, the actions allowed now, where
        it runs (``WorkerPool.placement``; else where its last run went) and, on a rig, whether its rig
        acknowledged its latest stop."""
        progress = SimpleNamespace(
            **vars(rec),
            total_trajectories=int(rec.config.get("trajectories", 0)),
            interaction_seconds=rec.samples * _sampling_time(rec),
        )
        fields = {
            **vars(rec),
            # the pool knows the running process; the record what the process added (its kernels)
            "placement": {**(rec.placement or {}), **placement} if placement else rec.placement,
            "stop_acknowledged": stop_acknowledged,
            "ingest": ingest,
        }
        view = SimpleNamespace(**fields, progress=progress, actions=allowed_actions(rec.status))
        return cls.model_validate(view)


TAG = r"^[\w.:+/-][\w .:+/-]{0,39}$"
"""A tag: 1 to 40 letters, digits, spaces (not first) and . : + / - _ (no commas: a list reads as one)."""


class SessionPatch(BaseModel):
    """The user's words on a run; fields left out stay as they are."""

    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, max_length=200, description="null or empty: no name")
    tags: list[Annotated[str, StringConstraints(pattern=TAG)]] = Field(
        default_factory=list, max_length=20, description="the whole list (≤ 20), each 1–40 characters"
    )
    notes: str = Field(default="", max_length=10_000)


class SessionEventOut(BaseModel):
    """One line of a session's lifecycle log."""

    id: int = Field(description="increasing; ask for ?since=<id> to get only later lines")
    at: float = Field(description="Unix time")
    level: Literal["info", "warning", "error"]
    kind: str = Field(description="status, epoch, placement, resume, …")
    message: str
    data: dict[str, Any] | None = Field(
        default=None,
        description="the line's fields: status and error, the run epoch, the placement (executor, host, "
        "node, pid), who resumed it",
    )


class SessionPage(BaseModel):
    items: list[SessionOut]
    offset: int
    limit: int
    total: int
    """Sessions matching the filters, on every page: more than offset + len(items) means more pages."""
    order: Literal["oldest", "newest"]
    sort: str = Field(default="id", description="what the page is sorted by (id, a column, setting.<name>)")
    descending: bool = False


class SessionGroupOut(BaseModel):
    """The runs sharing one value of the grouping key (``GET /api/session-groups``) and what they reached."""

    model_config = ConfigDict(from_attributes=True)

    value: Any = Field(description="the shared value; null: runs without one (no tag, the setting unset)")
    runs: int
    statuses: dict[str, int] = Field(description="how many of its runs are in each status")
    evaluated: int = Field(description="runs with an evaluation: the means are over these")
    latest_mean: float | None = Field(description="mean of each run's latest average return")
    latest_sd: float | None = Field(description="their standard deviation (n − 1; null below 2 runs)")
    best_mean: float | None = Field(description="mean of each run's best average return")


class SessionGroups(BaseModel):
    by: str
    groups: list[SessionGroupOut]
    total: int = Field(description="runs the filters keep (a run with several tags counts once here)")


class ExperimentOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    plant: str
    algorithms: list[str]
    runs: int
    params: dict[str, Any]
    created_at: float
    sessions: list[SessionOut]

    @classmethod
    def of(
        cls,
        exp: ExperimentRecord,
        sessions: list[SessionRecord],
        placement: Callable[[int], dict[str, Any] | None] = lambda _sid: None,
    ) -> ExperimentOut:
        runs = [SessionOut.of(s, placement(s.id)) for s in sessions]
        return cls.model_validate(SimpleNamespace(**vars(exp), sessions=runs))


class ExperimentSummaryOut(BaseModel):
    id: int
    name: str
    plant: str
    algorithms: list[str]
    runs: int
    created_at: float
    sessions: int = Field(description="sessions of the experiment")
    statuses: dict[str, int] = Field(description="how many sessions are in each status")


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
        description="sessions may run on it: its id is 1-64 ASCII letters, digits, '-' or '_', and its info "
        "matches its plant (Ts, sizes, spec, a watchdog of 1 sample to 1 s, its name equal to its id); "
        "problem says what is wrong otherwise"
    )
    id_valid: bool = Field(description="its id is well formed (it can be stopped, whatever its info says)")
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
    stop: dict[str, Any] | None = Field(
        default=None,
        description="its latest emergency stop: asked_at, session, command, acknowledged (its states show "
        "it), replied_ms, confirmed_ms, sends, alarm ('rig … did not confirm the emergency stop' while "
        "unconfirmed past 0.5 s); null when none was asked for since the lab started",
    )


class RigSafeOut(BaseModel):
    rig: str
    acknowledged: bool = Field(
        description="the rig's states showed the stop (latched) within the request's short wait (about 80 ms); "
        "false: not (yet): the lab sends it again until they do, and raises an alarm"
    )
    stop_acknowledged: bool = Field(description="the same, under the name the session answers use")
    safe_ms: float | None = Field(description="milliseconds until the rig acknowledged the stop")
    stopped_session: int | None


class ErrorOut(BaseModel):
    detail: Any = Field(description="what is wrong: a message, or a list of field errors (422)")


CSV: dict[int | str, dict[str, Any]] = {
    200: {
        "content": {
            "text/csv": {"schema": {"type": "string"}},
            "application/zip": {"schema": {"type": "string", "format": "binary"}},
        },
        "description": "CSV, streamed; or numpy's .npz (format=npz)",
    }
}
"""The answer of the export routes, as the OpenAPI document must state it (not JSON)."""


class Samples(BaseModel):
    """The columns asked for (``fields``; all by default)."""

    k: list[int] | None = None
    l: list[int] | None = None
    tau: list[int] | None = None
    x: list[list[float]] | None = None
    u: list[list[float]] | None = None
    x_next: list[list[float]] | None = None
    r: list[float] | None = None
    broken: list[int] | None = Field(
        default=None, description="1 where the transition was not one sampling period (not replayed)"
    )


class SamplePage(BaseModel):
    total: int = Field(description="samples the session has")
    offset: int
    every: int = Field(default=1, description="the page holds every this-many-th sample from offset")
    samples: Samples = Field(description="the page, column by column: (k, l, τ, x, u, x′, r)")


class SweepCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    plant: str = Field(min_length=1, max_length=64, description="a registered plant: one of GET /api/plants")
    algorithm: str = Field(
        min_length=1, max_length=64, description="a registered algorithm: one of GET /api/algorithms"
    )
    method: Literal["grid", "random"] = Field(
        default="grid", description="'grid': every combination; 'random': `samples` draws"
    )
    space: dict[str, Any] = Field(
        description="per hyperparameter: a list of values, or (random) {'low', 'high', 'log', 'integer'}",
        json_schema_extra={"minProperties": 1, "maxProperties": 10},
    )
    samples: int = Field(default=10, ge=1, le=200, description="points of a random search")
    runs: int = Field(default=5, ge=1, le=100, description="runs (seeds) per point")
    metric: Literal["final", "auc", "time_to_5"] = Field(
        default="final",
        description="what ranks the points: final mean return, area under the curve per second, or time to "
        "within 5% of near-optimal",
    )
    params: dict[str, Any] = Field(default_factory=dict, description="settings every point shares")
    trajectories: int | None = Field(default=None, ge=1, le=100_000)
    seed: int = Field(
        default=0, ge=0, le=2**31 - 1, description="seed of the first run and of a random search"
    )


class SweepScoreOut(BaseModel):
    value: float | None
    ci_low: float | None
    ci_high: float | None
    runs: int = Field(description="finished runs the score is made from")


class SweepPointOut(BaseModel):
    index: int
    params: dict[str, Any]
    experiment: int
    sessions: int
    finished: int
    failed: int
    score: SweepScoreOut


class SweepOut(BaseModel):
    id: int
    name: str
    plant: str
    algorithm: str
    created_at: float
    spec: dict[str, Any]
    metric: str
    reference: float | None = Field(description="the near-optimal return time_to_5 is measured against")
    sessions: int
    finished: int
    points: list[SweepPointOut]
    ranking: list[int] = Field(description="point indices, best first (unmeasured points last)")
    importance: dict[str, float] | None = Field(
        default=None,
        description="each swept setting's share (summing to 1) of the score's variation explained by an "
        "extra-trees fit on the measured points; null below 4 measured points or with one setting",
    )


class BulkCreate(BaseModel):
    """One action on sessions picked from the run table."""

    ids: list[Annotated[int, Field(strict=True, ge=0, le=2**63 - 1)]] = Field(
        min_length=1, max_length=10_000, description="session ids, each once"
    )
    action: Literal["start", "pause", "resume", "stop", "delete", "tag", "untag"]
    tag: Annotated[str, StringConstraints(pattern=TAG)] | None = Field(
        default=None, description="the tag to add (tag) or remove (untag); only with those actions"
    )


class BulkSkipped(BaseModel):
    session: int
    reason: str


class BulkOut(BaseModel):
    """What one action on many sessions did: the sessions it applied to, and the others with why not."""

    action: Literal["start", "pause", "resume", "stop", "delete", "tag", "untag"]
    changed: list[int]
    skipped: list[BulkSkipped]
