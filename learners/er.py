"""ER-Q-learning and ER-SARSA (paper Section III, Algorithms 1–3).

The loop (``learners.loop``) collects a trajectory with the greedy policy plus exploration and adds its
samples to D; then ``end_trajectory`` runs LEARN: after trajectory l, N·l·T updates (the paper's budget; or
a fixed number per stage), each on

* a uniformly drawn sample (Algorithm 2, ``er-*-samples``), or
* the samples of uniformly drawn trajectories in causal order (Algorithm 3, ``er-*-trajectories``),

with the temporal difference of Q-learning (max over the next actions) or SARSA (the next action taken).
The updates themselves run in one compiled kernel per stage (``learners._replay``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learners import _replay
from learners.config import ERConfig
from learners.memory import SampleMemory
from learners.rbf import Approximator


class ERLearner:
    online = False

    def __init__(
        self, cfg: ERConfig, approx: Approximator, gamma: float, *, sarsa: bool, trajectories: bool
    ) -> None:
        self.cfg = cfg
        self.approx = approx
        self.gamma = gamma
        self.sarsa = sarsa
        self.replay_trajectories = trajectories
        self.theta = approx.zeros()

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
        th = _replay.to_padded(self.theta, points)
        n = memory.size
        if self.replay_trajectories:
            # N·l trajectories (paper); with the fixed budget, as many as give about updates_per_stage
            count = (
                self.cfg.N * memory.n_traj
                if self.cfg.budget == "paper"
                else max(1, round(self.cfg.updates_per_stage / max(1.0, n / memory.n_traj)))
            )
            order = rng.integers(0, memory.n_traj, count)
            mean_td = _replay.replay_trajectories(
                th,
                order,
                memory.traj_start[: memory.n_traj],
                memory.traj_len[: memory.n_traj],
                memory.x[:n],
                memory.x_next[:n],
                memory.u_index[:n],
                memory.u_next_index[:n],
                memory.r[:n],
                memory.terminal[:n],
                self.cfg.alpha,
                self.gamma,
                self.sarsa,
                self.approx.grid.low,
                self.approx.widths,
                self.approx.counts,
                self.approx.kappas,
            )
            updates = int(memory.traj_len[order].sum())
        else:
            order = rng.integers(0, n, self.stage_size(memory))
            mean_td = _replay.replay_samples(
                th,
                order,
                memory.x[:n],
                memory.x_next[:n],
                memory.u_index[:n],
                memory.u_next_index[:n],
                memory.r[:n],
                memory.terminal[:n],
                self.cfg.alpha,
                self.gamma,
                self.sarsa,
                self.approx.grid.low,
                self.approx.widths,
                self.approx.counts,
                self.approx.kappas,
            )
            updates = int(order.shape[0])
        self.theta = _replay.from_padded(th, points)
        return {"updates": updates, "mean_abs_td": float(mean_td)}
