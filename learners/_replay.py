"""Compiled replay kernels: Algorithm 2 (separate samples) and Algorithm 3 (trajectories), for the Q-learning
and SARSA temporal differences of eq. (9). One call performs a whole update stage; no Python runs per
update, and the GIL is released while they run (``nogil``) so the worker's other threads — its event
feed above all — keep going during a long stage. The sample order comes from the caller (drawn with the session's numpy Generator), so a stage is
reproducible and resumable from the Generator's state alone.

Formulation (exact, memory-light):

* Features are formed from the stored state on the fly. The Gaussians on an equidistant grid satisfy
  g_{i+1}/g_i = exp(2(z − i) − 1) with z the state in grid steps, so one exponential per axis gives every
  factor by a recurrence (relative error ~1e-15); normalising per axis is exact because the normaliser is
  separable. A sample is then 2·D doubles of state instead of Π P_d features, and random replay stays in
  cache.
* φ̄(x) = w(x) ⊗ f_last(x): f_last are the last axis' factors (zero-padded to θ's row length,
  ``learners.rbf.theta_stride``, so the inner loops vectorise), w the outer product of the other axes'. θ_u is viewed as a (P_rest, P_last) matrix,
  θ_uᵀ φ̄(x) = wᵀ Θ_u f_last, and the update adds α δ w f_lastᵀ.
"""

from __future__ import annotations

import numba
import numpy as np

from learners.rbf import axis_factors, factors_into, rest_weights


@numba.njit(cache=True, fastmath=True, inline="always")
def _features(
    x: np.ndarray,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
    f: np.ndarray,
    w: np.ndarray,
) -> None:
    if counts.shape[0] == 2:
        # the common 2-D case (pendulum, goalkeeper): the first axis' factors are w itself
        axis_factors(x[0], low[0], spacing[0], counts[0], kappa[0], period[0], w)
        axis_factors(x[1], low[1], spacing[1], counts[1], kappa[1], period[1], f[1])
        return
    factors_into(x, low, spacing, counts, kappa, period, f)
    rest_weights(f, counts, w)


