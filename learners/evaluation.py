"""Policy evaluation (paper IV-A1): the greedy policy's discounted return averaged over the evaluation set X0,
with learning and exploration off. Returns are truncated at a horizon H chosen so that the neglected tail is
below 0.1% of the largest possible return: γ^H ≤ 0.001 (so H = 342 for γ = 0.98, 31 for γ = 0.8)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from learners.plant import Plant
from learners.qfunction import greedy_actions

if TYPE_CHECKING:
    from learners.qfunction import QFunction

FloatArray = NDArray[np.float64]


def horizon(gamma: float, tail: float = 1e-3) -> int:
    """Smallest H with γ^H ≤ tail: the rewards after H weigh at most ``tail`` of a constant reward stream."""
    return math.ceil(math.log(tail) / math.log(gamma))


@dataclass
class Evaluation:
    mean_return: float
    returns: FloatArray
    horizon: int
    outcomes: list[str | None] | None = None
    timing: list[dict[str, Any]] | None = None
    """Per start state, what a real-time plant's ``finish_trial`` reported (rigs only)."""


def evaluate(
    plant: Plant,
    approx: QFunction,
    theta: FloatArray,
    X0: FloatArray,
    *,
    rng: np.random.Generator | None = None,
) -> Evaluation:
    spec = plant.spec
    H = horizon(spec.gamma)
    actions = spec.actions
    if plant.batched and not spec.episodic:
        X = np.array(X0, dtype=np.float64)
        total = np.zeros(X.shape[0])
        discount = 1.0
        for _ in range(H):
            U = greedy_actions(approx, theta, X, actions)
            total += discount * spec.reward(X, U)
            X = plant.step_batch(X, U)
            discount *= spec.gamma
        return Evaluation(float(total.mean()), total, H)
    # Plants that are stepped one trial at a time (episodic, remote): run each start state in turn.
    rng = rng if rng is not None else np.random.default_rng(0)
    returns = np.zeros(len(X0))
    outcomes: list[str | None] = []
    timing: list[dict[str, Any]] = []
    for j, x0 in enumerate(X0):
        x = plant.reset(rng, np.asarray(x0, dtype=np.float64))
        discount, acc, outcome = 1.0, 0.0, None
        for _ in range(max(H, spec.trial_steps)):
            x, r, terminated, info = plant.step(greedy_actions(approx, theta, x[None], actions)[0])
            acc += discount * r
            discount *= spec.gamma
            if terminated:
                outcome = info.get("outcome")
                break
        stats = plant.finish_trial()
        if stats is not None:
            timing.append(stats)
        returns[j] = acc
        outcomes.append(outcome)
    return Evaluation(float(returns.mean()), returns, H, outcomes, timing or None)
