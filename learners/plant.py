"""What the learner loop needs of a plant, and adapters for the simulators.

A remote rig (reached by the service) implements the same ``Plant`` protocol; the loop cannot tell.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

import plants
from plants import manipulator, pendulum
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
    """The noiseless pendulum or manipulator, stepped by its compiled kernel (≈20× cheaper than Gymnasium's
    per-step checks); same numbers as ``GymPlant`` without realism knobs."""

    _STEPPERS: ClassVar[dict[str, Any]] = {"pendulum": pendulum, "manipulator": manipulator}
    batched = True

    def __init__(self, name: str, **params: float) -> None:
        if name not in self._STEPPERS:
            raise ValueError(f"no compiled stepper for {name!r}; allowed: {list(self._STEPPERS)}")
        module = self._STEPPERS[name]
        self.spec = plants.spec(name)
        self._module = module
        self.params = module.params_with(plants.Realism(), **params)
        self._x = np.zeros(self.spec.state_dim)
        self._out = np.zeros(self.spec.state_dim)
        self._qw = self.spec.reward_state_weights
        self._rw = self.spec.reward_action_weights

    def reset(self, rng: np.random.Generator, state: FloatArray | None = None) -> FloatArray:
        if state is None:
            self._x = rng.uniform(self.spec.state_low, self.spec.state_high)
        else:
            self._x = np.asarray(state, dtype=np.float64).copy()
        return self._x.copy()

    def step(self, u: FloatArray) -> tuple[FloatArray, float, bool, dict[str, Any]]:
        x = self._x
        reward = -float(x @ (self._qw * x) + u @ (self._rw * u))
        if self.spec.action_dim == 1:
            self._module.step(x, float(u[0]), self.params, self._out)
        else:
            self._module.step(x, u, self.params, self._out)
        self._x = self._out.copy()
        return self._x.copy(), reward, False, {}

    def step_batch(self, X: FloatArray, U: FloatArray) -> FloatArray:
        kernel = self._module.step_batch_kernel
        return kernel(np.ascontiguousarray(X), np.ascontiguousarray(U.reshape(X.shape[0], -1)), self.params)


def simulated(name: str, realism: plants.Realism | None = None) -> Plant:
    """The fastest exact simulator for a plant: compiled where there are no realism knobs."""
    if realism is None and name in CompiledPlant._STEPPERS:
        return CompiledPlant(name)
    return GymPlant(plants.make(name, realism=realism))
