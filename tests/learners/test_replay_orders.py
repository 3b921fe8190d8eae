"""The replay orders of the paper's Section V — backward and prioritized — and circular features: each
compiled kernel (numba and C) against the plain numpy reference, and the sessions that use them."""

from __future__ import annotations

import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import plants
from learners import LearningSession, TrajectoryCollected, er, native, reference, resolve, simulated
from learners.config import ConfigError, ERConfig
from learners.er import ERLearner
from learners.memory import SampleMemory, Trajectory
from learners.rbf import Approximator, RBFGrid
from learners.replay import (
    NumbaReplay,
    PriorityRule,
    PriorityTrees,
    ReplayData,
    ReplayKernel,
    from_layout,
    kernel_for,
    to_layout,
)
from tests.learners.test_kernels import bundle, random_samples


@pytest.fixture(autouse=True)
def fresh_kernels(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setenv("ERLAB_KERNEL_CACHE", str(tmp_path / "kernels"))
    native.kernel_for.cache_clear()
    yield
    native.kernel_for.cache_clear()


def kernels(points: tuple[int, ...], n_actions: int) -> list[ReplayKernel]:
    compiled = native.kernel_for(points, n_actions)
    assert compiled is not None, "gcc is part of the lab's machine"
    return [NumbaReplay(), compiled]


def chained_samples(name: str, starts: list[int], lens: list[int], seed: int = 0) -> dict[str, np.ndarray]:
    """Random samples cut into trajectories whose x′ is the next sample's x (as collected ones are)."""
    d = random_samples(name, sum(lens), seed)
    d["terminal"][:] = False
    for s0, n in zip(starts, lens, strict=True):
        d["xn"][s0 : s0 + n - 1] = d["x"][s0 + 1 : s0 + n]
    d["terminal"][starts[-1] + lens[-1] - 1] = True
    return d


def dense(approx: Approximator, d: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    grid = approx.grid
    return (
        np.array([reference.features(grid, v) for v in d["x"]]),
        np.array([reference.features(grid, v) for v in d["xn"]]),
    )


@pytest.mark.parametrize("name", ["pendulum", "manipulator"])
@pytest.mark.parametrize("sarsa", [False, True])
def test_backward_replay_is_each_trajectory_last_sample_first(name: str, sarsa: bool) -> None:
    spec = plants.spec(name)
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, spec.n_actions)
    starts, lens = [0, 40, 70], [40, 30, 50]
    d = chained_samples(name, starts, lens)
    data = bundle(d, approx, sarsa=sarsa, starts=starts, lens=lens)
    traj_order = np.array([2, 1, 0, 2, 1, 0])  # newest first, twice: what a stage with N = 2 replays
    order = np.concatenate([np.arange(starts[t] + lens[t] - 1, starts[t] - 1, -1) for t in traj_order])
    phi, phin = dense(approx, d)
    want = approx.zeros()
    reference.replay_samples(want, order, phi, phin, d["u"], d["un"], d["r"], d["terminal"], 0.1, 0.98, sarsa)
    assert np.abs(want).max() > 0.1  # the updates did move θ
    for kernel in kernels(grid.points, spec.n_actions):
        th = to_layout(approx.zeros(), grid.points)
        kernel.replay_trajectories(th, traj_order, data, backward=True)
        np.testing.assert_allclose(
            from_layout(th, grid.points), want, rtol=1e-9, atol=1e-9 * np.abs(want).max(), err_msg=str(kernel)
        )


@pytest.mark.parametrize("name", ["pendulum", "manipulator"])
@pytest.mark.parametrize("sweep", [False, True])
def test_prioritized_replay_equals_its_definition(name: str, sweep: bool) -> None:
    spec = plants.spec(name)
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, spec.n_actions)
    starts, lens = [0, 60], [60, 90]
    d = chained_samples(name, starts, lens, seed=3)
    data = bundle(d, approx, starts=starts, lens=lens)
    rule = PriorityRule(exponent=0.6, correction=0.4, sweep=sweep)
    draws = np.random.default_rng(2).random(2000)
    phi, phin = dense(approx, d)
    chained = np.zeros(150, np.bool_)
    chained[:59] = chained[60:149] = True
    want = approx.zeros()
    want[:] = np.random.default_rng(4).normal(0, 1, want.shape)  # a θ with δs of many sizes
    start = want.copy()
    reference.replay_prioritized(
        want, draws, phi, phin, d["u"], d["un"], d["r"], d["terminal"], 0.1, 0.98, False,
        exponent=0.6, correction=0.4, sweep=sweep, chained=chained,
    )  # fmt: skip
    for kernel in kernels(grid.points, spec.n_actions):
        th = to_layout(start, grid.points)
        trees = PriorityTrees.of(kernel.priorities(th, data, rule.exponent))
        # the stage in two calls (as a long one runs in chunks): the trees carry over
        kernel.replay_prioritized(th, draws[:700], trees, data, rule)
        kernel.replay_prioritized(th, draws[700:], trees, data, rule)
        np.testing.assert_allclose(
            from_layout(th, grid.points), want, rtol=1e-9, atol=1e-9 * np.abs(want).max(), err_msg=str(kernel)
        )


