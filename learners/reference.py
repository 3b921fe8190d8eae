"""Plain numpy reference of the ER updates, written straight from the paper's definitions (dense φ from
the exponentials, one Python-level update at a time). Slow on purpose: the compiled kernels must equal it."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from learners.rbf import RBFGrid

FloatArray = NDArray[np.float64]


def features(grid: RBFGrid, x: FloatArray) -> FloatArray:
    """φ̄(x) by the definition: all grid centres, one exponential each, normalised."""
    axes = [np.linspace(grid.low[d], grid.high[d], p) for d, p in enumerate(grid.points)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(grid.points))
    b = grid.spacing()
    g = np.exp(-(((x - centres) / b) ** 2).sum(axis=1))
    return g / g.sum()


def update(
    theta: FloatArray,
    phi: FloatArray,
    u: int,
    r: float,
    phi_next: FloatArray | None,
    u_next: int,
    alpha: float,
    gamma: float,
    sarsa: bool,
) -> float:
    """Eq. (9) with the Q-learning or SARSA temporal difference; θ (M, P) updated in place. Returns δ."""
    target = r
    if phi_next is not None:
        q_next = theta @ phi_next
        target += gamma * (q_next[u_next] if sarsa else q_next.max())
    delta = target - theta[u] @ phi
    theta[u] += alpha * delta * phi
    return float(delta)


def replay_samples(
    theta: FloatArray,
    order: NDArray[np.int64],
    phi: FloatArray,
    phi_next: FloatArray,
    u: NDArray[np.int64],
    u_next: NDArray[np.int64],
    r: FloatArray,
    terminal: NDArray[np.bool_],
    alpha: float,
    gamma: float,
    sarsa: bool,
) -> None:
    for s in order:
        update(
            theta,
            phi[s],
            int(u[s]),
            float(r[s]),
            None if terminal[s] else phi_next[s],
            int(u_next[s]),
            alpha,
            gamma,
            sarsa,
        )
