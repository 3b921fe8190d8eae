"""Plain numpy reference of the ER updates, written straight from the paper's definitions (dense φ from
the exponentials, one Python-level update at a time). Slow on purpose: the compiled kernels must equal it."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from learners.rbf import RBFGrid

FloatArray = NDArray[np.float64]


def features(grid: RBFGrid, x: FloatArray) -> FloatArray:
    """φ̄(x) by the definition: all grid centres, one exponential each, normalised; on a circular axis the
    difference to a centre is taken around the circle (the shorter way)."""
    b = grid.spacing()
    axes = [grid.low[d] + b[d] * np.arange(p) for d, p in enumerate(grid.points)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(grid.points))
    diff = x - centres
    for d in range(len(grid.points)):
        if grid.wraps(d):
            period = grid.high[d] - grid.low[d]
            diff[:, d] -= period * np.round(diff[:, d] / period)
    g = np.exp(-((diff / b) ** 2).sum(axis=1))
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
    delta = temporal_difference(theta, phi, u, r, phi_next, u_next, gamma, sarsa)
    theta[u] += alpha * delta * phi
    return delta


def temporal_difference(
    theta: FloatArray,
    phi: FloatArray,
    u: int,
    r: float,
    phi_next: FloatArray | None,
    u_next: int,
    gamma: float,
    sarsa: bool,
) -> float:
    """δ = r + γ (Q(x′, u′) or max_u′ Q(x′, u′)) − Q(x, u); r − Q(x, u) after a terminal sample."""
    target = r
    if phi_next is not None:
        q_next = theta @ phi_next
        target += gamma * (q_next[u_next] if sarsa else q_next.max())
    return float(target - theta[u] @ phi)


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


PRIORITY_FLOOR = 1e-4


def replay_prioritized(
    theta: FloatArray,
    draws: FloatArray,
    phi: FloatArray,
    phi_next: FloatArray,
    u: NDArray[np.int64],
    u_next: NDArray[np.int64],
    r: FloatArray,
    terminal: NDArray[np.bool_],
    alpha: float,
    gamma: float,
    sarsa: bool,
    *,
    exponent: float,
    correction: float,
    sweep: bool,
    chained: NDArray[np.bool_],
) -> None:
    """Proportional prioritized replay by its definition (Schaul et al. 2016): priorities p_s = (|δ_s| +
    floor)^ω under θ at the start; each draw d picks the first s whose cumulative priority exceeds d·Σp,
    steps with α (min p / p_s)^β, and sets p_s from its δ; with ``sweep``, p_{s−1} is then set from its new
    δ where sample s − 1 leads into x_s (``chained[s − 1]``)."""

    def td(s: int) -> float:
        nxt = None if terminal[s] else phi_next[s]
        return temporal_difference(theta, phi[s], int(u[s]), float(r[s]), nxt, int(u_next[s]), gamma, sarsa)

    p = np.array([(abs(td(s)) + PRIORITY_FLOOR) ** exponent for s in range(r.shape[0])])
    for d in draws:
        cumulative = np.cumsum(p)
        s = min(int(np.searchsorted(cumulative, d * cumulative[-1], side="right")), r.shape[0] - 1)
        weight = (p.min() / p[s]) ** correction
        nxt = None if terminal[s] else phi_next[s]
        delta = update(
            theta, phi[s], int(u[s]), float(r[s]), nxt, int(u_next[s]), alpha * weight, gamma, sarsa
        )
        p[s] = (abs(delta) + PRIORITY_FLOOR) ** exponent
        if sweep and s > 0 and chained[s - 1]:
            p[s - 1] = (abs(td(s - 1)) + PRIORITY_FLOOR) ** exponent