def test_priorities_favour_large_temporal_differences() -> None:
    spec = plants.spec("pendulum")
    approx = Approximator(RBFGrid.for_spec(spec), spec.n_actions)
    d = random_samples("pendulum", 50)
    d["r"][:] = 0.0
    d["r"][7] = -100.0  # the one surprising sample
    th = to_layout(approx.zeros(), approx.grid.points)
    for kernel in kernels(approx.grid.points, spec.n_actions):
        p = kernel.priorities(th, bundle(d, approx), 0.6)
        np.testing.assert_allclose(p[7], (100.0 + 1e-4) ** 0.6)
        probabilities = PriorityTrees.of(p).probabilities(50)
        assert probabilities.sum() == pytest.approx(1.0)
        big, small = (100.0 + 1e-4) ** 0.6, 1e-4**0.6
        assert probabilities[7] == pytest.approx(big / (big + 49 * small))  # 0.988
    uniform = PriorityTrees.of(NumbaReplay().priorities(th, bundle(d, approx), 0.0)).probabilities(50)
    np.testing.assert_allclose(uniform, 1 / 50)  # ω = 0 is uniform replay


def test_circular_features_wrap_at_plus_minus_pi() -> None:
    spec = plants.spec("pendulum")
    flat = Approximator(RBFGrid.for_spec(spec), 3)
    circular = Approximator(RBFGrid.for_spec(spec, circular=True), 3)
    just_below, just_above = np.array([np.pi - 1e-9, 2.0]), np.array([-np.pi, 2.0])
    # the paper's grid puts ±π at opposite ends; the circular one makes them one angle
    assert flat.features(just_below) @ flat.features(just_above) < 1e-9  # no feature in common
    np.testing.assert_allclose(circular.features(just_below), circular.features(just_above), atol=1e-8)
    grid = circular.grid
    assert grid.spacing()[0] == pytest.approx(2 * np.pi / 11)  # 11 centres around the circle
    for x in (just_below, np.array([0.3, -7.0]), np.array([-3.0, 40.0])):
        np.testing.assert_allclose(circular.features(x), reference.features(grid, x), rtol=1e-12, atol=1e-15)


