"""The greedy policy and max-Q over a grid of two state dimensions, the others held fixed (paper Fig. 13)."""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson

import plants
from learners.baselines import BaselineQ
from learners.qfunction import QFunction, q_function


def policy_map(
    plant: str,
    theta: np.ndarray,
    *,
    q: QFunction,
    dims: tuple[int, int],
    resolution: int,
    fixed: list[float] | None,
) -> dict[str, Any]:
    spec = plants.spec(plant)
    if len(set(dims)) != 2 or not all(0 <= d < spec.state_dim for d in dims):
        raise ValueError(
            f"dims: two different state dimensions in 0 … {spec.state_dim - 1}, got {list(dims)}"
        )
    if not 2 <= resolution <= 400:
        raise ValueError(f"resolution: between 2 and 400, got {resolution}")
    base = np.zeros(spec.state_dim) if fixed is None else np.asarray(fixed, dtype=np.float64)
    if base.shape != (spec.state_dim,) or not np.all(np.isfinite(base)):
        raise ValueError(f"fixed: {spec.state_dim} finite values, got {fixed}")
    axes = [np.linspace(spec.state_low[d], spec.state_high[d], resolution) for d in dims]
    X = np.repeat(base[None], resolution * resolution, axis=0)
    a0, a1 = np.meshgrid(axes[0], axes[1], indexing="ij")
    X[:, dims[0]] = a0.ravel()
    X[:, dims[1]] = a1.ravel()
    if isinstance(q, BaselineQ) and q.continuous:
        # a continuous policy: its own action and its critic's value there; the index is the nearest member
        actions, q_max, idx = q.act(theta, X), q.value(theta, X), q.greedy(theta, X)
    else:
        values = q.q_values(theta, X)
        idx = np.argmax(values, axis=1)  # the first maximum: approx.greedy's tie rule, without a second pass
        q_max = values.max(axis=1)
        actions = spec.actions[idx]
    return {
        "dims": list(dims),
        "names": [spec.state_names[d] for d in dims],
        "units": [spec.state_units[d] for d in dims],
        "fixed": base.tolist(),
        "x": axes[0].tolist(),
        "y": axes[1].tolist(),
        "action": actions[:, 0].reshape(resolution, resolution).tolist(),
        # every action component (the manipulator has two torques), with the discrete set they come from
        "actions": [actions[:, c].reshape(resolution, resolution).tolist() for c in range(spec.action_dim)],
        "action_names": list(spec.action_names),
        "action_units": list(spec.action_units),
        "action_set": spec.actions.tolist(),
        "action_index": idx.reshape(resolution, resolution).tolist(),
        "q_max": q_max.reshape(resolution, resolution).tolist(),
    }


def policy_answer(
    plant: str,
    algorithm: str,
    config: dict[str, Any],
    theta: np.ndarray,
    *,
    header: dict[str, Any],
    dims: tuple[int, int],
    resolution: int,
    fixed: list[float] | None,
) -> bytes:
    """The policy route's answer, encoded (run in a compute process: building and encoding up to 400 × 400 × 5
    numbers held the API's interpreter for tens of milliseconds a map)."""
    q = q_function(plants.spec(plant), algorithm, config)
    out = policy_map(plant, theta, q=q, dims=dims, resolution=resolution, fixed=fixed)
    return orjson.dumps({**header, **out})
