"""What a plant's spec must satisfy before the registry takes it, each refusal naming what is wrong."""

from __future__ import annotations

import json
import re

import numpy as np

from plants.spec import PlantSpec

NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_.-]{0,63}$")
MAX_GRID_FEATURES = 200_000
"""The most RBF centres a plant's default grid may have (the learners' own bound on θ per action)."""


class PlantError(ValueError):
    """A plant that cannot be registered or made, with the reason (a plug-in's mistake, a bad plant file)."""


def spec_json(spec: PlantSpec) -> str:
    """The spec as canonical JSON (sorted keys; anything not JSON by nature as its text)."""
    return json.dumps(spec.to_dict(), sort_keys=True, default=str, allow_nan=False)


def check_spec(spec: PlantSpec) -> None:
    """Raise ``PlantError`` naming the first thing a learner could not work with."""
    name = spec.name
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise PlantError(
            f"plant name {name!r}: 1 to 64 letters, digits, '_', '.' or '-', starting with a letter"
        )
    sd, ad = spec.state_dim, spec.action_dim
    if sd < 1 or ad < 1:
        raise PlantError(f"{name}: needs at least one state and one action dimension")
    for what, value, size in (
        ("state_low", spec.state_low, sd),
        ("state_high", spec.state_high, sd),
        ("action_low", spec.action_low, ad),
        ("action_high", spec.action_high, ad),
    ):
        arr = np.asarray(value)
        if arr.shape != (size,):
            raise PlantError(f"{name}: {what} has shape {arr.shape}, expected ({size},)")
        if not np.all(np.isfinite(arr)):
            raise PlantError(
                f"{name}: {what} is not finite ({arr.tolist()}); declare finite bounds (a plant file's "
                "[state] low/high) where the space has none"
            )
    if len(spec.state_units) != sd or len(spec.wraps) != sd:
        raise PlantError(f"{name}: state_units and wraps need {sd} entries, one per state dimension")
    if len(spec.action_units) != ad:
        raise PlantError(f"{name}: action_units needs {ad} entries")
    if np.any(spec.state_low >= spec.state_high) or np.any(spec.action_low > spec.action_high):
        raise PlantError(f"{name}: every low bound must lie below its high bound")
    try:
        spec.validate_actions(spec.actions)
    except ValueError as exc:
        raise PlantError(f"{name}: {exc}") from None
    if not (np.isfinite(spec.ts) and spec.ts > 0):
        raise PlantError(f"{name}: ts must be a positive number of seconds, got {spec.ts}")
    if not (0.0 < spec.gamma < 1.0):
        raise PlantError(f"{name}: gamma must lie in (0, 1), got {spec.gamma}")
    if not (isinstance(spec.trial_steps, int) and 1 <= spec.trial_steps <= 100_000):
        raise PlantError(f"{name}: trial_steps must be a whole number in [1, 100000], got {spec.trial_steps}")
    points = tuple(spec.rbf_points)
    if len(points) != sd or any(not isinstance(p, int) or p < 2 for p in points):
        raise PlantError(f"{name}: rbf_points needs {sd} whole numbers ≥ 2, got {list(points)}")
    if int(np.prod(points)) > MAX_GRID_FEATURES:
        raise PlantError(f"{name}: rbf_points {list(points)} make more than {MAX_GRID_FEATURES} features")
    x0 = np.asarray(spec.x0_eval)
    if x0.ndim != 2 or x0.shape[1] != sd or x0.shape[0] < 1 or not np.all(np.isfinite(x0)):
        raise PlantError(
            f"{name}: x0_eval needs at least one finite row of {sd} values, got shape {x0.shape}"
        )
    if spec.reward_source not in ("quadratic", "env"):
        raise PlantError(f"{name}: reward_source is 'quadratic' or 'env', got {spec.reward_source!r}")
    try:
        spec_json(spec)
    except ValueError as exc:
        raise PlantError(f"{name}: the spec is not JSON: {exc}") from None
