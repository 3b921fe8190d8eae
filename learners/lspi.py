"""LSPI with online collection (paper IV-A2): after each collected trajectory, one policy-iteration step —
LSTD-Q evaluation of the current greedy policy h on all samples so far, then improvement (greedy in the new Q).

    A = Σ φ(x, u) (φ(x, u) − γ φ(x′, h(x′)))ᵀ + ridge·I,   b = Σ φ(x, u) r,   θ = A⁻¹ b

The learner splits A into the part that does not depend on the policy, Σ φ(x,u)φ(x,u)ᵀ (block-diagonal
by action, accumulated once per sample as it arrives), and the part that does, Σ φ(x,u)φ(x′,h(x′))ᵀ,
which each step forms block by block — (u, h(x′)) — as matrix products of the stored dense features:
the same A as ``lstdq_system`` (the per-sample reference, kept for the tests) at BLAS speed.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from learners.config import LSPIConfig
from learners.memory import SampleMemory
from learners.rbf import Approximator, expand_into, factors_into, greedy, vector_padded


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
    period: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    m, p = theta.shape
    n = m * p
    A = np.zeros((n, n))
    b = np.zeros(n)
    phi = np.empty(p)
    phi_next = np.empty(p)
    q = np.empty(m)
    f = np.zeros((counts.shape[0], vector_padded(counts.max())))
    for s in range(r.shape[0]):
        factors_into(x[s], low, spacing, counts, kappa, period, f)
        expand_into(f, counts, phi)
        u = u_index[s]
        un = -1
        if not terminal[s]:
            factors_into(x_next[s], low, spacing, counts, kappa, period, f)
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


@numba.njit(cache=True)
def dense_features(
    x: np.ndarray,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
) -> np.ndarray:
    """φ̄ of every row of x: (n, Π P_d)."""
    p = 1
    for c in counts:
        p *= c
    out = np.empty((x.shape[0], p))
    f = np.zeros((counts.shape[0], vector_padded(counts.max())))
    for s in range(x.shape[0]):
        factors_into(x[s], low, spacing, counts, kappa, period, f)
        expand_into(f, counts, out[s])
    return out


class LSTDQSystem:
    """A and b of LSTD-Q over a growing sample memory; new samples are folded in as they arrive."""

    def __init__(self, approx: Approximator, gamma: float) -> None:
        self.approx = approx
        self.gamma = gamma
        m, p = approx.zeros().shape
        self.seen = 0
        self.phi = np.zeros((0, p))
        self.phi_next = np.zeros((0, p))
        self.gram = np.zeros((m, p, p))
        self.b = np.zeros((m, p))

    def _features(self, x: np.ndarray) -> np.ndarray:
        a = self.approx
        return dense_features(np.ascontiguousarray(x), *a.kernel_grid)

    def add(self, memory: SampleMemory) -> None:
        n = memory.size
        if n < self.seen:  # the memory was replaced (a restore): start over
            self.__init__(self.approx, self.gamma)  # type: ignore[misc]
        new = slice(self.seen, n)
        phi, phi_next = self._features(memory.x[new]), self._features(memory.x_next[new])
        phi_next[memory.terminal[new]] = 0.0  # no bootstrap after a terminal sample
        u, r = memory.u_index[new], memory.r[new]
        for a in range(self.gram.shape[0]):
            rows = phi[u == a]
            self.gram[a] += rows.T @ rows
            self.b[a] += rows.T @ r[u == a]
        self.phi = np.concatenate([self.phi, phi])
        self.phi_next = np.concatenate([self.phi_next, phi_next])
        self.seen = n

    def system(self, theta: np.ndarray, u_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A and b for the greedy policy in θ (first maximising action, as everywhere in the lab)."""
        m, p = theta.shape
        policy = np.argmax(self.phi_next @ theta.T, axis=1)
        A = np.zeros((m * p, m * p))
        for u in range(m):
            of_u = u_index[: self.seen] == u
            A[u * p : (u + 1) * p, u * p : (u + 1) * p] += self.gram[u]
            for a in range(m):
                rows = of_u & (policy == a)
                if rows.any():
                    A[u * p : (u + 1) * p, a * p : (a + 1) * p] -= (
                        self.gamma * self.phi[rows].T @ self.phi_next[rows]
                    )
        return A, self.b.reshape(-1).copy()


class LSPILearner:
    online = False

    def __init__(self, cfg: LSPIConfig, approx: Approximator, gamma: float, **_: Any) -> None:
        self.cfg = cfg
        self.approx = approx
        self.gamma = gamma
        self.theta = approx.zeros()
        self.lstdq = LSTDQSystem(approx, gamma)

    def begin_trajectory(self) -> None:
        pass

    def observe(self, *_args: Any, **_kwargs: Any) -> None:
        pass

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        n = memory.size
        self.lstdq.add(memory)
        A, b = self.lstdq.system(self.theta, memory.u_index)
        A[np.diag_indices_from(A)] += self.cfg.ridge
        try:
            solution = np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            solution = np.linalg.lstsq(A, b, rcond=None)[0]
        self.theta = solution.reshape(self.theta.shape)
        return {"updates": 1, "samples": n}
