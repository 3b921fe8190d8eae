"""Physics of the two-link manipulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

import plants
from plants import manipulator


def test_mass_matrix_is_symmetric_positive_definite() -> None:
    p = manipulator.params_with(plants.Realism())
    for theta2 in np.linspace(-math.pi, math.pi, 361):
        m11, m12, m22 = manipulator.mass_matrix(theta2, p)
        M = np.array([[m11, m12], [m12, m22]])
        np.testing.assert_array_equal(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_origin_is_an_equilibrium() -> None:
    env = plants.make("manipulator")
    obs, _ = env.reset(options={"state": [0.0, 0.0, 0.0, 0.0]})
    for _ in range(100):
        obs, reward, *_ = env.step([0.0, 0.0])
    assert np.all(obs == 0.0) and reward == 0.0


def test_wrapping_and_saturation() -> None:
    env = plants.make("manipulator")
    env.reset(options={"state": [math.pi - 0.01, 2 * math.pi, -math.pi, -2 * math.pi]})
    obs, *_ = env.step([1.5, -1.0])
    assert -math.pi <= obs[0] < math.pi and -math.pi <= obs[2] < math.pi
    assert abs(obs[1]) <= 2 * math.pi and abs(obs[3]) <= 2 * math.pi


def test_rk4_substeps_converge() -> None:
    p = manipulator.params_with(plants.Realism())
    x0 = np.array([0.5, 1.0, -0.7, 2.0])

    def integrate(h: float) -> np.ndarray:
        x = x0.copy()
        out = np.empty(4)
        for _ in range(round(0.4 / h)):
            manipulator.rk4(x, 1.5, -1.0, p, h, out)
            x[:] = out
        return x

    ref = integrate(0.4 / 4096)
    e1 = np.abs(integrate(0.02) - ref).max()
    e2 = np.abs(integrate(0.01) - ref).max()
    assert 12.0 < e1 / e2 < 20.0


def test_batch_equals_single_steps() -> None:
    env = plants.make("manipulator")
    rng = np.random.default_rng(1)
    X = rng.uniform(env.spec_.state_low, env.spec_.state_high, (30, 4))
    U = env.spec_.actions[rng.integers(0, 9, 30)]
    batch = env.step_batch(X, U)
    for x, u, xb in zip(X, U, batch, strict=True):
        env.reset(options={"state": x})
        obs, *_ = env.step(u)
        np.testing.assert_array_equal(obs, xb)


def test_reward() -> None:
    env = plants.make("manipulator")
    env.reset(options={"state": [1.0, 2.0, -1.0, 0.0]})
    _, reward, *_ = env.step([0.0, 0.0])
    assert reward == pytest.approx(-(1.0 + 0.05 * 4 + 1.0))