@numba.njit(cache=True)
def _factor_rows(th: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Zeroed per-axis factor rows, as wide as the widest axis and as θ's padded last axis."""
    width = th.shape[2]
    for c in counts:
        width = max(width, c)
    return np.zeros((counts.shape[0], width))


@numba.njit(cache=True, fastmath=True, inline="always")
def _q(th: np.ndarray, a: int, w: np.ndarray, f_last: np.ndarray) -> float:
    """wᵀ Θ_a f_last, one contiguous dot product per row of Θ_a (vectorises with fastmath)."""
    n_rest, n_last = th.shape[1], th.shape[2]
    acc = 0.0
    for i in range(n_rest):
        inner = 0.0
        for k in range(n_last):
            inner += th[a, i, k] * f_last[k]
        acc += w[i] * inner
    return acc


@numba.njit(cache=True, fastmath=True, inline="always")
def _td(
    th: np.ndarray,
    s: int,
    x: np.ndarray,
    x_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    gamma: float,
    sarsa: bool,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
    f: np.ndarray,
    w: np.ndarray,
) -> float:
    """δ of sample s under θ (eq. 9's temporal difference); leaves φ̄(x_s) in (w, f[last])."""
    last = counts.shape[0] - 1
    target = r[s]
    if not terminal[s]:
        _features(x_next[s], low, spacing, counts, kappa, period, f, w)
        if sarsa:
            target += gamma * _q(th, u_next_index[s], w, f[last])
        else:
            best = -np.inf
            for a in range(th.shape[0]):
                q_a = _q(th, a, w, f[last])
                if q_a > best:
                    best = q_a
            target += gamma * best
    _features(x[s], low, spacing, counts, kappa, period, f, w)
    return target - _q(th, u_index[s], w, f[last])


@numba.njit(cache=True, fastmath=True)
def _update(
    th: np.ndarray,
    s: int,
    x: np.ndarray,
    x_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
    sarsa: bool,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
    f: np.ndarray,
    w: np.ndarray,
) -> float:
    """θ_u ← θ_u + α δ φ̄(x_s) for sample s; returns δ."""
    delta = _td(
        th,
        s,
        x,
        x_next,
        u_index,
        u_next_index,
        r,
        terminal,
        gamma,
        sarsa,
        low,
        spacing,
        counts,
        kappa,
        period,
        f,
        w,
    )
    f_now = f[counts.shape[0] - 1]
    u = u_index[s]
    n_rest, n_last = th.shape[1], th.shape[2]
    step = alpha * delta
    for i in range(n_rest):
        c = step * w[i]
        for k in range(n_last):
            th[u, i, k] += c * f_now[k]
    return delta


@numba.njit(cache=True, nogil=True)
def replay_samples(
    th: np.ndarray,
    order: np.ndarray,
    x: np.ndarray,
    x_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
    sarsa: bool,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
) -> float:
    """Algorithm 2: one update per entry of ``order`` (sample indices). Returns the mean |δ|.

    ``th`` is θ in ``learners.replay.to_layout`` (M, P_rest, stride), updated in place."""
    f = _factor_rows(th, counts)
    w = np.empty(th.shape[1])
    total = 0.0
    for j in range(order.shape[0]):
        total += abs(
            _update(
                th,
                order[j],
                x,
                x_next,
                u_index,
                u_next_index,
                r,
                terminal,
                alpha,
                gamma,
                sarsa,
                low,
                spacing,
                counts,
                kappa,
                period,
                f,
                w,
            )
        )
    return total / max(order.shape[0], 1)


@numba.njit(cache=True, nogil=True)
def replay_trajectories(
    th: np.ndarray,
    traj_order: np.ndarray,
    traj_start: np.ndarray,
    traj_len: np.ndarray,
    x: np.ndarray,
    x_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
    sarsa: bool,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
    backward: bool,
) -> float:
    """Algorithm 3: each trajectory of ``traj_order`` replayed in causal order, or from its last sample to
    its first (``backward``). Returns the mean |δ|."""
    f = _factor_rows(th, counts)
    w = np.empty(th.shape[1])
    total = 0.0
    updates = 0
    for j in range(traj_order.shape[0]):
        t = traj_order[j]
        first, end = traj_start[t], traj_start[t] + traj_len[t]
        for i in range(first, end):
            s = first + end - 1 - i if backward else i
            total += abs(
                _update(
                    th,
                    s,
                    x,
                    x_next,
                    u_index,
                    u_next_index,
                    r,
                    terminal,
                    alpha,
                    gamma,
                    sarsa,
                    low,
                    spacing,
                    counts,
                    kappa,
                    period,
                    f,
                    w,
                )
            )
            updates += 1
    return total / max(updates, 1)


PRIORITY_FLOOR = 1e-4
"""Added to |δ| before the exponent, so that no sample's chance of replay falls to zero."""


@numba.njit(cache=True, nogil=True)
def initial_priorities(
    th: np.ndarray,
    x: np.ndarray,
    x_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    gamma: float,
    sarsa: bool,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
    exponent: float,
) -> np.ndarray:
    """(|δ_s| + floor)^ω of every stored sample under θ: a stage's starting priorities."""
    f = _factor_rows(th, counts)
    w = np.empty(th.shape[1])
    out = np.empty(r.shape[0])
    for s in range(r.shape[0]):
        delta = _td(
            th,
            s,
            x,
            x_next,
            u_index,
            u_next_index,
            r,
            terminal,
            gamma,
            sarsa,
            low,
            spacing,
            counts,
            kappa,
            period,
            f,
            w,
        )
        out[s] = (abs(delta) + PRIORITY_FLOOR) ** exponent
    return out


@numba.njit(cache=True)
def priority_trees(priorities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A sum tree and a min tree over the priorities (leaves from index ``cap``, root at 1)."""
    cap = 1
    while cap < priorities.shape[0]:
        cap *= 2
    sums = np.zeros(2 * cap)
    mins = np.full(2 * cap, np.inf)
    sums[cap : cap + priorities.shape[0]] = priorities
    mins[cap : cap + priorities.shape[0]] = priorities
    for i in range(cap - 1, 0, -1):
        sums[i] = sums[2 * i] + sums[2 * i + 1]
        mins[i] = min(mins[2 * i], mins[2 * i + 1])
    return sums, mins


@numba.njit(cache=True, inline="always")
def _set_priority(sums: np.ndarray, mins: np.ndarray, s: int, value: float) -> None:
    i = sums.shape[0] // 2 + s
    sums[i] = value
    mins[i] = value
    i //= 2
    while i >= 1:
        sums[i] = sums[2 * i] + sums[2 * i + 1]
        mins[i] = min(mins[2 * i], mins[2 * i + 1])
        i //= 2


@numba.njit(cache=True, inline="always")
def _draw(sums: np.ndarray, u: float) -> int:
    """The sample whose share of the total priority holds u·total (u in [0, 1))."""
    cap = sums.shape[0] // 2
    target = u * sums[1]
    i = 1
    while i < cap:
        left = 2 * i
        if target < sums[left] or sums[left + 1] <= 0.0:
            i = left
        else:
            target -= sums[left]
            i = left + 1
    return i - cap


@numba.njit(cache=True, nogil=True)
def replay_prioritized(
    th: np.ndarray,
    draws: np.ndarray,
    sums: np.ndarray,
    mins: np.ndarray,
    x: np.ndarray,
    x_next: np.ndarray,
    u_index: np.ndarray,
    u_next_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    alpha: float,
    gamma: float,
    sarsa: bool,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
    exponent: float,
    correction: float,
    sweep: bool,
) -> float:
    """Prioritized replay (Schaul et al. 2016, proportional): each draw picks sample s with probability
    p_s / Σp, updates it with the step α (p_min / p_s)^β (the importance correction, normalised so the
    largest weight is 1), and sets p_s = (|δ_s| + floor)^ω. ``sweep``: then the sample that led into x_s
    (s − 1, when its x′ is x_s) gets its priority from its new |δ| — prioritized sweeping's predecessor
    update on the stored transitions. The trees are updated in place (a stage runs in chunks). Returns the
    mean |δ| of the updates."""
    f = _factor_rows(th, counts)
    w = np.empty(th.shape[1])
    dims = x.shape[1]
    total = 0.0
    for j in range(draws.shape[0]):
        s = _draw(sums, draws[j])
        cap = sums.shape[0] // 2
        weight = (mins[1] / sums[cap + s]) ** correction
        delta = _update(
            th,
            s,
            x,
            x_next,
            u_index,
            u_next_index,
            r,
            terminal,
            alpha * weight,
            gamma,
            sarsa,
            low,
            spacing,
            counts,
            kappa,
            period,
            f,
            w,
        )
        total += abs(delta)
        _set_priority(sums, mins, s, (abs(delta) + PRIORITY_FLOOR) ** exponent)
        if sweep and s > 0 and not terminal[s - 1]:
            chained = True
            for d in range(dims):
                if x_next[s - 1, d] != x[s, d]:
                    chained = False
            if chained:
                before = _td(
                    th,
                    s - 1,
                    x,
                    x_next,
                    u_index,
                    u_next_index,
                    r,
                    terminal,
                    gamma,
                    sarsa,
                    low,
                    spacing,
                    counts,
                    kappa,
                    period,
                    f,
                    w,
                )
                _set_priority(sums, mins, s - 1, (abs(before) + PRIORITY_FLOOR) ** exponent)
    return total / max(draws.shape[0], 1)
