"""What a ``LearningSession`` reports as it runs: one dataclass per kind, consumed with ``match``.

    match event:
        case TrajectoryCollected(trajectory=traj): store(traj)
        case Evaluated(l=l, mean_return=ret): plot(l, ret)

Each has a ``kind``, the name it carries on the wire (the worker's queue, the WebSocket stream).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from learners.memory import Trajectory


@dataclass(frozen=True)
class TrajectoryCollected:
    """Trajectory l was collected (its samples, before its learning stage)."""

    kind: ClassVar[str] = "trajectory"
    l: int
    trajectory: Trajectory
    discounted_return: float
    """Σ_k γ^k r_{k+1} over the trajectory, exploration included."""
    interaction_time: float
    """Seconds of plant time so far, this trajectory included."""
    samples: int
    """|D| after it was added (a faulted trajectory is not)."""
    exploration: dict[str, float]
    """The explorer's state (ε or temperature) while it ran."""
    ended_at: float
    """Wall-clock time (Unix seconds) it ended."""


@dataclass(frozen=True)
class StageDone:
    """The learning stage after trajectory l finished."""

    kind: ClassVar[str] = "stage"
    l: int
    updates: int
    """Parameter updates in this stage."""
    total_updates: int
    """Updates since the session began."""
    seconds: float
    """Wall time of the stage."""
    mean_abs_td: float | None = None
    """Mean |δ| of the stage's updates (the ER kernels)."""
    samples: int | None = None
    """Samples the stage solved over (LSPI)."""
    metrics: dict[str, float] = field(default_factory=dict)
    """Every scalar of the stage by name: what the learner reported (its loss or TD error, updates, …),
    the exploration's strength, the replay set's size, the stage's seconds. Stored as the session's series."""


@dataclass(frozen=True)
class Evaluated:
    """The greedy policy after trajectory l, evaluated from every start state of X0: a curve point."""

    kind: ClassVar[str] = "evaluation"
    l: int
    interaction_time: float
    mean_return: float
    returns: list[float]
    """The discounted return from each start state."""
    horizon: int
    """Steps each return was truncated at (``learners.evaluation.horizon``)."""
    outcomes: list[str | None] | None = None
    """How each episodic trial ended (the goalkeeper's caught / goal / wide)."""
    timing: list[dict[str, Any]] | None = None
    """A real-time plant's timing of each rollout."""
    compute: dict[str, float] | None = None
    updates: int | None = None
    """Updates the learner had made when it was evaluated (an x the curve can be drawn against)."""
    """What learning took up to this point: ``wall`` and ``cpu`` seconds of the session's trials and learning
    stages (its process's CPU time; evaluations and pauses not counted)."""

    @property
    def point(self) -> dict[str, float]:
        """The learning-curve point: (l, interaction time, mean return)."""
        return {"l": self.l, "interaction_time": self.interaction_time, "return": self.mean_return}


@dataclass(frozen=True)
class TrialFaulted:
    """Trajectory l could not be carried out (the rig went safe): stored with ``reason``, not learned from."""

    kind: ClassVar[str] = "fault"
    l: int
    reason: str


Event = TrajectoryCollected | StageDone | Evaluated | TrialFaulted
