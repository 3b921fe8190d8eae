"""Compiled helpers shared by the plant models."""

from __future__ import annotations

import math

import numba
import numpy as np

TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, inline="always")
def wrap_angle(angle: float) -> float:
    """Map an angle to [-π, π) the way the authors' toolbox does: mod(θ + π, 2π) - π."""
    return (angle + math.pi) % TWO_PI - math.pi


@numba.njit(cache=True, inline="always")
def clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


@numba.njit(cache=True)
def wrap_and_bound(obs: np.ndarray, low: np.ndarray, high: np.ndarray, wraps: np.ndarray) -> np.ndarray:
    """A copy of obs with the dimensions marked in ``wraps`` wrapped to [low, high), the others clipped."""
    out = obs.copy()
    for d in range(out.shape[0]):
        if wraps[d]:
            out[d] = (out[d] - low[d]) % (high[d] - low[d]) + low[d]
        else:
            out[d] = min(max(out[d], low[d]), high[d])
    return out


@numba.njit(cache=True, inline="always")
def friction_torque(
    velocity: float, driving: float, coulomb: float, stiction: float, v_stribeck: float
) -> float:
    """Stribeck friction: Coulomb level plus a stiction peak near zero velocity, smoothed by tanh.

    Smoothing keeps the ODE continuous so RK4 keeps its order; at rest the friction opposes the driving
    torque up to the stiction level, which is how a real motor sticks.
    """
    if coulomb == 0.0 and stiction == 0.0:
        return 0.0
    level = coulomb + (stiction - coulomb) * math.exp(-((velocity / v_stribeck) ** 2))
    if abs(velocity) < 1e-9:
        return -max(-level, min(level, driving))
    return -level * math.tanh(velocity / (0.05 * v_stribeck))


def as_params(values: dict[str, float], order: tuple[str, ...]) -> np.ndarray:
    """Pack named parameters into the float64 vector the compiled step functions take."""
    return np.array([float(values[name]) for name in order], dtype=np.float64)
