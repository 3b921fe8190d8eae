"""A greedy-policy rollout from a chosen start state, for the 3D view, the trajectory plots (paper Figs. 7
and 11) and the reproduction reports."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import plants
from learners.qfunction import QFunction


@dataclass(frozen=True)
class Rollout:
    states: np.ndarray
    """Observed states, (steps + 1, state_dim)."""
    actions: np.ndarray
    """Applied actions, (steps, action_dim)."""
    rewards: np.ndarray
    """Rewards r_{k+1}, (steps,)."""
    ts: float
    gamma: float

    @property
    def discounted_return(self) -> float:
        return float(np.sum(self.rewards * self.gamma ** np.arange(self.rewards.shape[0])))


def greedy_rollout(
    plant: str, theta: np.ndarray, start: list[float], seconds: float, q: QFunction
) -> Rollout:
    """The greedy policy in θ (read by ``q``) from ``start`` on the simulated plant, for ``seconds`` or until
    it ends."""
    spec = plants.spec(plant)
    env = plants.make(plant)
    obs, _ = env.reset(seed=0, options={"state": start})
    states, actions, rewards = [obs], [], []
    for _ in range(max(1, round(seconds / spec.ts))):
        a = int(q.greedy(theta, obs)[0])
        obs, reward, terminated, _, _ = env.step(spec.actions[a])
        states.append(obs)
        actions.append(spec.actions[a])
        rewards.append(float(reward))
        if terminated:
            break
    return Rollout(
        np.array(states),
        np.array(actions).reshape(-1, spec.action_dim),
        np.array(rewards),
        spec.ts,
        spec.gamma,
    )
