"""Plain records the repository takes and returns: arrays and JSON-ready values, no learning types."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

PAUSE_CAUSES = ("user", "rig", "rig_offline", "rig_conflict", "estop")
SessionStatus = Literal[
    "created", "queued", "running", "paused", "finished", "stopped", "failed", "interrupted"
]
SESSION_STATUSES: tuple[SessionStatus, ...] = get_args(SessionStatus)


@dataclass
class SampleBlock:
    """The samples of one trajectory l (τ = 0 … count−1, k = first_k + τ)."""

    l: int
    first_k: int
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    x_next: NDArray[np.float64]
    r: NDArray[np.float64]
    u_index: NDArray[np.int64]
    u_next_index: NDArray[np.int64]
    terminal: NDArray[np.bool_]
    applied_differs: NDArray[np.bool_] | None = None
    """Per sample: the rig applied another action than the lab sent (None: not reported)."""
    fault: str | None = None
    """Why the trajectory is kept out of replay (its rig went safe mid-trial), or None."""
    broken: NDArray[np.bool_] | None = None
    """Per sample: the transition was not one sampling period (kept out of replay); None: none was."""

    @property
    def count(self) -> int:
        return int(self.r.shape[0])

    def validate(self) -> None:
        n = self.count
        if self.x.ndim != 2 or self.x.shape[0] != n or self.x_next.shape != self.x.shape:
            raise ValueError(
                f"trajectory {self.l}: x and x_next must be ({n}, state_dim), got {self.x.shape}, {self.x_next.shape}"
            )
        if self.u.ndim != 2 or self.u.shape[0] != n:
            raise ValueError(f"trajectory {self.l}: u must be ({n}, action_dim), got {self.u.shape}")
        for name in ("u_index", "u_next_index", "terminal", "applied_differs", "broken"):
            value = getattr(self, name)
            if value is not None and value.shape != (n,):
                raise ValueError(f"trajectory {self.l}: {name} must have {n} entries")
        for name in ("x", "u", "x_next", "r"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"trajectory {self.l}: {name} contains NaN or infinite values")


@dataclass
class SessionRecord:
    id: int
    experiment_id: int | None
    plant: str
    source: str
    algorithm: str
    config: dict[str, Any]
    seed: int
    status: str
    created_at: float
    started_at: float | None
    finished_at: float | None
    error: str | None
    paused_by: str | None = None
    """Why a paused session is paused: 'user', 'rig' (a refusal, a fault, broken timing), 'rig_offline' or
    'rig_conflict' (these two resume by themselves), 'estop' (its rig was stopped while it waited)."""
    epoch: int = 0
    """The run epoch that owns the session: taken anew by every start or resume (fencing)."""
    placement: dict[str, Any] | None = None
    """Where its latest run went (executor, host, node, pid), kept after it ended."""
    name: str | None = None
    """The user's name for it (None: none given)."""
    tags: list[str] = field(default_factory=list)
    notes: str = ""
    plant_fingerprint: str | None = None
    """The fingerprint of the plant it was created on (``plant_versions``); None for sessions older than
    schema 9."""
    plant_ts: float | None = None
    """The recorded plant's sampling time in seconds (None: not recorded)."""
    plant_origin: dict[str, Any] | None = None
    """The recorded plant's origin: kind, name, version."""
    trajectories: int = 0
    samples: int = 0
    latest_return: float | None = None
    """The latest evaluation's average return."""
    best_return: float | None = None
    """The best average return of any evaluation so far."""
    updates: int = 0
    """Updates done, as of the latest snapshot."""
    exploration: dict[str, Any] = field(default_factory=dict)
    """The explorer's state (ε, temperature), as of the latest snapshot."""
    experiment_name: str | None = None
    """The name of the experiment it belongs to (a sweep's point: "<sweep>: <its settings>")."""
    sweep_id: int | None = None
    """The sweep whose point its experiment is, if any."""


@dataclass
class Snapshot:
    """What a resume needs after trajectory l: θ, and the caller's own state (JSON; RNG, counters)."""

    l: int
    interaction_time: float
    theta: NDArray[np.float64]
    state: dict[str, Any] = field(default_factory=dict)
    updates: int = 0
    """Updates done so far (shown in session lists)."""
    exploration: dict[str, Any] = field(default_factory=dict)
    """The explorer's state (ε, temperature; shown in session lists)."""


@dataclass
class ExperimentRecord:
    id: int
    name: str
    plant: str
    algorithms: list[str]
    runs: int
    params: dict[str, Any]
    created_at: float


@dataclass
class SweepRecord:
    """A hyperparameter search: its specification and, per point, the settings and the experiment."""

    id: int
    name: str
    plant: str
    algorithm: str
    spec: dict[str, Any]
    points: list[dict[str, Any]]
    created_at: float
