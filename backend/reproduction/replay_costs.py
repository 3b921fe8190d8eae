"""What one stage of each replay order costs per update on this machine: the table under beyond.md's replay
section (synthetic D of chained pendulum samples, the kernels the learners run)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

import plants


def _stages(kernel: Any, data: Any, n: int, rng: np.random.Generator) -> dict[str, Callable[[Any], object]]:
    """One stage of each order (N = 10, 200 trajectories of n/200) on θ in the kernels' layout."""
    from learners.replay import PriorityRule, PriorityTrees

    updates = 10 * n
    backward_order = np.tile(np.arange(199, -1, -1), 10)

    def prioritized(th: Any, sweep: bool) -> object:
        rule = PriorityRule(0.6, 0.4, sweep)
        trees = PriorityTrees.of(kernel.priorities(th, data, rule.exponent))
        return kernel.replay_prioritized(th, rng.random(updates), trees, data, rule)

    return {
        "random samples": lambda th: kernel.replay_samples(th, rng.integers(0, n, updates), data),
        "random trajectories": lambda th: kernel.replay_trajectories(th, rng.integers(0, 200, 2000), data),
        "backward": lambda th: kernel.replay_trajectories(th, backward_order, data, backward=True),
        "prioritized": lambda th: prioritized(th, False),
        "prioritized + sweep": lambda th: prioritized(th, True),
    }


def replay_costs(n: int = 60_000, repeats: int = 3) -> dict[str, float]:
    """Microseconds per update of one stage of each order on this machine (the pendulum's grid and D of
    ``n`` chained samples in 200 trajectories), median of ``repeats``: what a replay order costs."""
    from learners.rbf import Approximator, RBFGrid
    from learners.replay import ReplayData, kernel_for, to_layout

    spec = plants.spec("pendulum")
    rng = np.random.default_rng(0)
    x = rng.uniform(spec.state_low, spec.state_high, (n + 1, 2))
    lens = np.full(200, n // 200, np.int64)
    starts = np.arange(200, dtype=np.int64) * (n // 200)
    u = rng.integers(0, 3, n)
    out: dict[str, float] = {}
    for circular in (False, True):
        approx = Approximator(RBFGrid.for_spec(spec, circular=circular), 3)
        data = ReplayData(
            x[:-1], x[1:], u, np.roll(u, -1), -rng.random(n), np.zeros(n, np.bool_), starts, lens,
            0.1, 0.98, False, *approx.kernel_grid,
        )  # fmt: skip
        stages = _stages(kernel_for(approx.grid.points, 3, circular=circular), data, n, rng)
        if circular:
            stages = {"random samples, circular features (numba)": stages["random samples"]}
        th0 = to_layout(rng.normal(size=(3, 121)), approx.grid.points)
        for name, stage in stages.items():
            times = []
            for _ in range(repeats):
                th = th0.copy()
                start = time.perf_counter()
                stage(th)
                times.append(time.perf_counter() - start)
            out[name] = 1e6 * float(np.median(times)) / (10 * n)
    return out
