"""Compiled replay kernels: Algorithm 2 (separate samples) and Algorithm 3 (trajectories), for the Q-learning
and SARSA temporal differences of eq. (9). One call performs a whole update stage; no Python runs per
update. The sample order comes from the caller (drawn with the session's numpy Generator), so a stage is
reproducible and resumable from the Generator's state alone.

Formulation: φ̄(x) = w(x) ⊗ f_last(x), where f_last is the last axis' normalised Gaussians (zero-padded to a
multiple of 4 so the inner loops vectorise) and w the outer product of the other axes' factors. θ_u is
viewed as a (P_rest, P_last) matrix, so θ_uᵀ φ̄(x) = wᵀ Θ_u f_last and the update adds α δ w f_lastᵀ.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _rest_weights(f: np.ndarray, counts: np.ndarray, w: np.ndarray) -> None:
    """Outer product of the factors of every axis but the last into w (first axis slowest)."""
    w[0] = 1.0
    size = 1
    for d in range(counts.shape[0] - 1):
        p = counts[d]
        for a in range(size - 1, -1, -1):
            base = w[a]
            for i in range(p - 1, -1, -1):
                w[a * p + i] = base * f[d, i]
        size *= p


@numba.njit(cache=True, fastmath=True, inline="always")
def _q(th: np.ndarray, a: int, w: np.ndarray, f_last: np.ndarray, v: np.ndarray) -> float:
    n_rest, n_last = th.shape[1], th.shape[2]
    for k in range(n_last):
        v[k] = 0.0
    for i in range(n_rest):
        c = w[i]
        for k in range(n_last):
            v[k] += c * th[a, i, k]
    acc = 0.0
    for k in range(n_last):
        acc += v[k] * f_last[k]
    return acc


@numba.njit(cache=True, fastmath=True)
def _update(
    th: np.ndarray,
    s: int,
    fx: np.ndarray,
    fx_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
    sarsa: bool,
    counts: np.ndarray,
    w: np.ndarray,
    v: np.ndarray,
) -> float:
    last = counts.shape[0] - 1
    n_rest, n_last = th.shape[1], th.shape[2]
    target = r[s]
    if not terminal[s]:
        _rest_weights(fx_next[s], counts, w)
        f_next = fx_next[s, last]
        if sarsa:
            target += gamma * _q(th, u_next_index[s], w, f_next, v)
        else:
            best = -np.inf
            for a in range(th.shape[0]):
                q_a = _q(th, a, w, f_next, v)
                if q_a > best:
                    best = q_a
            target += gamma * best
    u = u_index[s]
    _rest_weights(fx[s], counts, w)
    f_now = fx[s, last]
    delta = target - _q(th, u, w, f_now, v)
    step = alpha * delta
    for i in range(n_rest):
        c = step * w[i]
        for k in range(n_last):
            th[u, i, k] += c * f_now[k]
    return delta


@numba.njit(cache=True)
def replay_samples(
    th: np.ndarray,
    order: np.ndarray,
    fx: np.ndarray,
    fx_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
    sarsa: bool,
    counts: np.ndarray,
) -> float:
    """Algorithm 2: one update per entry of ``order`` (sample indices). Returns the mean |δ|.

    ``th`` is the padded parameter array (M, P_rest, P_last_padded), updated in place."""
    w = np.empty(th.shape[1])
    v = np.empty(th.shape[2])
    total = 0.0
    for j in range(order.shape[0]):
        total += abs(
            _update(
                th,
                order[j],
                fx,
                fx_next,
                u_index,
                u_next_index,
                r,
                terminal,
                alpha,
                gamma,
                sarsa,
                counts,
                w,
                v,
            )
        )
    return total / max(order.shape[0], 1)


@numba.njit(cache=True)
def replay_trajectories(
    th: np.ndarray,
    traj_order: np.ndarray,
    traj_start: np.ndarray,
    traj_len: np.ndarray,
    fx: np.ndarray,
    fx_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
    sarsa: bool,
    counts: np.ndarray,
) -> float:
    """Algorithm 3: each trajectory of ``traj_order`` replayed in causal order. Returns the mean |δ|."""
    w = np.empty(th.shape[1])
    v = np.empty(th.shape[2])
    total = 0.0
    updates = 0
    for j in range(traj_order.shape[0]):
        t = traj_order[j]
        for s in range(traj_start[t], traj_start[t] + traj_len[t]):
            total += abs(
                _update(
                    th, s, fx, fx_next, u_index, u_next_index, r, terminal, alpha, gamma, sarsa, counts, w, v
                )
            )
            updates += 1
    return total / max(updates, 1)


def pad_width(points: int) -> int:
    return -(-points // 4) * 4


def to_padded(theta: np.ndarray, points: tuple[int, ...]) -> np.ndarray:
    """θ (M, P) -> (M, P_rest, P_last padded with zeros)."""
    m = theta.shape[0]
    last = points[-1]
    rest = int(np.prod(points[:-1])) if len(points) > 1 else 1
    out = np.zeros((m, rest, pad_width(last)))
    out[:, :, :last] = theta.reshape(m, rest, last)
    return out


def from_padded(th: np.ndarray, points: tuple[int, ...]) -> np.ndarray:
    m = th.shape[0]
    return np.ascontiguousarray(th[:, :, : points[-1]]).reshape(m, -1)
