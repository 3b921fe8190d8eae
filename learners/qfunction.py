"""What θ stands for: the one question every consumer of a learned policy asks — Q(x, u) for each action, and
the greedy action — answered by the representation the session's algorithm learns (RBFs for all but
``fqi-trees``, whose θ is a packed tree ensemble, and the deep baselines, whose θ is a serialized network). The learner loop, evaluations, policy maps and rollouts
build theirs with ``q_function`` from the session's algorithm and configuration."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from plants.spec import PlantSpec

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class QFunction(Protocol):
    n_actions: int

    def zeros(self) -> FloatArray:
        """θ of Q = 0."""
        ...

    def q_values(self, theta: FloatArray, X: FloatArray) -> FloatArray:
        """Q(x, u) for every action: (M,) for one state x, (n, M) for the rows of X."""
        ...

    def greedy(self, theta: FloatArray, X: FloatArray) -> IntArray:
        """The greedy action index (first maximum) of each row of X: (n,)."""
        ...


def greedy_actions(q: QFunction, theta: FloatArray, X: FloatArray, action_set: FloatArray) -> FloatArray:
    """The greedy action of each row of X as a value, (n, action_dim): a member of the discrete set, or what
    a continuous policy (SAC's actor) chooses."""
    act = getattr(q, "act", None)
    if act is not None:
        return np.asarray(act(theta, X), dtype=np.float64)
    return np.asarray(action_set[q.greedy(theta, X)], dtype=np.float64)


def q_function(spec: PlantSpec, algorithm: str, config: Mapping[str, Any]) -> QFunction:
    """The representation a session of ``algorithm`` with this (resolved or stored) configuration learns:
    what its registered ``Algorithm.q_function`` makes (RBFs by default)."""
    from learners.config import ALGORITHMS

    return ALGORITHMS[algorithm].q_function(spec, config)
