"""Classic gradient Q(λ) and SARSA(λ) with replacing eligibility traces (paper eq. 9–11), the baselines of
Section IV-A2. Updates happen online after every sample; the policy changes with every update.

``q-batch-end`` (the paper's footnote 5) is Q(λ) whose policy changes only at the end of each trajectory,
as ER's does: the same online updates run on a working copy of θ during the trial, the policy acts on the
θ of the trial's start, and the working copy becomes θ when the trial ends.

Traces follow the paper's eq. (10), e_k = min(λ e_{k−1} + φ(x_k, u_k), 1), unless ``trace_gamma`` asks for the
common γλ decay. Q(λ) resets the trace after an exploratory action (Watkins); both reset at a trial start.
"""

from __future__ import annotations

import numba
import numpy as np

from learners.config import TraceConfig
from learners.memory import SampleMemory
from learners.rbf import Approximator, expand_into, factors_into


@numba.njit(cache=True)
def trace_step(
    theta: np.ndarray,
    trace: np.ndarray,
    phi: np.ndarray,
    phi_next: np.ndarray,
    u: int,
    target_next: float,
    r: float,
    alpha: float,
    decay: float,
) -> float:
    """e ← min(decay·e + φ(x, u), 1); θ ← θ + α δ e, with δ = r + target_next − θ_uᵀφ̄(x)."""
    q = 0.0
    for i in range(phi.shape[0]):
        q += theta[u, i] * phi[i]
    delta = r + target_next - q
    m, n = theta.shape
    for a in range(m):
        for i in range(n):
            e = decay * trace[a, i]
            if a == u:
                e += phi[i]
            trace[a, i] = min(e, 1.0)
            theta[a, i] += alpha * delta * trace[a, i]
    return delta


class TraceLearner:
    online = True

    def __init__(
        self, cfg: TraceConfig, approx: Approximator, gamma: float, *, sarsa: bool, deferred: bool = False
    ) -> None:
        self.cfg = cfg
        self.approx = approx
        self.gamma = gamma
        self.sarsa = sarsa
        self.deferred = deferred
        """Learn on a working copy during the trial; θ (the policy's) takes it at the trial's end."""
        self.theta = approx.zeros()
        self._learning = self.theta
        self.trace = approx.zeros()
        self.decay = cfg.lam * (gamma if cfg.trace_gamma else 1.0)
        self._phi = np.zeros(approx.grid.n_state_features)
        self._phi_next = np.zeros(approx.grid.n_state_features)
        self._f = np.zeros((len(approx.grid.points), approx.grid.factor_width))
        self.updates = 0

    def begin_trajectory(self) -> None:
        self.trace[:] = 0.0
        # θ may have been replaced (a restore, a faulted trial undone): learn from the current one
        self._learning = self.theta.copy() if self.deferred else self.theta

    def _features(self, x: np.ndarray, out: np.ndarray) -> None:
        factors_into(x, *self.approx.kernel_grid, self._f)
        expand_into(self._f, self.approx.counts, out)

    def observe(
        self,
        x: np.ndarray,
        u: int,
        r: float,
        x_next: np.ndarray,
        u_next: int,
        terminal: bool,
        explored_next: bool,
        **_: object,
    ) -> None:
        """One online update for (x, u, r, x′) with u′ the action that will be taken at x′."""
        self._features(x, self._phi)
        target_next = 0.0
        if not terminal:
            self._features(x_next, self._phi_next)
            q_next = self._learning @ self._phi_next
            target_next = self.gamma * (q_next[u_next] if self.sarsa else q_next.max())
        trace_step(
            self._learning,
            self.trace,
            self._phi,
            self._phi_next,
            u,
            target_next,
            r,
            self.cfg.alpha,
            self.decay,
        )
        self.updates += 1
        if not self.sarsa and explored_next:
            self.trace[:] = 0.0  # Watkins: the exploratory action breaks the greedy chain

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        if self.deferred:
            self.theta = self._learning
        updates, self.updates = self.updates, 0
        return {"updates": updates}
