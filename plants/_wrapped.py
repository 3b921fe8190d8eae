"""A Gymnasium environment the lab did not write, run as a lab plant: the discrete action set mapped to the
env's actions, observations checked finite and kept inside the declared bounds, the reward taken from the
env or from the lab's quadratic form, and evaluation starts reached by the env's own seeds or a state setter.

``WrappedEnv`` has the face the rest of the lab uses of a ``PlantEnv``: ``spec_``, ``reset(seed=,
options={"state": x})`` (x one of the spec's evaluation starts, or any state where the env has a setter),
``step(u)`` and ``wrap_and_bound``. What the env does wrong at run time (a NaN, an exception) ends the
trial as a *fault* (``info["fault"]``): it is not learned from, and nothing non-finite leaves this file.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from plants._env import Realism, check_vector, requested_state
from plants._kernels import wrap_and_bound
from plants.spec import FloatArray, PlantSpec


@dataclass(frozen=True)
class Starts:
    """How the evaluation starts are reached: by seed (``reset(seed=s)``) or by a setter (an attribute of
    the unwrapped env set to the state, the observation then read back)."""

    seeds: tuple[int, ...] | None
    states: FloatArray | None
    setter: str | None

    @property
    def settable(self) -> bool:
        return self.setter is not None


def env_action(space: gym.Space[Any], u: FloatArray) -> Any:
    """The env's action for the lab's action vector u: an index for ``Discrete``, an array of the space's
    dtype and shape for ``Box``."""
    if isinstance(space, gym.spaces.Discrete):
        index = int(np.clip(np.rint(u[0]), 0, int(space.n) - 1))
        return np.int64(int(space.start) + index)
    assert isinstance(space, gym.spaces.Box)
    return np.clip(u, space.low.reshape(-1), space.high.reshape(-1)).astype(space.dtype).reshape(space.shape)


def observe(obs: Any, state_dim: int) -> FloatArray | None:
    """The observation as a flat float64 vector, or None where it is not ``state_dim`` finite numbers."""
    try:
        x = np.asarray(obs, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    if x.size != state_dim or not np.all(np.isfinite(x)):
        return None
    return x


class WrappedEnv(gym.Env[FloatArray, FloatArray]):
    """A wrapped environment with the lab's reset and step (see the module docstring)."""

    steps_exactly = False
    metadata = {"render_modes": []}  # noqa: RUF012 (Gymnasium declares it an instance attribute)
    spec_: PlantSpec

    def __init__(
        self,
        *,
        spec: PlantSpec,
        make_inner: Callable[[], gym.Env[Any, Any]],
        starts: Starts,
        realism: Realism | None = None,
        render_mode: str | None = None,
        **params: float,
    ) -> None:
        if realism is not None and realism != Realism():
            raise ValueError(
                f"{spec.name}: the realism knobs apply to the lab's own plants, not a wrapped env"
            )
        if params:
            raise ValueError(f"{spec.name} takes its parameters from its plant file, got {sorted(params)}")
        self.spec_ = spec
        self.inner = make_inner()
        self.starts = starts
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(spec.state_low, spec.state_high, dtype=np.float64)
        self.action_space = gym.spaces.Box(spec.action_low, spec.action_high, dtype=np.float64)
        self._wraps = np.array(spec.wraps, dtype=np.bool_)
        self._obs = np.zeros(spec.state_dim)
        self._fault: str | None = None
        self._k = 0

    def wrap_and_bound(self, obs: FloatArray) -> FloatArray:
        spec = self.spec_
        return wrap_and_bound(np.asarray(obs, dtype=np.float64), spec.state_low, spec.state_high, self._wraps)

    def _start_index(self, state: FloatArray) -> int:
        hits = np.flatnonzero(np.all(np.abs(self.spec_.x0_eval - state) <= 1e-12, axis=1))
        if hits.size == 0:
            raise ValueError(
                f"{self.spec_.name} cannot be placed in an arbitrary state: its starts are "
                "its evaluation starts (reset by seed), one of spec.x0_eval"
            )
        return int(hits[0])

    def _place(self, state: FloatArray, seed: int | None) -> Any:
        """Reset, then put the env in ``state``: one of the evaluation starts, or any state with a setter."""
        starts = self.starts
        if starts.seeds is not None:
            obs, _ = self.inner.reset(seed=starts.seeds[self._start_index(state)])
            return obs
        assert starts.setter is not None and starts.states is not None
        target = state
        hits = np.flatnonzero(np.all(np.abs(self.spec_.x0_eval - state) <= 1e-12, axis=1))
        if hits.size:
            target = starts.states[int(hits[0])]  # the declared state behind this observation
        self.inner.reset(seed=seed)
        return set_state(self.inner, starts.setter, target)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        super().reset(seed=seed)
        state = requested_state(options, self.spec_.state_dim)
        self._fault, self._k = None, 0
        try:
            if state is not None:
                raw = self._place(state, seed)
            else:
                raw, _ = self.inner.reset(seed=seed)
        except ValueError:
            raise
        except Exception as exc:  # the env's own failure: this trial is a fault, the session goes on
            self._fault = f"{self.spec_.name}: reset raised {type(exc).__name__}: {exc}"
            return self._obs.copy(), {"k": 0}
        x = observe(raw, self.spec_.state_dim)
        if x is None:
            self._fault = f"{self.spec_.name}: reset gave a non-finite or misshapen observation"
            return self._obs.copy(), {"k": 0}
        self._obs = self.wrap_and_bound(x)
        return self._obs.copy(), {"k": 0}

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        spec = self.spec_
        u = np.clip(check_vector("action", action, spec.action_dim), spec.action_low, spec.action_high)
        if self._fault is not None:
            return self._obs.copy(), 0.0, False, False, {"fault": self._fault, "k": self._k}
        step = self._k + 1
        try:
            raw, env_reward, terminated, _truncated, _info = self.inner.step(
                env_action(self.inner.action_space, u)
            )
        except Exception as exc:
            self._fault = f"{spec.name}: step {step} raised {type(exc).__name__}: {exc}"
            return self._obs.copy(), 0.0, False, False, {"fault": self._fault, "k": self._k}
        x = observe(raw, spec.state_dim)
        reward = (
            float(spec.reward(self._obs, u)) if spec.reward_source == "quadratic" else _as_float(env_reward)
        )
        if x is None or reward is None:
            what = "observation" if x is None else "reward"
            self._fault = f"{spec.name}: a non-finite {what} at step {step}"
            return self._obs.copy(), 0.0, False, False, {"fault": self._fault, "k": self._k}
        self._k = step
        self._obs = self.wrap_and_bound(x)
        return self._obs.copy(), reward, bool(terminated), False, {"applied_action": u, "k": step}


def _as_float(value: Any) -> float | None:
    try:
        r = float(value)
    except (TypeError, ValueError):
        return None
    return r if np.isfinite(r) else None


def set_state(env: gym.Env[Any, Any], setter: str, state: FloatArray) -> Any:
    """Put ``env`` in ``state`` through its setter and return the observation there: the unwrapped env's
    attribute ``setter`` (or method, called with the state), its observation read with ``_get_obs`` where it
    has one, else the state itself."""
    inner = env.unwrapped
    target = getattr(inner, setter, None)
    if callable(target):
        out = target(np.array(state, dtype=np.float64))
        if out is not None:
            return out
    else:
        setattr(inner, setter, np.array(state, dtype=np.float64))
    get_obs = getattr(inner, "_get_obs", None)
    return get_obs() if callable(get_obs) else np.array(state, dtype=np.float64)
