"""Replay updates per second of each ER kernel on the pendulum with D = 60 000 stored samples (the end of a
paper run), in random order, beside a plain numpy per-update baseline measured in the same run. Each
kernel is timed twice: the C kernel compiled for the pendulum's shape (``learners.native``, what sessions
use) and the generic numba kernel (``learners._replay``, the fallback without a C compiler). Beside the
paper's two orders, the Section V ones: backward trajectories and prioritized replay (with and without the
predecessor sweep; the stage's start — every sample's priority from its |δ| — is included), and random
samples with circular features (numba only).

    .venv/bin/python benchmarks/replay.py [--json] [--repeats 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

import numpy as np

import plants
from learners import native, reference
from learners.rbf import Approximator, RBFGrid
from learners.replay import NumbaReplay, PriorityRule, PriorityTrees, ReplayData, to_layout


def main() -> None:
    parser = argparse.ArgumentParser(description="ER replay kernel throughput")
    parser.add_argument("--samples", type=int, default=60_000)
    parser.add_argument("--updates", type=int, default=3_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    spec = plants.spec("pendulum")
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, spec.n_actions)
    rng = np.random.default_rng(0)
    S = args.samples
    x = rng.uniform(spec.state_low, spec.state_high, (S, 2))
    xn = rng.uniform(spec.state_low, spec.state_high, (S, 2))
    u = rng.integers(0, 3, S)
    un = rng.integers(0, 3, S)
    r = -rng.uniform(0, 100, S)
    terminal = np.zeros(S, np.bool_)
    order = rng.integers(0, S, args.updates)
    n_traj = S // 300
    # stored as collected: inside a trajectory the next state of sample s is the state of sample s + 1
    chained = np.arange(S) % 300 != 299
    xn[chained] = x[1:][chained[:-1]]
    starts = np.arange(n_traj) * 300
    lens = np.full(n_traj, 300)
    traj_order = rng.integers(0, n_traj, args.updates // 300)

    data = ReplayData(x, xn, u, un, r, terminal, starts, lens, 0.1, 0.98, False, *approx.kernel_grid)
    sarsa_data = dataclasses.replace(data, sarsa=True)
    circular = Approximator(RBFGrid.for_spec(spec, circular=True), spec.n_actions)
    circular_data = ReplayData(
        x, xn, u, un, r, terminal, starts, lens, 0.1, 0.98, False, *circular.kernel_grid
    )
    draws = rng.random(args.updates)
    backward_order = np.resize(np.arange(n_traj - 1, -1, -1), args.updates // 300)

    c_kernel = native.kernel_for(grid.points, spec.n_actions)
    if c_kernel is None:
        raise SystemExit("no C kernel (no compiler, or ERLAB_NATIVE=0): nothing to compare")

    def kernel(name: str) -> float:
        impl, _, algorithm = name.partition(" ")
        replay = c_kernel if impl == "c" else NumbaReplay()
        th = to_layout(approx.zeros(), grid.points)
        bundle = sarsa_data if "sarsa" in algorithm else data
        t0 = time.perf_counter()
        if algorithm.endswith("backward"):
            replay.replay_trajectories(th, backward_order[: args.updates // 300], bundle, backward=True)
            n = int(lens[backward_order[: args.updates // 300]].sum())
        elif "prioritized" in algorithm:
            rule = PriorityRule(0.6, 0.4, sweep=algorithm.endswith("sweep"))
            trees = PriorityTrees.of(replay.priorities(th, bundle, rule.exponent))
            replay.replay_prioritized(th, draws[: args.updates], trees, bundle, rule)
            n = min(args.updates, draws.shape[0])
        elif algorithm.endswith("circular"):
            replay.replay_samples(th, order[: args.updates], circular_data)
            n = min(args.updates, order.shape[0])
        elif algorithm.endswith("trajectories"):
            replay.replay_trajectories(th, traj_order[: args.updates // 300], bundle)
            n = int(lens[traj_order[: args.updates // 300]].sum())
        else:
            replay.replay_samples(th, order[: args.updates], bundle)
            n = min(args.updates, order.shape[0])
        return n / (time.perf_counter() - t0)

    # baseline: numpy, one update at a time, dense features precomputed (the simple way)
    phi = np.array([approx.features(v) for v in x[:5000]])
    phin = np.array([approx.features(v) for v in xn[:5000]])
    base_order = rng.integers(0, 5000, 20_000)

    def baseline() -> float:
        theta = approx.zeros()
        t0 = time.perf_counter()
        reference.replay_samples(theta, base_order, phi, phin, u, un, r, terminal, 0.1, 0.98, False)
        return base_order.shape[0] / (time.perf_counter() - t0)

    algorithms = [
        "er-q-samples",
        "er-sarsa-samples",
        "er-q-trajectories",
        "er-sarsa-trajectories",
        "er-q-backward",
        "er-q-prioritized",
        "er-q-prioritized-sweep",
    ]
    names = [f"{impl} {a}" for impl in ("c", "numba") for a in algorithms] + ["numba er-q-circular"]
    for name in names:  # compile
        small = args.updates
        args.updates = 10
        kernel(name)
        args.updates = small
    results = {name: statistics.median(kernel(name) for _ in range(args.repeats)) for name in names}
    base = statistics.median(baseline() for _ in range(3))
    out = {
        "baseline_numpy_updates_per_s": base,
        "kernels": {k: {"updates_per_s": v, "ratio": v / base} for k, v in results.items()},
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"D = {S} pendulum samples, median of {args.repeats}")
    print(f"  numpy per-update baseline      {base / 1e6:8.3f} M updates/s")
    for k, v in results.items():
        print(f"  {k:30s} {v / 1e6:8.3f} M updates/s  ({v / base:6.0f}x baseline)")


if __name__ == "__main__":
    main()
