"""A greedy-policy rollout from a chosen start state, for the 3D view, the trajectory plots (paper Figs. 7
and 11) and the reproduction reports."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

import plants
from learners.qfunction import QFunction, greedy_actions, q_function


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
        u = greedy_actions(q, theta, np.asarray(obs)[None], spec.actions)[0]
        obs, reward, terminated, _, _ = env.step(u)
        states.append(obs)
        actions.append(u)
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


def rollout_answer(
    plant: str,
    algorithm: str,
    config: dict[str, Any],
    theta: np.ndarray,
    *,
    header: dict[str, Any],
    start: list[float],
    seconds: float,
) -> bytes:
    """The rollout route's answer, encoded (run in a compute process: up to 120 s of plant steps in Python)."""
    spec = plants.spec(plant)
    out = greedy_rollout(plant, theta, start, seconds, q_function(spec, algorithm, config))
    return orjson.dumps(
        {
            **header,
            "t": [i * spec.ts for i in range(out.states.shape[0])],
            "states": out.states,
            "actions": out.actions,
            "rewards": out.rewards,
            "return": out.discounted_return,
        },
        option=orjson.OPT_SERIALIZE_NUMPY,
    )
