"""The compiled replay kernels against the numpy reference and against eq. (9) by hand."""

from __future__ import annotations

import numpy as np
import pytest

import plants
from learners import reference
from learners.rbf import Approximator, RBFGrid
from learners.replay import NumbaReplay, ReplayData, from_layout, to_layout

NUMBA = NumbaReplay()


def bundle(
    d: dict[str, np.ndarray],
    approx: Approximator,
    *,
    sarsa: bool = False,
    starts: list[int] | None = None,
    lens: list[int] | None = None,
    alpha: float = 0.1,
    gamma: float = 0.98,
) -> ReplayData:
    """The samples of ``random_samples`` as one replay bundle (one trajectory unless told)."""
    n = d["r"].shape[0]
    return ReplayData(
        d["x"],
        d["xn"],
        d["u"],
        d["un"],
        d["r"],
        d["terminal"],
        np.array(starts if starts is not None else [0], np.int64),
        np.array(lens if lens is not None else [n], np.int64),
        alpha,
        gamma,
        sarsa,
        *approx.kernel_grid,
    )


def random_samples(name: str, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    spec = plants.spec(name)
    rng = np.random.default_rng(seed)
    x = rng.uniform(spec.state_low, spec.state_high, (n, spec.state_dim))
    xn = rng.uniform(spec.state_low, spec.state_high, (n, spec.state_dim))
    return {
        "x": x,
        "xn": xn,
        "u": rng.integers(0, spec.n_actions, n),
        "un": rng.integers(0, spec.n_actions, n),
        "r": rng.normal(-10, 5, n),
        "terminal": rng.random(n) < 0.1,
    }


def assert_equals_reference(
    got: np.ndarray, approx: Approximator, d: dict[str, np.ndarray], order: np.ndarray, sarsa: bool
) -> None:
    """θ after replaying ``order`` equals the plain numpy reference on dense features, to 1e-9."""
    grid = approx.grid
    phi = np.array([reference.features(grid, v) for v in d["x"]])
    phin = np.array([reference.features(grid, v) for v in d["xn"]])
    want = approx.zeros()
    reference.replay_samples(want, order, phi, phin, d["u"], d["un"], d["r"], d["terminal"], 0.1, 0.98, sarsa)
    assert np.abs(want).max() > 1.0
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_features_match_the_definition() -> None:
    grid = RBFGrid.for_spec(plants.spec("manipulator"))
    approx = Approximator(grid, 9)
    x = np.array([0.3, -1.0, 2.0, 4.0])
    np.testing.assert_allclose(approx.features(x), reference.features(grid, x), rtol=1e-12, atol=1e-15)
    assert approx.features(x).sum() == pytest.approx(1.0)


@pytest.mark.parametrize("name", ["pendulum", "manipulator"])
@pytest.mark.parametrize("sarsa", [False, True])
def test_sample_replay_equals_reference(name: str, sarsa: bool) -> None:
    spec = plants.spec(name)
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, spec.n_actions)
    d = random_samples(name, 200)
    order = np.random.default_rng(1).integers(0, 200, 3000)
    th = to_layout(approx.zeros(), grid.points)
    NUMBA.replay_samples(th, order, bundle(d, approx, sarsa=sarsa))
    got = from_layout(th, grid.points)
    assert_equals_reference(got, approx, d, order, sarsa)


def test_trajectory_replay_is_causal_order_of_chosen_trajectories() -> None:
    spec = plants.spec("pendulum")
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, 3)
    d = random_samples("pendulum", 90)
    d["terminal"][:] = False
    starts, lens = np.array([0, 30, 60]), np.array([30, 30, 30])
    traj_order = np.array([2, 0, 2, 1])
    data = bundle(d, approx, starts=list(starts), lens=list(lens))
    th = to_layout(approx.zeros(), grid.points)
    NUMBA.replay_trajectories(th, traj_order, data)
    order = np.concatenate([np.arange(starts[t], starts[t] + lens[t]) for t in traj_order])
    th2 = to_layout(approx.zeros(), grid.points)
    NUMBA.replay_samples(th2, order, data)
    np.testing.assert_array_equal(th, th2)


def test_one_update_equals_eq9_by_hand() -> None:
    spec = plants.spec("pendulum")
    grid = RBFGrid.for_spec(spec)
    approx = Approximator(grid, 3)
    rng = np.random.default_rng(5)
    theta = rng.normal(size=(3, 121))
    x, xn = np.array([0.4, -3.0]), np.array([0.5, -2.0])
    u, r, alpha, gamma = 2, -1.7, 0.1, 0.98
    phi, phin = reference.features(grid, x), reference.features(grid, xn)
    # θ ← θ + α [r + γ max_u' φ(x',u')ᵀθ − φ(x,u)ᵀθ] φ(x,u)
    delta = r + gamma * max(theta[a] @ phin for a in range(3)) - theta[u] @ phi
    expected = theta.copy()
    expected[u] += alpha * delta * phi
    th = to_layout(theta, grid.points)
    one = {"x": x[None], "xn": xn[None], "u": np.array([u]), "un": np.array([0]), "r": np.array([r])}
    NUMBA.replay_samples(
        th, np.array([0]), bundle({**one, "terminal": np.array([False])}, approx, alpha=alpha, gamma=gamma)
    )
    np.testing.assert_allclose(from_layout(th, grid.points), expected, rtol=1e-12, atol=1e-14)


def test_a_stage_in_chunks_equals_one_call(monkeypatch: pytest.MonkeyPatch) -> None:
    from learners import LearningSession, resolve, simulated
    from learners import er as er_module

    def run(chunk: int) -> tuple[np.ndarray, list[float]]:
        monkeypatch.setattr(er_module, "PROGRESS_CHUNK", chunk)
        seen: list[float] = []
        s = LearningSession(
            simulated("pendulum"),
            "er-q-trajectories",
            resolve("er-q-trajectories", "pendulum", {"trajectories": 4}),
            seed=2,
            progress=seen.append,
        )
        s.run()
        return s.theta.copy(), seen

    whole, none_seen = run(1 << 30)
    chunked, seen = run(1000)
    np.testing.assert_array_equal(whole, chunked)
    assert none_seen == [] and seen[-1] == 1.0 and len(seen) > 10
