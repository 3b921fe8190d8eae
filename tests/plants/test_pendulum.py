"""Physics of the DC-motor pendulum: energy, RK4 order, equilibria, wrapping, saturation, realism."""

from __future__ import annotations

import math

import numpy as np
import pytest

import plants
from plants import pendulum
from plants._env import Realism


def conservative_params() -> np.ndarray:
    # frictionless, undamped (b = 0), unactuated and no back-EMF (K = 0)
    return pendulum.params_with(Realism(), b=0.0, K=0.0)


def test_energy_is_conserved_without_damping_or_input() -> None:
    p = conservative_params()
    theta, omega = 1.0, 0.0
    e0 = pendulum.energy(np.array([theta, omega]), p)
    h = pendulum.SAMPLE_TIME
    worst = 0.0
    for _ in range(int(2.0 / h)):
        theta, omega = pendulum.rk4(theta, omega, 0.0, p, h)
        worst = max(worst, abs(pendulum.energy(np.array([theta, omega]), p) - e0) / abs(e0))
    assert worst < 1e-6


def test_rk4_error_falls_sixteenfold_when_the_step_halves() -> None:
    p = pendulum.params_with(Realism())
    x0, u, horizon = (2.5, 3.0), 3.0, 0.2

    def integrate(h: float) -> float:
        theta, omega = x0
        for _ in range(round(horizon / h)):
            theta, omega = pendulum.rk4(theta, omega, u, p, h)
        return theta

    reference = integrate(horizon / 4096)
    e1 = abs(integrate(0.01) - reference)
    e2 = abs(integrate(0.005) - reference)
    assert 13.0 < e1 / e2 < 19.0


@pytest.mark.parametrize("state", [[0.0, 0.0], [-math.pi, 0.0]])
def test_equilibria_stay_put(state: list[float]) -> None:
    env = plants.make("pendulum")
    obs, _ = env.reset(options={"state": state})
    for _ in range(200):
        obs, *_ = env.step([0.0])
    assert abs(math.remainder(obs[0] - state[0], 2 * math.pi)) < 1e-9
    assert abs(obs[1]) < 1e-9


def test_angle_wraps_to_half_open_interval() -> None:
    env = plants.make("pendulum")
    obs, _ = env.reset(options={"state": [math.pi - 1e-3, 10.0]})
    obs, *_ = env.step([0.0])
    assert -math.pi <= obs[0] < math.pi
    assert obs[0] < 0  # went over the top and came back at −π
    assert pendulum.wrap_angle(math.pi) == -math.pi


def test_velocity_saturates() -> None:
    env = plants.make("pendulum")
    env.reset(options={"state": [0.5, 15 * math.pi]})
    _, _, _, _, info = env.step([3.0])
    assert info["full_state"][1] == pytest.approx(15 * math.pi)
    assert info["velocity_limit"] is True


def test_reward_uses_current_state_and_action() -> None:
    env = plants.make("pendulum")
    env.reset(options={"state": [1.0, 2.0]})
    _, reward, *_ = env.step([3.0])
    assert reward == pytest.approx(-5 * 1.0 - 0.1 * 4.0 - 9.0)


def test_out_of_bounds_action_is_clipped_and_reported() -> None:
    env = plants.make("pendulum")
    env.reset(seed=0, options={"state": [0.3, 0.0]})
    _, _, _, _, info = env.step([7.0])
    assert info["action_clipped"] is True
    assert info["applied_action"].tolist() == [3.0]
    reference = plants.make("pendulum")
    reference.reset(options={"state": [0.3, 0.0]})
    _, _, _, _, ref_info = reference.step([3.0])
    np.testing.assert_array_equal(info["full_state"], ref_info["full_state"])


def test_batch_equals_single_steps() -> None:
    env = plants.make("pendulum")
    rng = np.random.default_rng(0)
    X = rng.uniform(env.spec_.state_low, env.spec_.state_high, (50, 2))
    U = rng.choice([-3.0, 0.0, 3.0], (50, 1))
    batch = env.step_batch(X, U)
    for x, u, xb in zip(X, U, batch, strict=True):
        env.reset(options={"state": x})
        obs, *_ = env.step(u)
        np.testing.assert_array_equal(obs, xb)


def test_stiction_holds_the_pendulum_against_a_small_voltage() -> None:
    sticky = plants.make("pendulum", realism=Realism(coulomb_friction=0.002, stiction=0.004))
    sticky.reset(options={"state": [-math.pi, 0.0]})
    for _ in range(20):
        obs, *_ = sticky.step([0.5])  # K·0.5/R = 0.0028 Nm < stiction
    assert abs(obs[1]) < 1e-9
    free = plants.make("pendulum")
    free.reset(options={"state": [-math.pi, 0.0]})
    for _ in range(20):
        obs, *_ = free.step([0.5])
    assert abs(obs[1]) > 0.1


def test_delay_and_noise() -> None:
    env = plants.make("pendulum", realism=Realism(delay=2))
    env.reset(options={"state": [-math.pi, 0.0]})
    obs1, *_ = env.step([3.0])
    obs2, *_ = env.step([3.0])
    assert (
        abs(obs1[1]) < 1e-12 and abs(obs2[1]) < 1e-12
    )  # the first two samples act with the zero already in the pipe
    obs3, *_ = env.step([3.0])
    assert abs(obs3[1]) > 0.01
    noisy = plants.make("pendulum", realism=Realism(sensor_noise=(0.01, 0.1)))
    observed = [noisy.reset(seed=s, options={"state": [0.0, 0.0]})[0] for s in range(200)]
    std = np.std(observed, axis=0)
    assert 0.007 < std[0] < 0.013 and 0.07 < std[1] < 0.13