def test_circular_replay_equals_reference_and_uses_numba() -> None:
    spec = plants.spec("manipulator")
    grid = RBFGrid.for_spec(spec, circular=True)
    approx = Approximator(grid, spec.n_actions)
    assert grid.circular == (True, False, True, False)
    assert isinstance(kernel_for(grid.points, spec.n_actions, circular=True), NumbaReplay)
    d = random_samples("manipulator", 150)
    order = np.random.default_rng(1).integers(0, 150, 2000)
    th = to_layout(approx.zeros(), grid.points)
    NumbaReplay().replay_samples(th, order, bundle(d, approx))
    phi, phin = dense(approx, d)
    want = approx.zeros()
    reference.replay_samples(want, order, phi, phin, d["u"], d["un"], d["r"], d["terminal"], 0.1, 0.98, False)
    np.testing.assert_allclose(from_layout(th, grid.points), want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize(
    ("algorithm", "params"),
    [
        ("er-q-trajectories", {"order": "backward"}),
        ("er-sarsa-trajectories", {"order": "backward"}),
        ("er-q-samples", {"order": "prioritized", "priority_sweep": True}),
        ("er-sarsa-samples", {"order": "prioritized"}),
        ("er-q-samples", {"circular_features": True}),
    ],
)
def test_sessions_with_each_order_learn_and_resume_exactly(algorithm: str, params: dict[str, object]) -> None:
    cfg = resolve(algorithm, "pendulum", {"trajectories": 6, "T": 100, "eval_every": 3, **params})
    session = LearningSession(simulated("pendulum"), algorithm, cfg, seed=4)
    kept = []
    for _ in range(3):
        kept += [e.trajectory for e in session.step() if isinstance(e, TrajectoryCollected)]
    snap = session.snapshot()
    session.run()
    assert session.updates == sum(10 * 100 * l for l in range(1, 7))  # the N·l·T budget
    assert np.abs(session.theta).max() > 0.0
    resumed = LearningSession(simulated("pendulum"), algorithm, cfg, seed=4)
    resumed.restore(snap, kept)
    resumed.run()
    np.testing.assert_array_equal(resumed.theta, session.theta)
    assert resumed.curve == session.curve


def test_an_order_its_algorithm_cannot_replay_is_refused() -> None:
    with pytest.raises(ConfigError, match="replays trajectories") as backward:
        resolve("er-q-samples", "pendulum", {"order": "backward"})
    assert backward.value.field == "order"
    with pytest.raises(ConfigError, match="replays samples"):
        resolve("er-sarsa-trajectories", "pendulum", {"order": "prioritized"})
    with pytest.raises(ConfigError, match="order"):
        resolve("er-q-samples", "pendulum", {"order": "sideways"})
    with pytest.raises(ConfigError, match="priority_correction"):
        resolve("er-q-samples", "pendulum", {"order": "prioritized", "priority_correction": 1.5})


def memory_of(name: str, n: int) -> tuple[SampleMemory, Approximator]:
    spec = plants.spec(name)
    d = random_samples(name, n, seed=5)
    memory = SampleMemory(spec.state_dim, spec.action_dim)
    actions = np.asarray(spec.actions, float).reshape(spec.n_actions, -1)
    memory.add(
        Trajectory(
            l=0, first_k=0, x=d["x"], u=actions[d["u"]], u_index=d["u"], x_next=d["xn"], r=d["r"],
            u_next_index=d["un"], terminal=d["terminal"],
        )
    )  # fmt: skip
    return memory, Approximator(RBFGrid.for_spec(spec), spec.n_actions)


@pytest.mark.parametrize("order", ["uniform", "prioritized"])
def test_a_long_stage_draws_in_bounded_chunks(order: str) -> None:
    """Issue 26: 10⁵ × 10⁵ asked for its N·l·T indices at once. A stage of four chunks' updates now holds at
    most two chunks of draws at a time (the next is drawn before the last is freed) (numpy's allocations are traced), and learns all of them."""
    memory, approx = memory_of("pendulum", 500)
    cfg = resolve("er-q-samples", "pendulum", {"N": 4 * er.DRAW_CHUNK // 500 + 1, "order": order})
    assert isinstance(cfg, ERConfig)
    learner = ERLearner(cfg, approx, 0.98, sarsa=False, trajectories=False)
    small = resolve("er-q-samples", "pendulum", {"N": 1, "order": order})
    assert isinstance(small, ERConfig)
    ERLearner(small, approx, 0.98, sarsa=False, trajectories=False).end_trajectory(
        memory, np.random.default_rng(0)
    )
    tracemalloc.start()
    try:
        stats = learner.end_trajectory(memory, np.random.default_rng(1))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert stats["updates"] == cfg.N * 500 > 4 * er.DRAW_CHUNK
    assert peak < 2.5 * er.DRAW_CHUNK * 8, (
        f"{peak / 1e6:.1f} MB traced for a {stats['updates']:,}-update stage"
    )
    assert np.abs(learner.theta).max() > 0.0


def test_a_stage_within_one_chunk_draws_the_stream_of_one_call() -> None:
    """Runs stored before the chunking (every paper-sized stage) replay exactly as they did."""
    memory, approx = memory_of("pendulum", 300)
    cfg = resolve("er-q-samples", "pendulum", {"N": 7})
    assert isinstance(cfg, ERConfig)
    learner = ERLearner(cfg, approx, 0.98, sarsa=False, trajectories=False)
    learner.end_trajectory(memory, np.random.default_rng(9))
    grid = approx.grid
    th = to_layout(approx.zeros(), grid.points)
    data = ReplayData.of(memory, approx, alpha=cfg.alpha, gamma=0.98, sarsa=False)
    kernel_for(grid.points, th.shape[0], circular=False).replay_samples(
        th, np.random.default_rng(9).integers(0, 300, 2100), data
    )
    np.testing.assert_array_equal(learner.theta, from_layout(th, grid.points))


def test_mean_normalised_weights_keep_the_expected_step_at_alpha() -> None:
    """Schaul et al.'s weights (p_min / p)^β, normalised by the largest, shrink every step; dividing α by
    their mean under the draw keeps the expected step at α (issue 28: the handicap measured in beyond.md)."""
    from learners.replay import mean_weight

    p = np.random.default_rng(3).gamma(0.5, 1.0, 5000) + 1e-4
    draw = p / p.sum()
    for beta in (0.4, 1.0):
        weights = (p.min() / p) ** beta
        shrink = mean_weight(p, beta)
        assert 0.0 < shrink < 0.5  # the max-normalised step: a fraction of α
        assert float(np.sum(draw * 0.1 * weights / shrink)) == pytest.approx(0.1, rel=1e-12)
    assert mean_weight(p, 0.0) == 1.0


def test_the_importance_correction_is_annealed_from_its_start_to_its_end() -> None:
    approx = Approximator(RBFGrid.for_spec(plants.spec("pendulum")), 3)
    cfg = ERConfig(
        order="prioritized", priority_correction=0.4, priority_correction_end=1.0, priority_anneal=201
    )
    learner = ERLearner(cfg, approx, 0.98, sarsa=False, trajectories=False)
    assert [learner.correction(l) for l in (1, 101, 201, 400)] == pytest.approx([0.4, 0.7, 1.0, 1.0])
    fixed = ERLearner(
        ERConfig(order="prioritized", priority_correction_end=0.4),
        approx,
        0.98,
        sarsa=False,
        trajectories=False,
    )
    assert {fixed.correction(l) for l in (1, 50, 500)} == {0.4}
