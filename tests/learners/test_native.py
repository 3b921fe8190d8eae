"""The C replay kernels (learners.native): equal to the numpy reference and to the numba kernels, built
into the configured cache, and absent — with the numba fallback — when no compiler works."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import plants
from learners import LearningSession, native, resolve, simulated
from learners.rbf import Approximator, RBFGrid
from learners.replay import from_layout, to_layout
from tests.learners.test_kernels import NUMBA, assert_equals_reference, bundle, random_samples


@pytest.fixture(autouse=True)
def fresh_kernels(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    cache = tmp_path / "kernels"
    monkeypatch.setenv("ERLAB_KERNEL_CACHE", str(cache))
    native.kernel_for.cache_clear()
    yield cache
    native.kernel_for.cache_clear()


@pytest.mark.parametrize("name", ["pendulum", "manipulator", "goalkeeper"])
@pytest.mark.parametrize("sarsa", [False, True])
def test_native_sample_replay_equals_reference(name: str, sarsa: bool, fresh_kernels: Path) -> None:
    spec = plants.spec(name)
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, spec.n_actions)
    kernel = native.kernel_for(grid.points, spec.n_actions)
    assert kernel is not None, "gcc is part of the lab's machine"
    assert list(fresh_kernels.glob("replay-*.so")), "the library lands in the configured cache"
    d = random_samples(name, 200)
    order = np.random.default_rng(1).integers(0, 200, 3000)
    th = to_layout(approx.zeros(), grid.points)
    mean_td = kernel.replay_samples(th, order, bundle(d, approx, sarsa=sarsa))
    got = from_layout(th, grid.points)
    assert_equals_reference(got, approx, d, order, sarsa)
    padded = to_layout(approx.zeros(), grid.points)
    numba_td = NUMBA.replay_samples(padded, order, bundle(d, approx, sarsa=sarsa))
    assert mean_td == pytest.approx(numba_td, rel=1e-9)


def test_native_trajectory_replay_equals_numba() -> None:
    spec = plants.spec("pendulum")
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, 3)
    kernel = native.kernel_for(grid.points, 3)
    assert kernel is not None
    d = random_samples("pendulum", 90)
    data = bundle(d, approx, starts=[0, 30, 60], lens=[30, 30, 30])
    traj_order = np.array([2, 0, 2, 1, 1])
    th = to_layout(approx.zeros(), grid.points)
    kernel.replay_trajectories(th, traj_order, data)
    got = from_layout(th, grid.points)
    padded = to_layout(approx.zeros(), grid.points)
    NUMBA.replay_trajectories(padded, traj_order, data)
    want = from_layout(padded, grid.points)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_native_kernel_refuses_another_shape() -> None:
    spec = plants.spec("pendulum")
    kernel = native.kernel_for((11, 11), 3)
    assert kernel is not None
    approx = Approximator(RBFGrid.for_spec(spec, (5, 5)), 3)
    d = random_samples("pendulum", 10)
    with pytest.raises(ValueError, match="shape"):
        kernel.replay_samples(approx.zeros(), np.array([0]), bundle(d, approx))
    assert to_layout(np.ones((3, 121)), (11, 11)).shape == (3, 11, 12)  # 11 padded to 12
    assert to_layout(np.ones((3, 25)), (5, 5)).shape == (3, 5, 5)  # 5 stays 5 (8 would be 60% more work)
    np.testing.assert_array_equal(
        from_layout(to_layout(np.arange(363.0).reshape(3, 121), (11, 11)), (11, 11)),
        np.arange(363.0).reshape(3, 121),
    )
    with pytest.raises(ValueError, match="grid counts"):
        kernel.replay_samples(
            to_layout(Approximator(RBFGrid.for_spec(spec), 3).zeros(), (11, 11)),
            np.array([0]),
            bundle(d, approx),
        )


def test_no_compiler_falls_back_to_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", "/bin/false")
    assert native.kernel_for((7, 7), 3) is None
    native.kernel_for.cache_clear()
    monkeypatch.delenv("CC")
    monkeypatch.setenv("ERLAB_NATIVE", "0")
    assert native.kernel_for((7, 7), 3) is None


def test_a_session_learns_the_same_with_either_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    def theta_after(flag: str) -> np.ndarray:
        monkeypatch.setenv("ERLAB_NATIVE", flag)
        native.kernel_for.cache_clear()
        cfg = resolve("er-q-samples", "pendulum", {"trajectories": 4, "T": 100})
        session = LearningSession(simulated("pendulum"), "er-q-samples", cfg, seed=3)
        session.run()
        return session.theta

    fast, slow = theta_after("1"), theta_after("0")
    assert np.abs(slow).max() > 0.1
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9 * np.abs(slow).max())


@pytest.mark.parametrize("cached", [True, False])
@pytest.mark.parametrize("sarsa", [False, True])
def test_chained_trajectories_reuse_features_exactly(
    cached: bool, sarsa: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # stored as collected: x'_s is x_{s+1} inside a trajectory, so features are reused (or cached)
    if not cached:
        monkeypatch.setattr(native, "CACHE_BYTES", 0)
    spec = plants.spec("pendulum")
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, 3)
    kernel = native.kernel_for(grid.points, 3)
    assert kernel is not None
    d = random_samples("pendulum", 120, seed=4)
    d["terminal"][:] = False
    d["terminal"][59] = True  # one trajectory ends in a terminal sample
    chained = np.arange(120) % 40 != 39
    d["xn"][chained] = d["x"][1:][chained[:-1]]
    data = bundle(d, approx, sarsa=sarsa, starts=[0, 40, 80], lens=[40, 40, 40])
    traj_order = np.array([1, 0, 2, 1, 2])
    order = np.random.default_rng(2).integers(0, 120, 2000)
    th_t, th_s = to_layout(approx.zeros(), grid.points), to_layout(approx.zeros(), grid.points)
    kernel.replay_trajectories(th_t, traj_order, data)
    kernel.replay_samples(th_s, order, data)
    want_t = to_layout(approx.zeros(), grid.points)
    want_s = to_layout(approx.zeros(), grid.points)
    NUMBA.replay_trajectories(want_t, traj_order, data)
    NUMBA.replay_samples(want_s, order, data)
    for got, want in ((th_t, want_t), (th_s, want_s)):
        expected = from_layout(want, grid.points)
        assert np.abs(expected).max() > 1.0
        np.testing.assert_allclose(
            from_layout(got, grid.points), expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max()
        )


def test_a_kernel_built_for_another_cpu_is_not_reused(
    fresh_kernels: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The kernels are compiled with -march=native: the cache key holds the CPU's model and flags and the
    compiler's version, so a cache shared with another machine rebuilds instead of loading its kernel."""
    points, n_actions = (5, 5), 3
    here = native._build(points, n_actions)
    assert native._build(points, n_actions) == here  # the same machine: the cached kernel
    real = native.machine_key
    monkeypatch.setattr(
        native, "machine_key", lambda compiler: real(compiler).replace("avx2", "no-avx2") + "\nother CPU"
    )
    there = native._build(points, n_actions)
    assert there != here and there.is_file() and here.is_file()
    assert sorted(p.name for p in fresh_kernels.glob("replay-*.so")) == sorted([here.name, there.name])
    key = real("cc")
    assert "\n" in key and key.split("\n")[2]  # the CPU flags are part of it
