"""The lab's ``check_env``: Gymnasium's checker, then what the lab itself relies on, each problem one line.

``check_plant(name_or_file)`` returns (problems, notes): problems fail ``erlab plants check`` (exit 1);
notes are Gymnasium's warnings, said but not failed.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from plants.registry import MAX_GRID_FEATURES, REGISTRY, PlantError, check_spec
from plants.spec import PlantSpec

RANDOM_STEPS = 1000
REPEAT_STEPS = 50


def _target(target: str) -> tuple[PlantSpec, Any]:
    """The spec and factory of a registered plant's name or of a plant file's path."""
    path = Path(target)
    if target.endswith(".toml") or path.is_file():
        from plants._plant_file import check_text

        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise PlantError(f"{target}: cannot read: {exc}") from None
        return check_text(text, target)
    entry = REGISTRY.entry(target)
    return entry.spec, entry.factory


def check_plant(target: str) -> tuple[list[str], list[str]]:
    try:
        spec, factory = _target(target)
        check_spec(spec)
    except PlantError as exc:
        return [str(exc)], []
    problems: list[str] = []
    notes: list[str] = []
    try:
        env = factory()
    except Exception as exc:
        return [f"making the environment raised {type(exc).__name__}: {exc}"], []
    _gymnasium_check(env, problems, notes)
    _random_steps(spec, env, problems)
    _repeatable(spec, factory, problems)
    _starts(spec, env, problems)
    features = int(np.prod(spec.rbf_points))
    if features > MAX_GRID_FEATURES:
        problems.append(
            f"the RBF grid {list(spec.rbf_points)} has {features} centres, at most {MAX_GRID_FEATURES}"
        )
    return problems, notes


def _gymnasium_check(env: Any, problems: list[str], notes: list[str]) -> None:
    """Gymnasium's own checker on the environment the plant steps (a wrapped env's inner one)."""
    from gymnasium.utils.env_checker import check_env

    inner = getattr(env, "inner", env)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            check_env(inner.unwrapped, skip_render_check=True)
        except Exception as exc:
            problems.append(f"gymnasium's check_env: {type(exc).__name__}: {exc}")
    for w in caught:
        text = re.sub(r"\x1b\[[0-9;]*m", "", str(w.message)).strip()
        if text and text not in notes:
            notes.append(f"gymnasium: {text}")


def _raw_observation(env: Any, obs: Any) -> np.ndarray:
    """What the plant observed before the lab bounded it (a wrapped env keeps the inner env's own)."""
    return np.asarray(obs, dtype=np.float64).reshape(-1)


def _random_steps(spec: PlantSpec, env: Any, problems: list[str]) -> None:
    """Random actions of the set for RANDOM_STEPS steps: observations inside the bounds, finite rewards."""
    rng = np.random.default_rng(0)
    inner = getattr(env, "inner", None)
    env.reset(seed=0)
    if inner is not None:
        inner.reset(seed=0)
    outside = np.zeros(spec.state_dim, dtype=np.int64)
    worst_low, worst_high = spec.state_low.copy(), spec.state_high.copy()
    bad_rewards = faults = 0
    for _ in range(RANDOM_STEPS):
        u = spec.actions[rng.integers(spec.n_actions)]
        if inner is not None:
            from plants._wrapped import env_action

            raw, reward, terminated, truncated, _ = inner.step(env_action(inner.action_space, u))
            x = _raw_observation(env, raw)
            if spec.reward_source == "quadratic":
                reward = 0.0
        else:
            x, reward, terminated, truncated, info = env.step(u)
            faults += "fault" in info
        if x.size != spec.state_dim or not np.all(np.isfinite(x)):
            problems.append(f"a non-finite or misshapen observation {x.tolist()} in the random steps")
            return
        if not np.isfinite(float(reward)):
            bad_rewards += 1
        low, high = x < spec.state_low, x > spec.state_high
        wraps = np.array(spec.wraps)
        outside += (low | high) & ~wraps
        worst_low, worst_high = np.minimum(worst_low, x), np.maximum(worst_high, x)
        if terminated or truncated:
            if inner is not None:
                inner.reset(seed=int(rng.integers(2**31)))
            else:
                env.reset(seed=int(rng.integers(2**31)))
    for i in np.flatnonzero(outside):
        problems.append(
            f"observation {spec.state_names[i]} left its bounds [{spec.state_low[i]:g}, {spec.state_high[i]:g}] "
            f"in {outside[i]} of {RANDOM_STEPS} random steps (seen {worst_low[i]:g} to {worst_high[i]:g}): "
            "the lab saturates it there"
        )
    if bad_rewards:
        problems.append(f"{bad_rewards} of {RANDOM_STEPS} random steps gave a non-finite reward")
    if faults:
        problems.append(f"{faults} of {RANDOM_STEPS} random steps ended as a fault")


def _repeatable(spec: PlantSpec, factory: Any, problems: list[str]) -> None:
    """The same seed and actions give the same trajectory in two new environments."""

    def rollout() -> np.ndarray:
        env = factory()
        rng = np.random.default_rng(1)
        x, _ = env.reset(seed=123)
        rows = [np.asarray(x, dtype=np.float64)]
        for _ in range(REPEAT_STEPS):
            x, r, terminated, _, _ = env.step(spec.actions[rng.integers(spec.n_actions)])
            rows.append(np.append(np.asarray(x, dtype=np.float64), float(r)))
            if terminated:
                break
        return np.concatenate(rows)

    first, again = rollout(), rollout()
    if first.shape != again.shape or not np.array_equal(first, again):
        problems.append(
            "the same seed and actions gave two different trajectories: the env is not repeatable"
        )


def _starts(spec: PlantSpec, env: Any, problems: list[str]) -> None:
    """Each evaluation start is reached exactly (a setter's or a seed's round trip)."""
    for j, x0 in enumerate(spec.x0_eval):
        try:
            obs, _ = env.reset(seed=0, options={"state": x0})
        except Exception as exc:
            problems.append(f"evaluation start {j}: reset raised {type(exc).__name__}: {exc}")
            return
        if not np.allclose(np.asarray(obs, dtype=np.float64), x0, rtol=0.0, atol=1e-9):
            problems.append(
                f"evaluation start {j}: reset to {np.asarray(x0).tolist()} observed {np.asarray(obs).tolist()}"
            )
            return
