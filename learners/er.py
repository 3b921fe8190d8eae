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
from dataclasses import replace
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
    mean_weight,
    to_layout,
)

PROGRESS_CHUNK = 1 << 20
"""Updates per kernel call in a stage; progress is reported between calls."""

DRAW_CHUNK = PROGRESS_CHUNK
"""Replay indices drawn at a time, so a stage's memory is bounded by this and not by N·l·T (10⁵ × 10⁵
drawn at once asked for 80 GB). A stage of at most this many draws takes them in one call: the very
stream of earlier versions (every paper-sized stage). Longer stages draw chunk by chunk, still seeded and
resumed exactly, but not the stream of one call (numpy's bounded integers restart their 32-bit buffer per
call)."""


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

    def observe(self, *_args: Any, **_kwargs: Any) -> None:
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
            count, high = self._trajectory_count(memory), memory.n_traj
            newest_first = np.arange(memory.n_traj - 1, -1, -1, dtype=np.int64)
            per_call = max(1, PROGRESS_CHUNK // max(1, memory.size // max(1, memory.n_traj)))

            def draw(begin: int, n: int) -> np.ndarray:
                if backward:
                    return newest_first[np.arange(begin, begin + n) % high]
                return rng.integers(0, high, n)

            def run(part: np.ndarray) -> tuple[float, int]:
                done = int(data.traj_len[part].sum())
                return kernel.replay_trajectories(th, part, data, backward=backward) * done, done

        else:
            count, per_call = self.stage_size(memory), PROGRESS_CHUNK

            def draw(begin: int, n: int) -> np.ndarray:
                return rng.integers(0, memory.size, n)

            def run(part: np.ndarray) -> tuple[float, int]:
                return kernel.replay_samples(th, part, data) * part.shape[0], part.shape[0]

        # One kernel call per chunk: the same updates in the same order, with progress between calls.
        total_td, updates = 0.0, 0
        for drawn in range(0, count, DRAW_CHUNK):
            order = draw(drawn, min(DRAW_CHUNK, count - drawn))
            for begin in range(0, order.shape[0], per_call):
                td, done = run(order[begin : begin + per_call])
                total_td, updates = total_td + td, updates + done
                self._report(drawn + begin + per_call, count, per_call)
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
        rule = PriorityRule(
            self.cfg.priority_exponent, self.correction(memory.n_traj), self.cfg.priority_sweep
        )
        priorities = kernel.priorities(th, data, rule.exponent)
        trees = PriorityTrees.of(priorities)
        if self.cfg.priority_weights == "mean":
            data = replace(data, alpha=data.alpha / mean_weight(priorities, rule.correction))
        count = self.stage_size(memory)
        total_td = 0.0
        for begin in range(0, count, DRAW_CHUNK):  # uniform doubles: chunked, the very same stream
            part = rng.random(min(DRAW_CHUNK, count - begin))
            total_td += kernel.replay_prioritized(th, part, trees, data, rule) * part.shape[0]
            self._report(begin + DRAW_CHUNK, count, DRAW_CHUNK)
        return {"updates": count, "mean_abs_td": total_td / max(count, 1)}

    def correction(self, trajectories: int) -> float:
        """β after ``trajectories`` trajectories: from priority_correction to priority_correction_end, linearly
        over priority_anneal of them (a function of D alone, so a resumed stage is the same stage)."""
        start, end = self.cfg.priority_correction, self.cfg.priority_correction_end
        return start + (end - start) * min(
            1.0, max(0, trajectories - 1) / max(1, self.cfg.priority_anneal - 1)
        )

    def _report(self, done: int, total: int, chunk: int) -> None:
        if self.progress is not None and total > chunk:
            self.progress(min(1.0, done / total))
