"""ER-Q-learning and ER-SARSA (paper Section III, Algorithms 1–3).

The loop (``learners.loop``) collects a trajectory with the greedy policy plus exploration and adds its
samples to D; then ``end_trajectory`` runs LEARN: after trajectory l, N·l·T updates (the paper's budget; or
a fixed number per stage), each on

* a uniformly drawn sample (Algorithm 2, ``er-*-samples``), or
* the samples of uniformly drawn trajectories in causal order (Algorithm 3, ``er-*-trajectories``),

or, in the orders the paper's Section V leaves open (``order``): every stored trajectory from its last
sample to its first, newest first (``backward``), or samples drawn by |δ| with an importance correction and,
optionally, prioritized sweeping's predecessor updates (``prioritized``; Schaul et al. 2016) —
with the temporal difference of Q-learning (max over the next actions) or SARSA (the next action taken).
The updates themselves run in one compiled kernel per stage: the C kernel built for this approximator's
shape (``learners.native``) where a C compiler is available, else the numba kernel (``learners._replay``),
chosen by ``learners.replay.kernel_for`` and fed one ``ReplayData`` bundle;
both give the same θ to rounding.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from learners.config import ERConfig
from learners.memory import SampleMemory
from learners.rbf import Approximator
from learners.replay import (
    PriorityRule,
    PriorityTrees,
    ReplayData,
    ReplayKernel,
    from_layout,
    kernel_for,
    to_layout,
)

PROGRESS_CHUNK = 1 << 20
"""Updates per kernel call in a stage; progress is reported between calls."""


class ERLearner:
    online = False

    def __init__(
        self,
        cfg: ERConfig,
        approx: Approximator,
        gamma: float,
        *,
        sarsa: bool,
        trajectories: bool,
        progress: Callable[[float], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.approx = approx
        self.gamma = gamma
        self.sarsa = sarsa
        self.replay_trajectories = trajectories
        self.theta = approx.zeros()
        self.progress = progress
        """Called with the fraction done between chunks of a long update stage."""

    def begin_trajectory(self) -> None:
        pass

    def observe(self, *_args: Any) -> None:
        pass  # ER learns between trajectories only

    def stage_size(self, memory: SampleMemory) -> int:
        """Updates in the next stage: N·l·T (N·|D| here, equal for fixed-length trajectories) or fixed."""
        if self.cfg.budget == "fixed":
            return self.cfg.updates_per_stage
        return self.cfg.N * memory.size

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        grid = self.approx.grid
        kernel = kernel_for(grid.points, self.theta.shape[0], circular=any(grid.circular))
        th = to_layout(self.theta, grid.points)
        data = ReplayData.of(memory, self.approx, alpha=self.cfg.alpha, gamma=self.gamma, sarsa=self.sarsa)
        if self.cfg.order == "prioritized":
            stats = self._prioritized_stage(kernel, th, data, memory, rng)
        else:
            stats = self._ordered_stage(kernel, th, data, memory, rng)
        self.theta = from_layout(th, grid.points)
        return stats

    def _trajectory_count(self, memory: SampleMemory) -> int:
        """Trajectories replayed in a stage: N·l (paper); with the fixed budget, as many as give about
        updates_per_stage."""
        if self.cfg.budget == "paper":
            return self.cfg.N * memory.n_traj
        return max(1, round(self.cfg.updates_per_stage / max(1.0, memory.size / memory.n_traj)))

    def _ordered_stage(
        self,
        kernel: ReplayKernel,
        th: np.ndarray,
        data: ReplayData,
        memory: SampleMemory,
        rng: np.random.Generator,
    ) -> dict[str, float]:
        """Random samples (Alg. 2), random trajectories in causal order (Alg. 3), or every trajectory
        backward, newest first, round after round (no draw: the order is fixed)."""
        backward = self.cfg.order == "backward"
        if self.replay_trajectories:
            count = self._trajectory_count(memory)
            if backward:
                newest_first = np.arange(memory.n_traj - 1, -1, -1, dtype=np.int64)
                order = newest_first[np.arange(count) % memory.n_traj]
            else:
                order = rng.integers(0, memory.n_traj, count)
            per_item = data.traj_len[order]
            chunk = max(1, PROGRESS_CHUNK // max(1, int(per_item.mean())))

            def run(part: np.ndarray) -> float:
                return kernel.replay_trajectories(th, part, data, backward=backward)

        else:
            order = rng.integers(0, memory.size, self.stage_size(memory))
            per_item = np.ones(order.shape[0], np.int64)
            chunk = PROGRESS_CHUNK

            def run(part: np.ndarray) -> float:
                return kernel.replay_samples(th, part, data)

        # One kernel call per chunk: the same updates in the same order, with progress between chunks.
        total_td, updates = 0.0, 0
        for begin in range(0, order.shape[0], chunk):
            done = int(per_item[begin : begin + chunk].sum())
            total_td += run(order[begin : begin + chunk]) * done
            updates += done
            self._report(begin + chunk, order.shape[0], chunk)
        return {"updates": updates, "mean_abs_td": total_td / max(updates, 1)}

    def _prioritized_stage(
        self,
        kernel: ReplayKernel,
        th: np.ndarray,
        data: ReplayData,
        memory: SampleMemory,
        rng: np.random.Generator,
    ) -> dict[str, float]:
        """N·|D| prioritized updates; the priorities start from every sample's |δ| under the current θ, so
        a stage depends on (θ, D, the Generator) alone, as the others do, and a resume stays exact."""
        rule = PriorityRule(self.cfg.priority_exponent, self.cfg.priority_correction, self.cfg.priority_sweep)
        trees = PriorityTrees.of(kernel.priorities(th, data, rule.exponent))
        draws = rng.random(self.stage_size(memory))
        total_td = 0.0
        for begin in range(0, draws.shape[0], PROGRESS_CHUNK):
            part = draws[begin : begin + PROGRESS_CHUNK]
            total_td += kernel.replay_prioritized(th, part, trees, data, rule) * part.shape[0]
            self._report(begin + PROGRESS_CHUNK, draws.shape[0], PROGRESS_CHUNK)
        updates = int(draws.shape[0])
        return {"updates": updates, "mean_abs_td": total_td / max(updates, 1)}

    def _report(self, done: int, total: int, chunk: int) -> None:
        if self.progress is not None and total > chunk:
            self.progress(min(1.0, done / total))
