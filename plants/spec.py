"""The description of a plant that learners and the service read instead of hard-coding anything."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Guide(Protocol):
    """A hand-written controller that leads the first steps of an easy mission (paper IV-C)."""

    def action(self, x: FloatArray) -> float: ...


class Reacher(Protocol):
    """Drives a real plant towards one target state; ``reached`` says when to hand over."""

    def action(self, x: FloatArray) -> float: ...

    def reached(self, x: FloatArray) -> bool: ...


class RigStart(Protocol):
    """How the lab itself brings a real rig to a trial's start when the rig cannot be placed there."""

    def excitation(self, rng: np.random.Generator, *, ts: float) -> FloatArray:
        """The actions that take the plant to a random start (one per sample)."""
        ...

    def reacher(self, target: FloatArray) -> Reacher:
        """A controller that takes the plant to ``target`` (an evaluation start)."""
        ...


@dataclass(frozen=True, kw_only=True)
class PlantSpec:
    """Everything plant-specific a learner, evaluator or UI needs.

    All arrays are float64. The *observation* is what a learner sees (for the goalkeeper the reduced
    state [θ_b, θ1]); bounds, wrapping and the approximator grid refer to the observation.
    """

    name: str
    """Registry name, e.g. ``"pendulum"``."""
    title: str
    """Human-readable name."""
    state_names: tuple[str, ...]
    """Names of the observation dimensions."""
    state_units: tuple[str, ...]
    """Units of the observation dimensions."""
    state_low: FloatArray
    """Lower bound of each observation dimension."""
    state_high: FloatArray
    """Upper bound of each observation dimension."""
    wraps: tuple[bool, ...]
    """True where a dimension is an angle wrapped to [low, high); False where it saturates."""
    action_names: tuple[str, ...]
    """Names of the action dimensions."""
    action_units: tuple[str, ...]
    """Units of the action dimensions."""
    action_low: FloatArray
    """Physical lower bound of each action dimension (the plant clips to it)."""
    action_high: FloatArray
    """Physical upper bound of each action dimension."""
    actions: FloatArray
    """The paper's discrete action set, shape (M, action_dim), in the order greedy ties resolve."""
    ts: float
    """Sampling time in seconds."""
    gamma: float
    """Discount factor of the paper."""
    trial_steps: int
    """The paper's trial length T in samples (an upper bound for episodic plants)."""
    reward_state_weights: FloatArray
    """Diagonal of Q_rew in r = -xᵀ Q_rew x - uᵀ R_rew u."""
    reward_action_weights: FloatArray
    """Diagonal of R_rew."""
    x0_eval: FloatArray
    """Evaluation initial states X0 of the paper (simulation), shape (n, state_dim)."""
    x0_eval_real: FloatArray | None = None
    """The paper's evaluation set for the real system, where it differs."""
    rbf_points: tuple[int, ...]
    """The paper's RBF grid, points per observation dimension."""
    episodic: bool = False
    """True where a trial ends on its own (a goalkeeper shot is caught or passes)."""
    easy_mission_guide: Guide | None = None
    """The controller that leads an easy mission's first steps (paper IV-C), or None where there is none."""
    rig_start: RigStart | None = None
    """How the lab drives a real rig to a start without teleporting it (the pendulum's excitation and
    energy reacher, paper IV-A3); None: the rig's own ``prepare`` sets up each trial (a new shot, a random
    pose)."""
    has_camera: bool = False
    """Whether a real rig streams camera frames (the goalkeeper's)."""
    source: str = ""
    """Where the numbers come from."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Plant-specific facts for display (geometry, camera), never read by learners."""
    reward_source: str = "quadratic"
    """'quadratic': the lab's r = −xᵀQx − uᵀRu from the weights above (what a rig's samples get too);
    'env': the environment's own reward (a wrapped Gymnasium environment)."""
    defaults: dict[str, Any] = field(default_factory=dict)
    """The hyperparameters a session of this plant starts from (the paper's settings for the built-ins:
    T, α, N, …); fields an algorithm does not have are ignored."""
    has_reference: bool = False
    """Whether a near-optimal reference return can be computed (value iteration over the spec's model)."""

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def action_dim(self) -> int:
        return len(self.action_names)

    @property
    def n_actions(self) -> int:
        return int(self.actions.shape[0])

    @property
    def rig_reaches_eval_states(self) -> bool:
        """Whether a real rig that cannot teleport still starts from the evaluation states: the lab drives
        it there (``rig_start``), or each trial is set up by the rig itself (an episodic shot)."""
        return self.rig_start is not None or self.episodic

    def reward(self, x: FloatArray, u: FloatArray) -> Any:
        """r = −xᵀ Q_rew x − uᵀ R_rew u for one state and action (a float) or for rows of X and U (an array)."""
        if self.reward_source != "quadratic":
            raise ValueError(
                f"{self.name}: its reward comes from its environment, not from the lab's weights"
            )
        return -((x * x) @ self.reward_state_weights + (u * u) @ self.reward_action_weights)

    def validate_actions(self, actions: FloatArray) -> FloatArray:
        """Check a discrete action set against the plant's bounds; return it as a (M, action_dim) array."""
        arr = np.asarray(actions, dtype=np.float64)
        if arr.ndim == 1 and self.action_dim == 1:
            arr = arr.reshape(-1, 1)
        if arr.ndim != 2 or arr.shape[1] != self.action_dim or arr.shape[0] < 1:
            raise ValueError(
                f"actions: expected shape (M, {self.action_dim}) for {self.name}, got {np.shape(actions)}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError("actions: contains NaN or infinite values")
        if np.any(arr < self.action_low - 1e-12) or np.any(arr > self.action_high + 1e-12):
            raise ValueError(
                f"actions: outside the bounds of {self.name} "
                f"[{self.action_low.tolist()}, {self.action_high.tolist()}]"
            )
        return arr

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (for the API and ``erlab plants``)."""
        return {
            "name": self.name,
            "title": self.title,
            "state": [
                {"name": n, "unit": u, "low": float(lo), "high": float(hi), "wraps": w}
                for n, u, lo, hi, w in zip(
                    self.state_names,
                    self.state_units,
                    self.state_low,
                    self.state_high,
                    self.wraps,
                    strict=True,
                )
            ],
            "action": [
                {"name": n, "unit": u, "low": float(lo), "high": float(hi)}
                for n, u, lo, hi in zip(
                    self.action_names, self.action_units, self.action_low, self.action_high, strict=True
                )
            ],
            "actions": self.actions.tolist(),
            "ts": self.ts,
            "gamma": self.gamma,
            "trial_steps": self.trial_steps,
            "reward_state_weights": self.reward_state_weights.tolist(),
            "reward_action_weights": self.reward_action_weights.tolist(),
            "x0_eval": self.x0_eval.tolist(),
            "x0_eval_real": None if self.x0_eval_real is None else self.x0_eval_real.tolist(),
            "rbf_points": list(self.rbf_points),
            "episodic": self.episodic,
            "capabilities": {
                "easy_mission_guide": self.easy_mission_guide is not None,
                "rig_start": "lab drives" if self.rig_start is not None else "rig prepares",
                "rig_reaches_eval_states": self.rig_reaches_eval_states,
                "camera": self.has_camera,
            },
            "source": self.source,
            "extra": self.extra,
            "reward_source": self.reward_source,
            "defaults": self.defaults,
            "has_reference": self.has_reference,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlantSpec:
        """The spec a session stored (``to_dict``'s JSON): enough to read its data when the plant's code is
        gone; its controllers (guide, rig start) are not stored and stay None."""
        state, action = d["state"], d["action"]
        real = d.get("x0_eval_real")
        return cls(
            name=d["name"],
            title=d.get("title", d["name"]),
            state_names=tuple(s["name"] for s in state),
            state_units=tuple(s["unit"] for s in state),
            state_low=np.array([s["low"] for s in state], dtype=np.float64),
            state_high=np.array([s["high"] for s in state], dtype=np.float64),
            wraps=tuple(bool(s["wraps"]) for s in state),
            action_names=tuple(a["name"] for a in action),
            action_units=tuple(a["unit"] for a in action),
            action_low=np.array([a["low"] for a in action], dtype=np.float64),
            action_high=np.array([a["high"] for a in action], dtype=np.float64),
            actions=np.array(d["actions"], dtype=np.float64).reshape(-1, len(action)),
            ts=float(d["ts"]),
            gamma=float(d["gamma"]),
            trial_steps=int(d["trial_steps"]),
            reward_state_weights=np.array(d["reward_state_weights"], dtype=np.float64),
            reward_action_weights=np.array(d["reward_action_weights"], dtype=np.float64),
            x0_eval=np.array(d["x0_eval"], dtype=np.float64).reshape(-1, len(state)),
            x0_eval_real=None if real is None else np.array(real, dtype=np.float64),
            rbf_points=tuple(int(p) for p in d["rbf_points"]),
            episodic=bool(d.get("episodic", False)),
            has_camera=bool(d.get("capabilities", {}).get("camera", False)),
            source=str(d.get("source", "")),
            extra=dict(d.get("extra") or {}),
            reward_source=str(d.get("reward_source", "quadratic")),
            defaults=dict(d.get("defaults") or {}),
            has_reference=bool(d.get("has_reference", False)),
        )


def arr(*values: float) -> FloatArray:
    """A float64 vector, for compact spec literals."""
    return np.array(values, dtype=np.float64)
