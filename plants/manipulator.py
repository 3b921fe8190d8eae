"""Two-link robotic manipulator in a horizontal plane (Adam, Buşoniu & Babuška, Section IV-B, Table I).

Two rigid links driven by a motor at each joint; no gravity acts in the horizontal plane. The goal is to
bring both links to rest at θ = 0.

Dynamics ``M(θ) θ̈ + C(θ, θ̇) θ̇ = τ`` with (Buşoniu et al. 2010, Sec. 4.5.2)::

    M = [[P1 + P2 + 2 P3 cos θ2, P2 + P3 cos θ2], [P2 + P3 cos θ2, P2]]
    C = [[b1 − P3 θ̇2 sin θ2, −P3 (θ̇1 + θ̇2) sin θ2], [P3 θ̇1 sin θ2, b2]]
    P1 = m1 c1² + m2 l1² + I1,  P2 = m2 c2² + I2,  P3 = m2 l1 c2

integrated with 5 RK4 substeps per 0.05 s sample, torques clipped before, angles wrapped to [−π, π) and
velocities saturated to [−2π, 2π] after (the toolbox's ``rarm``).

## Observation (= state)
| index | name     | unit  | range        | bound     |
|-------|----------|-------|--------------|-----------|
| 0     | θ1       | rad   | [−π, π)      | wraps     |
| 1     | θ̇1       | rad/s | [−2π, 2π]    | saturates |
| 2     | θ2       | rad   | [−π, π), relative to link 1 | wraps |
| 3     | θ̇2       | rad/s | [−2π, 2π]    | saturates |

## Action
| index | name | unit | range        | paper's discrete set |
|-------|------|------|--------------|----------------------|
| 0     | τ1   | Nm   | [−1.5, 1.5]  | {−1.5, 0, 1.5}       |
| 1     | τ2   | Nm   | [−1, 1]      | {−1, 0, 1}           |

The discrete set is the 9-element product, τ1 varying slowest.

## Reward
r = −xᵀ diag(1, 0.05, 1, 0.05) x (current state), γ = 0.98.

## Starting states
Learning trials uniform over the state box; X0 = {−π, −2π/3, …, π}² over the angles with zero velocities
(49 states).

## Parameters (Table I; inertias as the toolbox computes them, m l²/3)
l = (0.4, 0.4) m, m = (1.25, 0.8) kg, I = (0.06667, 0.04267) kg m², c = (0.2, 0.2) m, b = (0.08, 0.02) kg/s.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numba
import numpy as np

from plants._env import Parameters, PlantEnv, Realism
from plants._kernels import clip, friction_torque, wrap_angle
from plants.spec import FloatArray, PlantSpec, arr

PI = math.pi
LINK_LENGTHS = (0.4, 0.4)
LINK_MASSES = (1.25, 0.8)
LINK_INERTIAS = (1.25 * 0.4**2 / 3, 0.8 * 0.4**2 / 3)
CENTERS_OF_MASS = (0.2, 0.2)
DAMPINGS = (0.08, 0.02)
MAX_VELOCITY = 2 * PI
MAX_TORQUES = (1.5, 1.0)
SAMPLE_TIME = 0.05
SUBSTEPS = 5

PARAM_ORDER = ("l1", "m1", "m2", "I1", "I2", "c1", "c2", "b1", "b2", "coulomb", "stiction", "v_stribeck")
DEFAULT_PARAMS: dict[str, float] = {
    "l1": LINK_LENGTHS[0],
    "m1": LINK_MASSES[0],
    "m2": LINK_MASSES[1],
    "I1": LINK_INERTIAS[0],
    "I2": LINK_INERTIAS[1],
    "c1": CENTERS_OF_MASS[0],
    "c2": CENTERS_OF_MASS[1],
    "b1": DAMPINGS[0],
    "b2": DAMPINGS[1],
    "coulomb": 0.0,
    "stiction": 0.0,
    "v_stribeck": 0.1,
}
PARAMETERS = Parameters(
    "manipulator",
    DEFAULT_PARAMS,
    PARAM_ORDER,
    physical=("l1", "m1", "m2", "I1", "I2", "c1", "c2", "b1", "b2"),
)

_ANGLES = tuple(k * PI / 3 for k in range(-3, 4))
SPEC = PlantSpec(
    name="manipulator",
    title="Two-link manipulator (horizontal plane)",
    state_names=("theta1", "theta1_dot", "theta2", "theta2_dot"),
    state_units=("rad", "rad/s", "rad", "rad/s"),
    state_low=arr(-PI, -MAX_VELOCITY, -PI, -MAX_VELOCITY),
    state_high=arr(PI, MAX_VELOCITY, PI, MAX_VELOCITY),
    wraps=(True, False, True, False),
    action_names=("tau1", "tau2"),
    action_units=("Nm", "Nm"),
    action_low=arr(-MAX_TORQUES[0], -MAX_TORQUES[1]),
    action_high=arr(MAX_TORQUES[0], MAX_TORQUES[1]),
    actions=np.array([[t1, t2] for t1 in (-1.5, 0.0, 1.5) for t2 in (-1.0, 0.0, 1.0)]),
    ts=SAMPLE_TIME,
    gamma=0.98,
    trial_steps=100,
    reward_state_weights=arr(1.0, 0.05, 1.0, 0.05),
    reward_action_weights=arr(0.0, 0.0),
    x0_eval=np.array([[a1, 0.0, a2, 0.0] for a1 in _ANGLES for a2 in _ANGLES]),
    rbf_points=(5, 5, 5, 5),
    source="Adam, Buşoniu, Babuška, Section IV-B and Table I; inertias from the ApproxRL toolbox (rarm)",
    # the paper's settings (Section IV-B)
    defaults={"T": 100, "alpha": 0.3, "N": 10, "trajectories": 200},
    extra={"link_lengths": list(LINK_LENGTHS)},
)


@numba.njit(cache=True)
def mass_matrix(theta2: float, p: np.ndarray) -> tuple[float, float, float]:
    """(M11, M12, M22) of the symmetric inertia matrix."""
    l1, m1, m2, I1, I2, c1, c2 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    P1 = m1 * c1 * c1 + m2 * l1 * l1 + I1
    P2 = m2 * c2 * c2 + I2
    P3 = m2 * l1 * c2
    cos2 = math.cos(theta2)
    return P1 + P2 + 2 * P3 * cos2, P2 + P3 * cos2, P2


@numba.njit(cache=True)
def derivatives(x: np.ndarray, t1: float, t2: float, p: np.ndarray, out: np.ndarray) -> None:
    th2, w1, w2 = x[2], x[1], x[3]
    l1, m2, c2, b1, b2 = p[0], p[2], p[6], p[7], p[8]
    P3 = m2 * l1 * c2
    s2 = math.sin(th2)
    M11, M12, M22 = mass_matrix(th2, p)
    # C(θ, θ̇) θ̇ with the damping on its diagonal
    h1 = (b1 - P3 * w2 * s2) * w1 - P3 * (w1 + w2) * s2 * w2
    h2 = P3 * w1 * s2 * w1 + b2 * w2
    f1 = t1 - h1 + friction_torque(w1, t1 - h1, p[9], p[10], p[11])
    f2 = t2 - h2 + friction_torque(w2, t2 - h2, p[9], p[10], p[11])
    det = M11 * M22 - M12 * M12
    out[0] = w1
    out[1] = (M22 * f1 - M12 * f2) / det
    out[2] = w2
    out[3] = (-M12 * f1 + M11 * f2) / det


@numba.njit(cache=True)
def rk4(x: np.ndarray, t1: float, t2: float, p: np.ndarray, h: float, out: np.ndarray) -> None:
    """One RK4 step of length h from x (no wrapping or saturation)."""
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    tmp = np.empty(4)
    derivatives(x, t1, t2, p, k1)
    for i in range(4):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    derivatives(tmp, t1, t2, p, k2)
    for i in range(4):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    derivatives(tmp, t1, t2, p, k3)
    for i in range(4):
        tmp[i] = x[i] + h * k3[i]
    derivatives(tmp, t1, t2, p, k4)
    for i in range(4):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])


@numba.njit(cache=True)
def step(x: np.ndarray, u: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """One sample: clip τ, 5 RK4 substeps, wrap angles, saturate velocities."""
    t1 = clip(u[0], -MAX_TORQUES[0], MAX_TORQUES[0])
    t2 = clip(u[1], -MAX_TORQUES[1], MAX_TORQUES[1])
    cur = x.copy()
    nxt = np.empty(4)
    h = SAMPLE_TIME / SUBSTEPS
    for _ in range(SUBSTEPS):
        rk4(cur, t1, t2, p, h, nxt)
        cur[:] = nxt
    out[0] = wrap_angle(cur[0])
    out[1] = clip(cur[1], -MAX_VELOCITY, MAX_VELOCITY)
    out[2] = wrap_angle(cur[2])
    out[3] = clip(cur[3], -MAX_VELOCITY, MAX_VELOCITY)


@numba.njit(cache=True)
def step_batch_kernel(X: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        step(X[i], U[i], p, out[i])
    return out


def params_with(realism: Realism, rng: np.random.Generator | None = None, **overrides: float) -> np.ndarray:
    """The parameter vector for a plant with the given realism knobs and explicit overrides."""
    return PARAMETERS.vector(realism, rng, **overrides)


class ManipulatorEnv(PlantEnv):
    """Gymnasium environment of the two-link manipulator (see the module docstring)."""

    spec_: ClassVar[PlantSpec] = SPEC
    parameters = PARAMETERS
    steps_exactly = True
    metadata = {  # noqa: RUF012 (Gymnasium declares it an instance attribute)
        "render_modes": ["rgb_array"],
        "render_fps": 20,
    }

    def _advance(self, u: FloatArray) -> dict[str, Any]:
        out = np.empty(4)
        step(self._x, np.ascontiguousarray(u), self.params, out)
        limit = abs(out[1]) >= MAX_VELOCITY or abs(out[3]) >= MAX_VELOCITY
        self._x = out
        return {"velocity_limit": bool(limit)}

    def _exact_step(self, x: FloatArray, u: FloatArray, out: FloatArray) -> None:
        step(x, np.ascontiguousarray(u), self.params, out)

    def _step_batch(self, X: FloatArray, U: FloatArray) -> FloatArray:
        return step_batch_kernel(X, U, self.params)
