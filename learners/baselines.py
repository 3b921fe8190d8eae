"""stable-baselines3's DQN and SAC as learners of the lab: the deep-RL methods a user would pick instead of ER.

They run inside Algorithm 1's loop like any other algorithm (trajectories on the plant, every sample stored,
evaluations from X0, snapshots, pause and resume), but act, store and learn as stable-baselines3 does: its
own ``_sample_action`` chooses each action (DQN's ε-greedy with its linear schedule; SAC's stochastic actor;
uniform at random before ``learning_starts``), every transition goes into its replay buffer, ``_on_step``
moves DQN's target network and ε, and ``train`` takes ``gradient_steps`` steps every ``train_freq`` samples
once ``learning_starts`` are in — during the trial (``train_at = "step"``, SB3's own loop) or after it, while
the plant rests (``"trial-end"``, the only way a real rig's sampling period allows). DQN acts on the plant's
discrete action set; SAC on its continuous range ``[action_low, action_high]`` (such samples have u_index −1).

What the networks see is the state scaled to [−1, 1] by the plant's bounds. γ is the plant's.

θ is the whole learner, serialized: ``torch.save`` of the policy's and optimisers' state dicts, SAC's entropy
coefficient, the step counters and the seed the next trial draws its randomness from, as bytes under a
header (MAGIC, bytes, fingerprint). A snapshot resumes bit-exactly (the replay buffer is refilled from the
session's samples); a policy view rebuilds only the policy, cached by the fingerprint; reading a θ uses
``torch.load(weights_only=True)``, which loads tensors and plain containers and runs no stored code.

torch and stable-baselines3 are an optional install (``make baselines``, 5.2 GB with torch's CUDA libraries);
without them, asking for these algorithms raises ``BaselinesMissingError`` with how to add them.
"""

from __future__ import annotations

import hashlib
import importlib.util
import io
from collections import OrderedDict
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from learners.deep_config import DeepConfig, DQNConfig, SACConfig
from learners.memory import SampleMemory
from plants.spec import PlantSpec

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

BASELINES = ("dqn", "sac")
MAGIC = -31.0
HEADER = 3
"""Entries of θ before its bytes: MAGIC, the number of bytes, the fingerprint."""
CACHED = 8
"""Policies rebuilt from θ that a process keeps (by fingerprint)."""
INSTALL = "the deep-RL baselines need stable-baselines3 and torch, an optional install: run `make baselines`"


class BaselinesMissingError(RuntimeError):
    """dqn or sac asked for where stable-baselines3 is not installed."""


def available() -> bool:
    return (
        importlib.util.find_spec("stable_baselines3") is not None
        and importlib.util.find_spec("torch") is not None
    )


def require() -> None:
    """Raise ``BaselinesMissingError`` (saying how to install them) unless the baselines can run here."""
    if not available():
        raise BaselinesMissingError(INSTALL)


def _torch() -> Any:
    require()
    import torch

    # one thread: a session is one worker on one core, as every other learner's (and the same numbers on
    # every machine)
    torch.set_num_threads(1)
    return torch


class _Spaces(gymnasium.Env[Any, Any]):
    """The observation and action spaces stable-baselines3 builds its networks for; never stepped (the lab's
    loop steps the plant)."""

    def __init__(self, spec: PlantSpec, algorithm: str) -> None:
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (spec.state_dim,), np.float32)
        if algorithm == "sac":
            low, high = spec.action_low.astype(np.float32), spec.action_high.astype(np.float32)
            self.action_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        else:
            self.action_space = gymnasium.spaces.Discrete(spec.n_actions)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        raise RuntimeError("the lab's loop steps the plant, not stable-baselines3")

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        raise RuntimeError("the lab's loop steps the plant, not stable-baselines3")


