"""Plant files: a TOML table that makes any Gymnasium environment a lab plant (docs/plugins.md).

A space says a plant's shapes and bounds; a plant file says the rest — state names and units, which
dimensions wrap, finite bounds where the space has none, the RBF grid, the discrete action set, Ts, γ, the
trial length, the evaluation starts and where the reward comes from. ``definition`` checks a parsed table
and says what is wrong by its key; ``register_definition`` makes the spec (resetting the env once per
evaluation start) and registers it.
"""

from __future__ import annotations

import importlib
import inspect
import json
import tomllib
from collections.abc import Mapping
from functools import partial
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from plants._env import check_vector
from plants._wrapped import Starts, WrappedEnv, observe, set_state
from plants.registry import REGISTRY, Origin, PlantEntry, PlantError, _code_digest
from plants.spec import FloatArray, PlantSpec

if TYPE_CHECKING:
    from plants.registry import PlantRegistry

MAX_FILE_BYTES = 256 * 1024
TOP = {
    "name", "title", "env", "kwargs", "ts", "gamma", "trial_steps", "reward", "reward_state_weights",
    "reward_action_weights", "source", "episodic", "state", "action", "evaluation", "defaults",
}  # fmt: skip
STATE = {"names", "units", "low", "high", "wraps", "grid"}
ACTION = {"names", "units", "set"}
EVALUATION = {"seeds", "states", "setter"}


