"""Near-optimal reference returns, for drawing learning curves against (paper Figs. 4–6).

Value iteration on a fine grid over the state box with (bi)linear interpolation of V, the plant's own
discrete action set and its exact compiled dynamics; angles are interpolated periodically, velocities with
clamping. The policy is then the one-step lookahead greedy in V on the true dynamics, and its return is
simulated from every state of X0 with the evaluation horizon. Refining the grid shows the convergence:
``reference_returns(spec, (51, 101, 201))``.

Tractable here for the pendulum (2-D). The manipulator (4-D, 9 actions) and the goalkeeper (hidden ball
state) are not: a 4-D grid fine enough to be near-optimal needs ~10⁸ nodes × 9 actions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from learners.evaluation import horizon
from learners.plant import CompiledPlant
from plants.spec import PlantSpec


@numba.njit(cache=True)
def _interp_setup(
    X: np.ndarray, low: np.ndarray, high: np.ndarray, n: int, wrap0: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Indices (4) and weights (4) of bilinear interpolation on an n×n grid for each row of X."""
    m = X.shape[0]
    idx = np.empty((m, 4), np.int64)
    wts = np.empty((m, 4))
    step0 = (high[0] - low[0]) / (n - 1) if not wrap0 else (high[0] - low[0]) / n
    step1 = (high[1] - low[1]) / (n - 1)
    for s in range(m):
        z0 = (X[s, 0] - low[0]) / step0
        z1 = min(max((X[s, 1] - low[1]) / step1, 0.0), n - 1.0)
        i0 = math.floor(z0)
        i1 = min(math.floor(z1), n - 2)
        a0 = z0 - i0
        a1 = z1 - i1
        if wrap0:
            i0 = i0 % n
            j0 = (i0 + 1) % n
        else:
            i0 = min(max(i0, 0), n - 2)
            a0 = min(max(z0 - i0, 0.0), 1.0)
            j0 = i0 + 1
        idx[s, 0] = i0 * n + i1
        idx[s, 1] = i0 * n + i1 + 1
        idx[s, 2] = j0 * n + i1
        idx[s, 3] = j0 * n + i1 + 1
        wts[s, 0] = (1 - a0) * (1 - a1)
        wts[s, 1] = (1 - a0) * a1
        wts[s, 2] = a0 * (1 - a1)
        wts[s, 3] = a0 * a1
    return idx, wts


@numba.njit(cache=True)
def _value_iteration(
    R: np.ndarray, idx: np.ndarray, wts: np.ndarray, gamma: float, tol: float, max_iter: int
) -> tuple[np.ndarray, int]:
    n_nodes, n_actions = R.shape
    V = np.zeros(n_nodes)
    Vn = np.empty(n_nodes)
    for it in range(max_iter):
        delta = 0.0
        for s in range(n_nodes):
            best = -np.inf
            for a in range(n_actions):
                j = s * n_actions + a
                v = R[s, a] + gamma * (
                    wts[j, 0] * V[idx[j, 0]]
                    + wts[j, 1] * V[idx[j, 1]]
                    + wts[j, 2] * V[idx[j, 2]]
                    + wts[j, 3] * V[idx[j, 3]]
                )
                if v > best:
                    best = v
            Vn[s] = best
            delta = max(delta, abs(best - V[s]))
        V[:] = Vn
        if delta < tol:
            return V, it + 1
    return V, max_iter


@dataclass
class Reference:
    grid: int
    mean_return: float
    returns: np.ndarray
    iterations: int


def reference_return(
    spec: PlantSpec, n: int = 201, X0: np.ndarray | None = None, tol: float = 1e-7
) -> Reference:
    """The near-optimal average return over X0 (default: the spec's) from an n×n grid."""
    if spec.state_dim != 2 or spec.episodic:
        raise ValueError(
            f"{spec.name}: the near-optimal reference is computed for 2-D non-episodic plants only"
        )
    plant = CompiledPlant(spec.name)
    low, high = spec.state_low, spec.state_high
    wrap0 = spec.wraps[0]
    th = np.linspace(low[0], high[0], n, endpoint=not wrap0)
    om = np.linspace(low[1], high[1], n)
    nodes = np.array([[a, b] for a in th for b in om])
    actions = spec.actions
    m = actions.shape[0]
    X = np.repeat(nodes, m, axis=0)
    U = np.tile(actions, (nodes.shape[0], 1))
    Xn = plant.step_batch(X, U)
    R = spec.reward(X, U).reshape(-1, m)
    idx, wts = _interp_setup(Xn, low, high, n, wrap0)
    V, iterations = _value_iteration(R, idx, wts, spec.gamma, tol, 100_000)
    X0 = spec.x0_eval if X0 is None else X0
    H = horizon(spec.gamma)
    S = np.array(X0, dtype=np.float64)
    total = np.zeros(S.shape[0])
    disc = 1.0
    for _ in range(H):
        cand = np.repeat(S, m, axis=0)
        Ucand = np.tile(actions, (S.shape[0], 1))
        nxt = plant.step_batch(cand, Ucand)
        ci, cw = _interp_setup(nxt, low, high, n, wrap0)
        r_c = spec.reward(cand, Ucand)
        q = (r_c + spec.gamma * (cw * V[ci]).sum(axis=1)).reshape(-1, m)
        a = np.argmax(q, axis=1)
        U_now = actions[a]
        total += disc * spec.reward(S, U_now)
        S = plant.step_batch(S, U_now)
        disc *= spec.gamma
    return Reference(n, float(total.mean()), total, iterations)


def reference_convergence(spec: PlantSpec, grids: tuple[int, ...] = (51, 101, 201, 401)) -> list[Reference]:
    return [reference_return(spec, n) for n in grids]
