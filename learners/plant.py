"""What the learner loop needs of a plant, and adapters for the simulators.

A remote rig (reached by the service) implements the same ``Plant`` protocol; the loop cannot tell.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

import plants
from plants._env import PlantEnv
from plants.spec import PlantSpec

FloatArray = NDArray[np.float64]


class Plant(Protocol):
    """A plant the loop can run trials on. Simulators and rigs subclass it to inherit the optional hooks'
    defaults (no batched stepping, nothing to report at a trial's end)."""

    spec: PlantSpec
    batched: ClassVar[bool] = False
    """Whether ``step_batch`` advances many states at once (noiseless simulators): evaluations then roll
    every start state out together."""

    def reset(self, rng: np.random.Generator, state: FloatArray | None = None) -> FloatArray:
        """Start a trial (from ``state`` if given) and return the first observation."""
        ...

    def step(self, u: FloatArray) -> tuple[FloatArray, float, bool, dict[str, Any]]:
        """Apply u for one sample: (next observation, reward, terminated, info).

        A real plant may add ``info["applied"]``, the action it really applied (the sample stores that),
        and ``info["fault"]``, why it could not carry on the trial (the trial ends and is not learned from).
        """
        ...

    def step_batch(self, X: FloatArray, U: FloatArray) -> FloatArray:
        """x_{k+1} for every row of X under the matching row of U (only where ``batched``)."""
        raise TypeError(f"{type(self).__name__} steps one trial at a time")

    def finish_trial(self) -> dict[str, Any] | None:
        """Called after every trial (learning or evaluation): a real-time plant goes safe and returns the
        trial's timing (latency, jitter, missed deadlines); a simulator has nothing to say."""
        return None


class GymPlant(Plant):
    """Any ``PlantEnv``, stepped through the Gymnasium API."""

    def __init__(self, env: PlantEnv) -> None:
        self.env = env
        self.spec = env.spec_

    def reset(self, rng: np.random.Generator, state: FloatArray | None = None) -> FloatArray:
        seed = int(rng.integers(2**31))
        obs, _ = self.env.reset(seed=seed, options=None if state is None else {"state": state})
        return obs

    def step(self, u: FloatArray) -> tuple[FloatArray, float, bool, dict[str, Any]]:
        obs, reward, terminated, _truncated, info = self.env.step(u)
        return obs, reward, terminated, info


class CompiledPlant(Plant):
    """A noiseless plant whose observation is its state (the pendulum, the manipulator), stepped by its
    compiled model (``PlantEnv.exact_step``) without Gymnasium's per-step checks (4.7 against 17.5 µs a
    pendulum step on the lab's machine), with the same numbers as ``GymPlant`` without realism knobs
    (tests/learners/test_compiled_plant.py checks it step for step)."""

    batched = True

    def __init__(self, name: str, **params: float) -> None:
        env = plants.make(name, **params)
        if not getattr(env, "steps_exactly", False):
            exact = [n for n in plants.names() if getattr(plants.make(n), "steps_exactly", False)]
            raise ValueError(f"no compiled stepper for {name!r}; allowed: {exact}")
        self.env = env
        self.spec = env.spec_
        self._x = np.zeros(self.spec.state_dim)
        self._obs = np.zeros(self.spec.state_dim)

    def reset(self, rng: np.random.Generator, state: FloatArray | None = None) -> FloatArray:
        if state is None:
            self._x = rng.uniform(self.spec.state_low, self.spec.state_high)
        else:
            self._x = np.asarray(state, dtype=np.float64).copy()
        # as the env: the model runs on the state, the learner sees it wrapped and bounded
        self._obs = self.env.wrap_and_bound(self._x)
        return self._obs.copy()

    def step(self, u: FloatArray) -> tuple[FloatArray, float, bool, dict[str, Any]]:
        reward = float(self.spec.reward(self._obs, u))
        self._x = self.env.exact_step(self._x, u)
        self._obs = self.env.wrap_and_bound(self._x)
        return self._obs.copy(), reward, False, {}

    def step_batch(self, X: FloatArray, U: FloatArray) -> FloatArray:
        return self.env.step_batch(X, U)


def simulated(name: str, realism: plants.Realism | None = None) -> Plant:
    """The fastest exact simulator for a plant: compiled where there are no realism knobs."""
    env = plants.make(name, realism=realism)
    if realism is None and getattr(env, "steps_exactly", False):
        return CompiledPlant(name)
    return GymPlant(env)