def _unknown(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise PlantError(f"{where}: unknown keys {extra}; allowed: {sorted(allowed)}")


def _table(d: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = d.get(key, {})
    if not isinstance(value, dict):
        raise PlantError(f"{key}: expected a table, got {type(value).__name__}")
    return value


def _number(d: Mapping[str, Any], key: str) -> float:
    value = d.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise PlantError(f"{key}: expected a finite number, got {value!r}")
    return float(value)


def _vector(value: Any, key: str, size: int) -> FloatArray:
    try:
        return check_vector(key, value, size)
    except ValueError as exc:
        raise PlantError(str(exc)) from None


def _strings(value: Any, key: str, size: int, default: str) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{default}{i}" if size > 1 else default for i in range(size))
    if not isinstance(value, list) or len(value) != size or not all(isinstance(v, str) for v in value):
        raise PlantError(f"{key}: expected {size} strings, got {value!r}")
    return tuple(value)


def parse(text: str, where: str = "plant file") -> dict[str, Any]:
    """The TOML table of a plant file, or ``PlantError`` with TOML's own message."""
    if len(text.encode()) > MAX_FILE_BYTES:
        raise PlantError(f"{where}: larger than {MAX_FILE_BYTES} bytes")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PlantError(f"{where}: not TOML: {exc}") from None


def make_inner(env: str, kwargs: Mapping[str, Any]) -> gym.Env[Any, Any]:
    """The environment a plant file names: ``module:Class`` (a class, instantiated with ``kwargs``) or a
    Gymnasium id (``gym.make``, without its time limit: the lab's T decides a trial's length)."""
    module_name, _, attr = env.partition(":")
    if attr and "-v" not in attr:
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise PlantError(f"env: cannot import {module_name!r}: {exc}") from None
        target = getattr(module, attr, None)
        if not inspect.isclass(target):
            raise PlantError(f"env: {module_name!r} has no class {attr!r}")
        made = target(**kwargs)
        if not isinstance(made, gym.Env):
            raise PlantError(f"env: {env} is not a gymnasium.Env")
        return made
    try:
        return gym.make(env, disable_env_checker=True, **kwargs).unwrapped
    except gym.error.Error as exc:
        raise PlantError(f"env: {exc}") from None


def _target_code(env: str) -> tuple[bytes, str]:
    """The code digest and distribution version of what ``env`` names (a fingerprint's code part)."""
    module_name, _, attr = env.partition(":")
    if attr and "-v" not in attr:
        cls = getattr(importlib.import_module(module_name), attr)
        top = module_name.split(".")[0]
    else:
        entry_point = gym.spec(env).entry_point
        if callable(entry_point):
            cls = entry_point
            top = cls.__module__.split(".")[0]
        else:
            mod, _, name = str(entry_point).partition(":")
            cls = getattr(importlib.import_module(mod), name)
            top = mod.split(".")[0]
    try:
        version = metadata.version(top)
    except metadata.PackageNotFoundError:
        version = str(getattr(importlib.import_module(top), "__version__", ""))
    return _code_digest(cls), version


def build(d: Mapping[str, Any]) -> tuple[PlantSpec, partial[WrappedEnv], bytes, str]:
    """The spec, the factory, the code digest and the version of the env a plant file's table describes."""
    _unknown(d, TOP, "plant file")
    name, env_name = d.get("name"), d.get("env")
    if not isinstance(name, str):
        raise PlantError("name: required, a string")
    if not isinstance(env_name, str) or not env_name:
        raise PlantError("env: required, a Gymnasium id or module:Class")
    kwargs = _table(d, "kwargs")
    state, action, evaluation = _table(d, "state"), _table(d, "action"), _table(d, "evaluation")
    defaults = _table(d, "defaults")
    _unknown(state, STATE, "[state]")
    _unknown(action, ACTION, "[action]")
    _unknown(evaluation, EVALUATION, "[evaluation]")
    try:
        inner = make_inner(env_name, kwargs)
    except PlantError:
        raise
    except Exception as exc:
        raise PlantError(f"env: making {env_name} raised {type(exc).__name__}: {exc}") from None
    obs_space, act_space = inner.observation_space, inner.action_space
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise PlantError(
            f"env: the observation space is {obs_space}; the lab's approximators need a flat Box"
        )
    sd = int(obs_space.shape[0])
    low = np.asarray(obs_space.low, dtype=np.float64).copy()
    high = np.asarray(obs_space.high, dtype=np.float64).copy()
    if "low" in state:
        low = _vector(state["low"], "[state] low", sd)
    if "high" in state:
        high = _vector(state["high"], "[state] high", sd)
    infinite = [i for i in range(sd) if not (np.isfinite(low[i]) and np.isfinite(high[i]))]
    if infinite:
        raise PlantError(
            f"[state]: observation dimensions {infinite} have infinite bounds in the env's space; "
            "declare finite low and high for every dimension"
        )
    if isinstance(act_space, gym.spaces.Discrete):
        n = int(act_space.n)
        a_low, a_high = np.zeros(1), np.array([float(n - 1)])
        chosen = action.get("set", list(range(n)))
        actions = np.asarray(chosen, dtype=np.float64).reshape(-1, 1)
        if np.any(actions != np.rint(actions)) or np.any(actions < 0) or np.any(actions > n - 1):
            raise PlantError(f"[action] set: a Discrete({n}) env takes indices 0 to {n - 1}, got {chosen}")
        ad = 1
    elif isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1:
        ad = int(act_space.shape[0])
        a_low = np.asarray(act_space.low, dtype=np.float64).copy()
        a_high = np.asarray(act_space.high, dtype=np.float64).copy()
        if "set" not in action:
            raise PlantError(
                f"[action] set: required for a Box action space: the discrete actions the lab's learners choose from, "
                f"rows of {ad} values inside {a_low.tolist()}..{a_high.tolist()}"
            )
        try:
            actions = np.asarray(action["set"], dtype=np.float64).reshape(-1, ad)
        except (TypeError, ValueError):
            raise PlantError(f"[action] set: expected rows of {ad} numbers, got {action['set']!r}") from None
    else:
        raise PlantError(f"env: the action space is {act_space}; the lab takes a flat Box or a Discrete")
    reward = d.get("reward", "env")
    if reward not in ("env", "quadratic"):
        raise PlantError(f"reward: 'env' or 'quadratic', got {reward!r}")
    if reward == "quadratic":
        q = _vector(d.get("reward_state_weights"), "reward_state_weights", sd)
        r = _vector(d.get("reward_action_weights"), "reward_action_weights", ad)
    else:
        q, r = np.zeros(sd), np.zeros(ad)
    trial_steps = d.get("trial_steps")
    if isinstance(trial_steps, bool) or not isinstance(trial_steps, int):
        raise PlantError(f"trial_steps: expected a whole number of samples, got {trial_steps!r}")
    grid = state.get("grid")
    if not isinstance(grid, list) or not all(isinstance(p, int) and not isinstance(p, bool) for p in grid):
        raise PlantError(
            f"[state] grid: required, {sd} whole numbers (RBF centres per dimension), got {grid!r}"
        )
    wraps = state.get("wraps", [False] * sd)
    if not isinstance(wraps, list) or len(wraps) != sd or not all(isinstance(w, bool) for w in wraps):
        raise PlantError(f"[state] wraps: expected {sd} booleans, got {wraps!r}")
    starts, x0 = _starts(evaluation, inner, sd, low, high, wraps)
    spec = PlantSpec(
        name=name,
        title=str(d.get("title", name)),
        state_names=_strings(state.get("names"), "[state] names", sd, "x"),
        state_units=_strings(state.get("units"), "[state] units", sd, ""),
        state_low=low,
        state_high=high,
        wraps=tuple(wraps),
        action_names=_strings(action.get("names"), "[action] names", ad, "u"),
        action_units=_strings(action.get("units"), "[action] units", ad, ""),
        action_low=a_low,
        action_high=a_high,
        actions=actions,
        ts=_number(d, "ts"),
        gamma=_number(d, "gamma"),
        trial_steps=trial_steps,
        reward_state_weights=q,
        reward_action_weights=r,
        x0_eval=x0,
        rbf_points=tuple(grid),
        episodic=bool(d.get("episodic", False)),
        source=str(d.get("source", f"wraps {env_name}")),
        extra={"env": env_name, "evaluation": "seeds" if starts.seeds is not None else "states"},
        reward_source=reward,
        defaults={"T": trial_steps, **defaults},
    )
    code, version = _target_code(env_name)
    factory = partial(WrappedEnv, spec=spec, make_inner=partial(make_inner, env_name, kwargs), starts=starts)
    return spec, factory, code, version


def _starts(
    evaluation: Mapping[str, Any],
    inner: gym.Env[Any, Any],
    sd: int,
    low: FloatArray,
    high: FloatArray,
    wraps: list[bool],
) -> tuple[Starts, FloatArray]:
    """How the evaluation starts are reached and the observation at each."""
    from plants._kernels import wrap_and_bound

    def bounded(x: FloatArray) -> FloatArray:
        return wrap_and_bound(x, low, high, np.array(wraps, dtype=np.bool_))

    seeds, states, setter = evaluation.get("seeds"), evaluation.get("states"), evaluation.get("setter")
    if (seeds is None) == (states is None):
        raise PlantError("[evaluation]: give either seeds (reset by seed) or states with a setter")
    rows: list[FloatArray] = []
    if seeds is not None:
        if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) and s >= 0 for s in seeds):
            raise PlantError(f"[evaluation] seeds: expected a list of whole numbers ≥ 0, got {seeds!r}")
        for s in seeds:
            first = observe(inner.reset(seed=s)[0], sd)
            again = observe(inner.reset(seed=s)[0], sd)
            if first is None or again is None:
                raise PlantError(
                    f"[evaluation] seeds: reset(seed={s}) gave a non-finite or misshapen observation"
                )
            if not np.array_equal(first, again):
                raise PlantError(
                    f"[evaluation] seeds: reset(seed={s}) is not the same twice: the env ignores seeds"
                )
            rows.append(bounded(first))
        return Starts(tuple(seeds), None, None), np.array(rows)
    if not isinstance(setter, str) or not setter:
        raise PlantError(
            "[evaluation] setter: required with states, the env attribute or method that sets a state"
        )
    try:
        table = np.asarray(states, dtype=np.float64)
    except (TypeError, ValueError):
        raise PlantError(f"[evaluation] states: expected rows of numbers, got {states!r}") from None
    if table.ndim != 2 or table.shape[0] < 1 or not np.all(np.isfinite(table)):
        raise PlantError("[evaluation] states: expected at least one row of finite numbers")
    inner.reset(seed=0)
    if not hasattr(inner.unwrapped, setter):
        raise PlantError(f"[evaluation] setter: the env has no attribute {setter!r}")
    for row in table:
        obs = observe(set_state(inner, setter, row), sd)
        if obs is None:
            raise PlantError(f"[evaluation] states: setting {row.tolist()} gave a non-finite observation")
        rows.append(bounded(obs))
    return Starts(None, table, setter), np.array(rows)


