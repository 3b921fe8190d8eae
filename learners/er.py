"""ER-Q-learning and ER-SARSA (paper Section III, Algorithms 1–3).

The loop (``learners.loop``) collects a trajectory with the greedy policy plus exploration and adds its
samples to D; then ``end_trajectory`` runs LEARN: after trajectory l, N·l·T updates (the paper's budget; or
a fixed number per stage), each on

* a uniformly drawn sample (Algorithm 2, ``er-*-samples``), or
* the samples of uniformly drawn trajectories in causal order (Algorithm 3, ``er-*-trajectories``),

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
from learners.replay import ReplayData, from_layout, kernel_for, to_layout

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
        points = self.approx.grid.points
        kernel = kernel_for(points, self.theta.shape[0])
        th = to_layout(self.theta, points)
        data = ReplayData.of(memory, self.approx, alpha=self.cfg.alpha, gamma=self.gamma, sarsa=self.sarsa)
        n = memory.size
        if self.replay_trajectories:
            # N·l trajectories (paper); with the fixed budget, as many as give about updates_per_stage
            count = (
                self.cfg.N * memory.n_traj
                if self.cfg.budget == "paper"
                else max(1, round(self.cfg.updates_per_stage / max(1.0, n / memory.n_traj)))
            )
            order = rng.integers(0, memory.n_traj, count)
            per_item = data.traj_len[order]
            chunk = max(1, PROGRESS_CHUNK // max(1, int(per_item.mean())))
            run: Callable[[np.ndarray, np.ndarray, ReplayData], float] = kernel.replay_trajectories
        else:
            order = rng.integers(0, n, self.stage_size(memory))
            per_item = np.ones(order.shape[0], np.int64)
            chunk = PROGRESS_CHUNK
            run = kernel.replay_samples

        # One kernel call per chunk: the same updates in the same order, with progress between chunks.
        total_td, updates = 0.0, 0
        for begin in range(0, order.shape[0], chunk):
            part = order[begin : begin + chunk]
            done = int(per_item[begin : begin + chunk].sum())
            total_td += run(th, part, data) * done
            updates += done
            if self.progress is not None and order.shape[0] > chunk:
                self.progress(min(1.0, (begin + chunk) / order.shape[0]))
        self.theta = from_layout(th, points)
        return {"updates": updates, "mean_abs_td": total_td / max(updates, 1)}
