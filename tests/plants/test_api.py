"""The Gymnasium face of all three plants: check_env, determinism, registration, bad input."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import plants

NAMES = ["pendulum", "manipulator", "goalkeeper"]


@pytest.mark.parametrize("name", NAMES)
def test_check_env(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test ...
        # ... except this advice: physical units are the point, the action box is in V or Nm, not [-1, 1]
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        check_env(plants.make(name), skip_render_check=True)


@pytest.mark.parametrize("name", NAMES)
def test_registered_ids(name: str) -> None:
    env = gym.make(f"erlab/{name.capitalize()}-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (plants.spec(name).state_dim,)
    env.close()


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_for_a_seed(name: str) -> None:
    def rollout() -> np.ndarray:
        env = plants.make(name)
        obs, _ = env.reset(seed=42)
        out = [obs]
        for i in range(20):
            action = env.spec_.actions[i % env.spec_.n_actions]
            obs, *_ = env.step(action)
            out.append(obs)
        return np.array(out)

    np.testing.assert_array_equal(rollout(), rollout())


@pytest.mark.parametrize("name", NAMES)
def test_bad_input_raises_value_error(name: str) -> None:
    env = plants.make(name)
    env.reset(seed=0)
    dim = env.spec_.action_dim
    with pytest.raises(ValueError, match="NaN"):
        env.step([math.nan] * dim)
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step([math.inf] * dim)
    with pytest.raises(ValueError, match=f"expected {dim} values"):
        env.step([0.0] * (dim + 1))
    sdim = env.spec_.state_dim
    with pytest.raises(ValueError, match="NaN"):
        env.reset(options={"state": [math.nan] * sdim})
    with pytest.raises(ValueError, match=f"expected {sdim} values"):
        env.reset(options={"state": [0.0] * (sdim + 1)})
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"nonsense": 1})


def test_unknown_plant_names_the_allowed_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown plant 'cartpole'; allowed: \['pendulum'"):
        plants.make("cartpole")


def test_action_sets_are_checked_against_bounds() -> None:
    spec = plants.spec("pendulum")
    assert spec.validate_actions(np.array([-3.0, 0.0, 3.0])).shape == (3, 1)
    with pytest.raises(ValueError, match="outside the bounds"):
        spec.validate_actions(np.array([[-4.0], [4.0]]))


def test_specs_carry_the_paper_numbers() -> None:
    pend = plants.spec("pendulum")
    assert (pend.ts, pend.gamma, pend.trial_steps, pend.rbf_points) == (0.005, 0.98, 300, (11, 11))
    assert pend.x0_eval.shape == (36, 2) and pend.x0_eval_real is not None
    manip = plants.spec("manipulator")
    assert manip.n_actions == 9 and manip.x0_eval.shape == (49, 4) and manip.rbf_points == (5, 5, 5, 5)
    keeper = plants.spec("goalkeeper")
    assert (keeper.ts, keeper.gamma, keeper.rbf_points) == (0.04, 0.8, (4, 4))