def register_definition(
    d: Mapping[str, Any], *, origin: Origin | None = None, registry: PlantRegistry | None = None
) -> PlantEntry:
    """Register the plant a plant file's table describes (a plug-in may call this with its own table)."""
    spec, factory, code, version = build(d)
    target = registry if registry is not None else REGISTRY
    origin = origin or target.loading_origin or Origin("plugin", str(d.get("env")), version)
    origin = Origin(origin.kind, origin.name, origin.version or version)
    # the table, not its text: a Ray actor handed the table computes the same fingerprint
    table = json.dumps(d, sort_keys=True, default=str).encode()
    return target.register(factory, spec=spec, origin=origin, code=table + b"\0" + code, definition=dict(d))


def load_plant_file(path: Path, *, registry: PlantRegistry | None = None) -> PlantEntry:
    """Read, check and register a plant file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlantError(f"{path}: cannot read: {exc}") from None
    d = parse(text, str(path))
    return register_definition(d, origin=Origin("plant file", str(path), ""), registry=registry)


def check_text(text: str, where: str = "plant file") -> tuple[PlantSpec, partial[WrappedEnv]]:
    """A plant file's spec and factory without registering it (``erlab plants check FILE``)."""
    spec, factory, _, _ = build(parse(text, where))
    from plants.registry import check_spec

    check_spec(spec)
    return spec, factory
