"""``CompiledPlant`` is the Gymnasium env without its checks: the same states and rewards, step for step."""

from __future__ import annotations

import numpy as np
import pytest

import plants
from learners import CompiledPlant, GymPlant, simulated


@pytest.mark.parametrize("name", ["pendulum", "manipulator"])
def test_compiled_plant_equals_the_gymnasium_env_step_for_step(name: str) -> None:
    spec = plants.spec(name)
    gym_plant, compiled = GymPlant(plants.make(name)), CompiledPlant(name)
    rng = np.random.default_rng(3)
    for start in spec.x0_eval[:: max(1, len(spec.x0_eval) // 5)]:
        x_gym = gym_plant.reset(np.random.default_rng(0), start)
        x_fast = compiled.reset(np.random.default_rng(0), start)
        np.testing.assert_array_equal(x_gym, x_fast)
        for _ in range(spec.trial_steps):
            u = spec.actions[rng.integers(spec.n_actions)]
            x_gym, r_gym, term_gym, _ = gym_plant.step(u)
            x_fast, r_fast, term_fast, _ = compiled.step(u)
            np.testing.assert_array_equal(x_fast, x_gym)
            assert r_fast == r_gym and term_fast == term_gym
    # and many states at once equal the single steps
    X = rng.uniform(spec.state_low, spec.state_high, (50, spec.state_dim))
    U = spec.actions[rng.integers(spec.n_actions, size=50)]
    single = np.array([compiled.env.exact_step(x, u) for x, u in zip(X, U, strict=True)])
    np.testing.assert_array_equal(compiled.step_batch(X, U), single)
    assert spec.reward(X, U) == pytest.approx([spec.reward(x, u) for x, u in zip(X, U, strict=True)])


def test_only_plants_whose_observation_is_their_state_compile() -> None:
    with pytest.raises(ValueError, match="no compiled stepper for 'goalkeeper'"):
        CompiledPlant("goalkeeper")
    assert isinstance(simulated("goalkeeper"), GymPlant)
    assert isinstance(simulated("pendulum"), CompiledPlant)
    assert isinstance(simulated("pendulum", plants.Realism(sensor_noise=0.01)), GymPlant)
