"""Exploration strategies (paper II-B eq. 7, IV-C): ε-greedy, softmax, and dynamic exploration with inertia β
on top of either. Random numbers come from the session's numpy Generator, so runs are reproducible."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from learners.config import Common
from learners.rbf import greedy


class Explorer:
    """Chooses an action index from Q-values; the strength (ε or temperature) is held along a trajectory
    and decays after each one."""

    def __init__(self, cfg: Common) -> None:
        self.kind = cfg.exploration
        self.epsilon = cfg.epsilon0
        self.temperature = cfg.temperature
        self._epsilon_decay = cfg.epsilon_decay
        self._temperature_decay = cfg.temperature_decay
        self.beta = cfg.beta

    def choose(self, q: NDArray[np.float64], previous: int, rng: np.random.Generator) -> tuple[int, bool]:
        """(action index, explored?) — explored means the action is not the greedy one by choice."""
        best = int(greedy(q))
        if self.beta > 0.0 and previous >= 0 and rng.random() < self.beta:
            return previous, previous != best
        if self.kind == "epsilon":
            if rng.random() < self.epsilon:
                a = int(rng.integers(q.shape[0]))
                return a, a != best
            return best, False
        z = (q - q.max()) / self.temperature
        p = np.exp(z)
        p /= p.sum()
        a = int(np.searchsorted(np.cumsum(p), rng.random() * 1.0, side="right"))
        a = min(a, q.shape[0] - 1)
        return a, a != best

    def end_trajectory(self) -> None:
        self.epsilon *= self._epsilon_decay
        self.temperature *= self._temperature_decay

    def state(self) -> dict[str, float]:
        return {"epsilon": self.epsilon, "temperature": self.temperature}

    def restore(self, state: dict[str, float]) -> None:
        self.epsilon = float(state["epsilon"])
        self.temperature = float(state["temperature"])
