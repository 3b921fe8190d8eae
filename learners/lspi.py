"""LSPI with online collection (paper IV-A2): after each collected trajectory, one policy-iteration step —
LSTD-Q evaluation of the current greedy policy h on all samples so far, then improvement (greedy in the new Q).

    A = Σ φ(x, u) (φ(x, u) − γ φ(x′, h(x′)))ᵀ + ridge·I,   b = Σ φ(x, u) r,   θ = A⁻¹ b
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from learners.config import LSPIConfig
from learners.memory import SampleMemory
from learners.rbf import Approximator, expand_into, factors_into, greedy


@numba.njit(cache=True, nogil=True)
def lstdq_system(
    theta: np.ndarray,
    x: np.ndarray,
    x_next: np.ndarray,
    u_index: np.ndarray,
    r: np.ndarray,
    terminal: np.ndarray,
    gamma: float,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    m, p = theta.shape
    n = m * p
    A = np.zeros((n, n))
    b = np.zeros(n)
    phi = np.empty(p)
    phi_next = np.empty(p)
    q = np.empty(m)
    f = np.zeros((counts.shape[0], -(-counts.max() // 4) * 4))
    for s in range(r.shape[0]):
        factors_into(x[s], low, spacing, counts, kappa, f)
        expand_into(f, counts, phi)
        u = u_index[s]
        un = -1
        if not terminal[s]:
            factors_into(x_next[s], low, spacing, counts, kappa, f)
            expand_into(f, counts, phi_next)
            for a in range(m):
                acc = 0.0
                for i in range(p):
                    acc += theta[a, i] * phi_next[i]
                q[a] = acc
            un = greedy(q)
        row0 = u * p
        for i in range(p):
            pi = phi[i]
            if pi == 0.0:
                continue
            for j in range(p):
                A[row0 + i, row0 + j] += pi * phi[j]
            if un >= 0:
                col0 = un * p
                for j in range(p):
                    A[row0 + i, col0 + j] -= gamma * pi * phi_next[j]
            b[row0 + i] += pi * r[s]
    return A, b


class LSPILearner:
    online = False

    def __init__(self, cfg: LSPIConfig, approx: Approximator, gamma: float, **_: Any) -> None:
        self.cfg = cfg
        self.approx = approx
        self.gamma = gamma
        self.theta = approx.zeros()

    def begin_trajectory(self) -> None:
        pass

    def observe(self, *_args: Any) -> None:
        pass

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        n = memory.size
        A, b = lstdq_system(
            self.theta,
            memory.x[:n],
            memory.x_next[:n],
            memory.u_index[:n],
            memory.r[:n],
            memory.terminal[:n],
            self.gamma,
            self.approx.grid.low,
            self.approx.widths,
            self.approx.counts,
            self.approx.kappas,
        )
        A[np.diag_indices_from(A)] += self.cfg.ridge
        try:
            solution = np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            solution = np.linalg.lstsq(A, b, rcond=None)[0]
        self.theta = solution.reshape(self.theta.shape)
        return {"updates": 1, "samples": n}
