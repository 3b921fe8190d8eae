"""A greedy-policy rollout from a chosen start state, for the 3D view and the trajectory plots."""

from __future__ import annotations

import numpy as np

import plants
from learners.evaluation import greedy_batch
from learners.rbf import Approximator, RBFGrid


def greedy_rollout(
    plant: str, theta: np.ndarray, start: list[float], seconds: float, rbf_points: tuple[int, ...] | None
) -> np.ndarray:
    """Observed states (steps + 1, state_dim) of the greedy policy in θ from ``start``."""
    spec = plants.spec(plant)
    env = plants.make(plant)
    grid = RBFGrid.for_spec(spec, rbf_points)
    approx = Approximator(grid, spec.n_actions)
    obs, _ = env.reset(seed=0, options={"state": start})
    states = [obs]
    for _ in range(max(1, round(seconds / spec.ts))):
        a = int(
            greedy_batch(
                theta,
                obs.reshape(1, -1),
                grid.low,
                approx.widths,
                approx.counts,
                approx.kappas,
                grid.factor_width,
            )[0]
        )
        obs, _, terminated, _, _ = env.step(spec.actions[a])
        states.append(obs)
        if terminated:
            break
    return np.array(states)
