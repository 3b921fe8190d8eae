"""The Gymnasium base class the three plants share: validation, clipping, delay, sensor noise, reward,
physical parameters, and the exact (noiseless) stepping that evaluations and the compiled simulator use."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from plants._kernels import as_params, wrap_and_bound
from plants.spec import FloatArray, PlantSpec


@dataclass(frozen=True, kw_only=True)
class Realism:
    """Imperfections of a real rig, all off by default (the paper's simulations have none)."""

    sensor_noise: float | tuple[float, ...] = 0.0
    """Standard deviation of Gaussian noise added to each observed dimension (observation units)."""
    coulomb_friction: float = 0.0
    """Coulomb friction torque at the actuated joint(s), Nm."""
    stiction: float = 0.0
    """Static friction torque near zero velocity, Nm (≥ coulomb_friction to be physical)."""
    delay: int = 0
    """Actuation delay in whole samples: the action sent at k acts at k + delay."""
    mismatch: float = 0.0
    """Relative spread of a random mismatch drawn once per plant for each physical parameter."""

    def __post_init__(self) -> None:
        noise = np.atleast_1d(np.asarray(self.sensor_noise, dtype=np.float64))
        if not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError("sensor_noise must be finite and ≥ 0")
        for name in ("coulomb_friction", "stiction", "mismatch"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and ≥ 0, got {value}")
        if self.delay < 0 or self.delay != int(self.delay):
            raise ValueError(f"delay must be a whole number of samples ≥ 0, got {self.delay}")
        if self.mismatch >= 1:
            raise ValueError(f"mismatch must be < 1 (a relative spread), got {self.mismatch}")


@dataclass(frozen=True)
class Parameters:
    """A plant's physical parameters: their defaults, their order in the vector the compiled step functions
    take, and which of them the ``mismatch`` knob perturbs."""

    plant: str
    defaults: Mapping[str, float]
    order: tuple[str, ...]
    physical: tuple[str, ...]
    """The parameters a real rig could differ in (not g, not the friction knobs, not the limits)."""

    def vector(
        self, realism: Realism, rng: np.random.Generator | None = None, **overrides: float
    ) -> np.ndarray:
        """The parameter vector for the given realism knobs and explicit overrides."""
        values = dict(self.defaults)
        values["coulomb"] = realism.coulomb_friction
        values["stiction"] = max(realism.stiction, realism.coulomb_friction)
        if realism.mismatch > 0:
            rng = rng if rng is not None else np.random.default_rng(0)
            for name in self.physical:
                values[name] *= 1.0 + realism.mismatch * float(rng.uniform(-1.0, 1.0))
        for name, value in overrides.items():
            if name not in values:
                raise ValueError(f"unknown {self.plant} parameter {name!r}; allowed: {sorted(values)}")
            values[name] = float(value)
        return as_params(values, self.order)


def check_vector(name: str, value: Any, size: int) -> FloatArray:
    """A finite float64 vector of the given size, or ValueError naming what is wrong."""
    try:
        vec = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {size} numbers, got {value!r}") from None
    if vec.size != size:
        raise ValueError(f"{name}: expected {size} values, got {vec.size}")
    if not np.all(np.isfinite(vec)):
        raise ValueError(f"{name}: contains NaN or infinite values: {vec.tolist()}")
    return vec


def requested_state(options: dict[str, Any] | None, state_dim: int) -> FloatArray | None:
    """The state ``reset``'s options ask for (``{"state": x}``), checked; None where they ask for none."""
    options = options or {}
    unknown = set(options) - {"state"}
    if unknown:
        raise ValueError(f"options: unknown keys {sorted(unknown)}; allowed: ['state']")
    if options.get("state") is None:
        return None
    return check_vector('options["state"]', options["state"], state_dim)


class PlantEnv(gym.Env[FloatArray, FloatArray]):
    """Shared mechanics; subclasses supply the physics (``_advance``), the first state and the observation.

    A plant whose observation is its whole state supplies ``_exact_step`` (its compiled step, noiseless and
    without delay) and sets ``steps_exactly``: it then steps many states at once (``step_batch``) and runs
    as ``learners.CompiledPlant``."""

    metadata = {  # noqa: RUF012 (Gymnasium declares it an instance attribute)
        "render_modes": ["rgb_array"],
        "render_fps": 25,
    }
    spec_: ClassVar[PlantSpec]
    parameters: ClassVar[Parameters | None] = None
    """The physical parameters ``params`` is built from (None: the plant sets up its own)."""
    steps_exactly: ClassVar[bool] = False
    """Whether ``exact_step`` and ``step_batch`` exist (the observation determines the next state)."""

    def __init__(
        self, *, realism: Realism | None = None, render_mode: str | None = None, **params: float
    ) -> None:
        spec = self.spec_
        self.realism = realism or Realism()
        if self.parameters is not None:
            # a fixed seed: a mismatched plant is the same plant every time it is made
            self.params = self.parameters.vector(self.realism, np.random.default_rng(12345), **params)
        elif params:
            raise ValueError(f"{spec.name} takes no physical parameters, got {sorted(params)}")
        noise = np.broadcast_to(
            np.asarray(self.realism.sensor_noise, dtype=np.float64), (spec.state_dim,)
        ).copy()
        self._noise = noise
        self._wraps = np.array(spec.wraps, dtype=np.bool_)
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(spec.state_low, spec.state_high, dtype=np.float64)
        self.action_space = gym.spaces.Box(spec.action_low, spec.action_high, dtype=np.float64)
        self._pending: deque[FloatArray] = deque()
        self._x = np.zeros(self._full_state_dim(), dtype=np.float64)
        self._obs = np.zeros(spec.state_dim, dtype=np.float64)
        self._k = 0

    # --- what subclasses provide -------------------------------------------------------------------
    def _full_state_dim(self) -> int:
        return self.spec_.state_dim

    def _advance(self, u: FloatArray) -> dict[str, Any]:
        """Integrate ``self._x`` over one sample with ``u`` held; return extra info."""
        raise NotImplementedError

    def _initial_state(self, state: FloatArray | None) -> FloatArray:
        """The full state a trial starts in: ``state`` (an observation-sized vector) or a random draw."""
        if state is not None:
            return self._from_observation(state)
        spec = self.spec_
        return self.np_random.uniform(spec.state_low, spec.state_high)

    def _from_observation(self, state: FloatArray) -> FloatArray:
        return state.copy()

    def _observe_true(self) -> FloatArray:
        return self._x.copy()

    def _done(self) -> tuple[bool, dict[str, Any]]:
        return False, {}

    def _exact_step(self, x: FloatArray, u: FloatArray, out: FloatArray) -> None:
        """The next state from x under u, written to ``out`` (plants with ``steps_exactly``)."""
        raise ValueError(f"{self.spec_.name}: no exact stepping from observations")

    def _step_batch(self, X: FloatArray, U: FloatArray) -> FloatArray:
        out = np.empty_like(X)
        for i in range(X.shape[0]):
            self._exact_step(X[i], U[i], out[i])
        return out

    # --- exact stepping (no noise, no delay) --------------------------------------------------------
    def exact_step(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """x_{k+1} from x_k under u_k by the model alone: equal to ``step`` without realism knobs."""
        out = np.empty(self.spec_.state_dim)
        self._exact_step(x, u, out)
        return out

    def step_batch(self, X: FloatArray, U: FloatArray) -> FloatArray:
        """Step many states at once (no noise, no delay); equal to single noiseless steps."""
        spec = self.spec_
        X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, spec.state_dim)
        U = np.ascontiguousarray(U, dtype=np.float64).reshape(-1, spec.action_dim)
        if X.shape[0] != U.shape[0]:
            raise ValueError(f"step_batch: {X.shape[0]} states but {U.shape[0]} actions")
        return self._step_batch(X, U)

    # --- Gymnasium API ------------------------------------------------------------------------------
    @property
    def state(self) -> FloatArray:
        """The full simulator state (read-only copy)."""
        return self._x.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        super().reset(seed=seed)
        requested = requested_state(options, self.spec_.state_dim)
        self._x = self._initial_state(requested)
        self._pending = deque(np.zeros(self.spec_.action_dim) for _ in range(self.realism.delay))
        self._k = 0
        self._obs = self._measure()
        return self._obs.copy(), {"full_state": self._x.copy(), "k": 0}

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        spec = self.spec_
        u_req = check_vector("action", action, spec.action_dim)
        u = np.clip(u_req, spec.action_low, spec.action_high)
        clipped = bool(np.any(u != u_req))
        reward = float(spec.reward(self._obs, u))
        self._pending.append(u)
        u_acting = self._pending.popleft()
        extra = self._advance(u_acting)
        self._k += 1
        self._obs = self._measure()
        terminated, done_info = self._done()
        info = {
            "applied_action": u,
            "action_clipped": clipped,
            "full_state": self._x.copy(),
            "k": self._k,
            **extra,
            **done_info,
        }
        return self._obs.copy(), reward, terminated, False, info

    def _measure(self) -> FloatArray:
        obs = self._observe_true()
        if np.any(self._noise > 0):
            obs = obs + self.np_random.normal(0.0, 1.0, obs.shape) * self._noise
        return self.wrap_and_bound(obs)

    def wrap_and_bound(self, obs: FloatArray) -> FloatArray:
        """What is observed of a state: angles wrapped to [low, high), the other dimensions saturated."""
        spec = self.spec_
        return wrap_and_bound(np.asarray(obs, dtype=np.float64), spec.state_low, spec.state_high, self._wraps)