def observation(spec: PlantSpec, X: FloatArray) -> NDArray[np.float32]:
    """States scaled to [−1, 1] by the plant's bounds: (n, state_dim) float32."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    low, high = spec.state_low, spec.state_high
    return ((2.0 * X - (high + low)) / (high - low)).astype(np.float32)


def _model_class(algorithm: str) -> Any:
    require()
    from stable_baselines3 import DQN, SAC

    return SAC if algorithm == "sac" else DQN


def _fingerprint(raw: bytes) -> float:
    # 48 bits: exact as a float64
    return float(int.from_bytes(hashlib.blake2b(raw, digest_size=6).digest(), "little"))


def pack(state: dict[str, Any]) -> FloatArray:
    torch = _torch()
    buffer = io.BytesIO()
    torch.save(state, buffer)
    raw = buffer.getvalue()
    padded = raw + b"\0" * (-len(raw) % 8)
    return np.concatenate([[MAGIC, float(len(raw)), _fingerprint(raw)], np.frombuffer(padded, np.float64)])


def unpack(theta: FloatArray) -> dict[str, Any] | None:
    """The learner state θ holds, or None for the θ of no learner (``zeros``)."""
    theta = np.asarray(theta, dtype=np.float64).ravel()
    if theta.shape[0] < HEADER or theta[0] != MAGIC:
        raise ValueError("not a θ of dqn or sac (its header is missing)")
    n = int(theta[1])
    if n == 0:
        return None
    raw = theta[HEADER:].tobytes()[:n]
    if len(raw) != n or _fingerprint(raw) != theta[2]:
        raise ValueError("a θ of dqn or sac whose bytes do not match its header (cut short or altered)")
    state: dict[str, Any] = _torch().load(io.BytesIO(raw), weights_only=True)
    return state


def _policy_kwargs(cfg_or_state: DeepConfig | dict[str, Any]) -> dict[str, Any]:
    layers = cfg_or_state.net_arch if isinstance(cfg_or_state, DeepConfig) else cfg_or_state["net_arch"]
    return {"net_arch": [int(w) for w in layers]}


_POLICIES: OrderedDict[float, Any] = OrderedDict()


def policy_of(spec: PlantSpec, algorithm: str, theta: FloatArray) -> Any | None:
    """The stable-baselines3 policy θ holds (rebuilt once per fingerprint and process), or None."""
    key = float(np.asarray(theta).ravel()[2]) if np.asarray(theta).size >= HEADER else 0.0
    if key in _POLICIES:
        _POLICIES.move_to_end(key)
        return _POLICIES[key]
    state = unpack(theta)
    if state is None:
        return None
    env = _Spaces(spec, algorithm)
    policy_class = _model_class(algorithm).policy_aliases["MlpPolicy"]
    policy = policy_class(env.observation_space, env.action_space, lambda _: 0.0, **_policy_kwargs(state))
    policy.load_state_dict(state["params"]["policy"])
    policy.set_training_mode(False)
    _POLICIES[key] = policy
    while len(_POLICIES) > CACHED:
        _POLICIES.popitem(last=False)
    return policy


class BaselineQ:
    """What θ of dqn or sac answers: Q(x, u) over the discrete set (DQN's Q-network; SAC's critics, the
    smaller of the twins), the greedy action (SAC: its actor's mean, and the nearest member of the set)."""

    def __init__(self, spec: PlantSpec, algorithm: str) -> None:
        self.spec = spec
        self.algorithm = algorithm
        self.n_actions = spec.n_actions
        self.continuous = algorithm == "sac"

    def zeros(self) -> FloatArray:
        return np.array([MAGIC, 0.0, 0.0])

    def _forward(self, theta: FloatArray, X: FloatArray) -> tuple[Any, Any, Any] | None:
        policy = policy_of(self.spec, self.algorithm, theta)
        if policy is None:
            return None
        torch = _torch()
        return policy, torch, torch.as_tensor(observation(self.spec, X))

    def q_values(self, theta: FloatArray, X: FloatArray) -> FloatArray:
        single = np.asarray(X).ndim == 1
        out = np.zeros((np.atleast_2d(X).shape[0], self.n_actions))
        ready = self._forward(theta, X)
        if ready is not None:
            policy, torch, obs = ready
            with torch.no_grad():
                if self.continuous:
                    for a, u in enumerate(self.spec.actions):
                        scaled = policy.scale_action(
                            np.repeat(u[None].astype(np.float32), obs.shape[0], axis=0)
                        )
                        twins = policy.critic(obs, torch.as_tensor(scaled))
                        out[:, a] = torch.min(torch.cat(twins, dim=1), dim=1).values.numpy()
                else:
                    out[:] = policy.q_net(obs).numpy()
        return out[0] if single else out

    def act(self, theta: FloatArray, X: FloatArray) -> FloatArray:
        """The greedy action of each row of X as a value: (n, action_dim)."""
        n = np.atleast_2d(X).shape[0]
        if not self.continuous:
            return np.asarray(self.spec.actions[self.greedy(theta, X)], dtype=np.float64)
        ready = self._forward(theta, X)
        if ready is None:
            return np.repeat(((self.spec.action_low + self.spec.action_high) / 2)[None], n, axis=0)
        policy, torch, obs = ready
        with torch.no_grad():
            scaled = policy.actor(obs, deterministic=True).numpy()
        return np.asarray(policy.unscale_action(scaled), dtype=np.float64).reshape(n, self.spec.action_dim)

    def value(self, theta: FloatArray, X: FloatArray) -> FloatArray:
        """Q(x, greedy action) of each row of X: (n,)."""
        if not self.continuous:
            return np.asarray(self.q_values(theta, np.atleast_2d(X)).max(axis=1))
        ready = self._forward(theta, X)
        if ready is None:
            return np.zeros(np.atleast_2d(X).shape[0])
        policy, torch, obs = ready
        with torch.no_grad():
            twins = policy.critic(obs, policy.actor(obs, deterministic=True))
            return np.asarray(torch.min(torch.cat(twins, dim=1), dim=1).values.numpy(), dtype=np.float64)

    def greedy(self, theta: FloatArray, X: FloatArray) -> IntArray:
        if self.continuous:
            U = self.act(theta, X)
            distance = np.abs(U[:, None, :] - self.spec.actions[None, :, :]).sum(axis=2)
            return np.asarray(np.argmin(distance, axis=1), dtype=np.int64)
        return np.asarray(np.argmax(self.q_values(theta, np.atleast_2d(X)), axis=1), dtype=np.int64)


def _model(algorithm: str, cfg: DeepConfig, spec: PlantSpec, seed: int) -> Any:
    _torch()
    from stable_baselines3.common.logger import configure

    common: dict[str, Any] = {
        "learning_rate": cfg.learning_rate,
        "buffer_size": cfg.buffer_size,
        "learning_starts": cfg.learning_starts,
        "batch_size": cfg.batch_size,
        "gamma": spec.gamma,
        "train_freq": cfg.train_freq,
        "gradient_steps": cfg.gradient_steps,
        "policy_kwargs": _policy_kwargs(cfg),
        "seed": seed,
        "device": "cpu",
        "verbose": 0,
    }
    if isinstance(cfg, SACConfig):
        extra: dict[str, Any] = {
            "tau": cfg.tau,
            "target_update_interval": cfg.target_update_interval,
            "ent_coef": f"auto_{cfg.ent_coef}" if cfg.ent_auto else cfg.ent_coef,
        }
    else:
        assert isinstance(cfg, DQNConfig)
        extra = {
            "target_update_interval": cfg.target_update_interval,
            "exploration_fraction": cfg.exploration_fraction,
            "exploration_initial_eps": cfg.exploration_initial_eps,
            "exploration_final_eps": cfg.exploration_final_eps,
            "max_grad_norm": cfg.max_grad_norm,
        }
    model = _model_class(algorithm)("MlpPolicy", _Spaces(spec, algorithm), **common, **extra)
    model.set_logger(configure(None, []))
    model._total_timesteps = cfg.trajectories * cfg.T
    return model


class BaselineLearner:
    """A stable-baselines3 model driven sample by sample by the lab's loop (see the module's doc)."""

    online = True
    """It learns (and its θ changes) during a trial: a faulted trial's changes are undone."""

    def __init__(
        self, algorithm: str, cfg: DeepConfig, spec: PlantSpec, memory: SampleMemory, *, seed: int
    ) -> None:
        self.algorithm = algorithm
        self.cfg = cfg
        self.spec = spec
        self.memory = memory
        self.model = _model(algorithm, cfg, spec, seed)
        self.continuous = algorithm == "sac"
        self.next_seed = seed
        self._buffered = 0
        """Transitions in the replay buffer: the session's samples, or a refill is due."""
        self._round_start = 0
        self._theta: FloatArray | None = None

    # --- acting and learning ------------------------------------------------------------------------
    def begin_trajectory(self) -> None:
        from stable_baselines3.common.utils import set_random_seed

        if self._buffered != self.memory.size:
            self._refill()
        # every trial draws its randomness (ε, the actor's noise, the minibatches) from a seed stored in θ:
        # a resumed session goes on exactly as one that never stopped
        set_random_seed(self.next_seed)
        self.model.action_space.seed(self.next_seed)
        self._round_start = self.model.num_timesteps

    def act(self, x: FloatArray) -> tuple[FloatArray, int]:
        """(u, its index in the action set, −1 for SAC's continuous u) as stable-baselines3 chooses it."""
        self.model._last_obs = observation(self.spec, x)
        action, _ = self.model._sample_action(self.model.learning_starts, None, 1)
        if self.continuous:
            return np.asarray(action, dtype=np.float64).reshape(self.spec.action_dim), -1
        index = int(np.asarray(action).ravel()[0])
        return np.asarray(self.spec.actions[index], dtype=np.float64), index

    def _buffer_action(self, u: FloatArray, index: int) -> NDArray[Any]:
        if self.continuous:
            low, high = self.spec.action_low, self.spec.action_high
            return np.clip(2.0 * (np.asarray(u) - low) / (high - low) - 1.0, -1.0, 1.0)[None].astype(
                np.float32
            )
        return np.array([[index]])

    def _add(
        self, x: FloatArray, u: FloatArray, index: int, r: float, x_next: FloatArray, terminal: bool
    ) -> None:
        self.model.replay_buffer.add(
            observation(self.spec, x),
            observation(self.spec, x_next),
            self._buffer_action(u, index),
            np.array([r], dtype=np.float32),
            np.array([terminal]),
            [{}],
        )
        self._buffered += 1

    def observe(
        self,
        x: FloatArray,
        a: int,
        r: float,
        x_next: FloatArray,
        _a_next: int,
        terminal: bool,
        _explored_next: bool,
        *,
        applied: FloatArray,
    ) -> None:
        """One sample (u as the plant applied it), then what SB3's loop does after an environment step."""
        self._add(x, applied, a, r, x_next, terminal)
        model = self.model
        model.num_timesteps += 1
        model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
        model._on_step()
        self._theta = None
        if self.cfg.train_at == "step" and model.num_timesteps % self.cfg.train_freq == 0:
            self._train(self.cfg.gradient_steps)

    def _train(self, gradient_steps: int) -> int:
        if self.model.num_timesteps <= self.model.learning_starts or gradient_steps == 0:
            return 0
        self.model.train(gradient_steps=gradient_steps, batch_size=self.cfg.batch_size)
        self._theta = None
        return gradient_steps

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        updates = 0
        if self.cfg.train_at == "trial-end":
            # the rounds SB3's loop would have run during the trial, at once
            first, last = self._round_start, self.model.num_timesteps
            rounds = sum(
                1
                for t in range(first + 1, last + 1)
                if t % self.cfg.train_freq == 0 and t > self.model.learning_starts
            )
            updates = self._train(rounds * self.cfg.gradient_steps)
        else:
            trained = range(
                max(self._round_start, self.model.learning_starts) + 1, self.model.num_timesteps + 1
            )
            updates = sum(self.cfg.gradient_steps for t in trained if t % self.cfg.train_freq == 0)
        self.next_seed = int(rng.integers(2**31 - 1))
        self._theta = None
        return {"updates": float(updates), "samples": float(self._buffered)}

    def _refill(self) -> None:
        """The replay buffer again from the session's samples (after a resume, or a trial not learned from)."""
        buffer = self.model.replay_buffer
        buffer.reset()
        self._buffered = 0
        m = self.memory
        for s in range(m.size):
            self._add(m.x[s], m.u[s], int(m.u_index[s]), float(m.r[s]), m.x_next[s], bool(m.terminal[s]))

    def exploration(self) -> dict[str, float]:
        """What the explorer's state is for the paper's learners: DQN's ε, SAC's entropy coefficient."""
        if self.continuous:
            log = getattr(self.model, "log_ent_coef", None)
            value = float(log.exp().item()) if log is not None else float(self.model.ent_coef_tensor.item())
            return {"entropy_coefficient": value}
        return {"epsilon": float(self.model.exploration_rate)}

    # --- θ ------------------------------------------------------------------------------------------
    @property
    def theta(self) -> FloatArray:
        if self._theta is None:
            model = self.model
            tensors = {}
            if getattr(model, "log_ent_coef", None) is not None and self.continuous:
                tensors["log_ent_coef"] = model.log_ent_coef.detach().clone()
            self._theta = pack(
                {
                    "net_arch": list(self.cfg.net_arch),
                    "params": model.get_parameters(),
                    "tensors": tensors,
                    "counters": {
                        "num_timesteps": int(model.num_timesteps),
                        "n_updates": int(model._n_updates),
                        "n_calls": int(getattr(model, "_n_calls", 0)),
                        "next_seed": int(self.next_seed),
                    },
                }
            )
        return self._theta

    @theta.setter
    def theta(self, value: FloatArray) -> None:
        state = unpack(value)
        if state is None:
            return
        model = self.model
        model.set_parameters(state["params"], exact_match=True, device="cpu")
        if "log_ent_coef" in state["tensors"]:
            with _torch().no_grad():
                model.log_ent_coef.copy_(state["tensors"]["log_ent_coef"])
        counters = state["counters"]
        model.num_timesteps = counters["num_timesteps"]
        model._n_updates = counters["n_updates"]
        if hasattr(model, "_n_calls"):
            model._n_calls = counters["n_calls"]
        model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
        if not self.continuous:
            model.exploration_rate = model.exploration_schedule(model._current_progress_remaining)
        self.next_seed = counters["next_seed"]
        self._buffered = -1  # the buffer no longer matches θ: refilled at the next trial
        self._theta = np.array(value, dtype=np.float64)
