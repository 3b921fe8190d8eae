"""DC-motor inverted pendulum swing-up (Adam, Buşoniu & Babuška, Section IV-A).

A weight on a disk, turned in a vertical plane by a DC motor too weak to lift it in one go: from
hanging down the controller must swing it back and forth to gather energy, then catch it upright.

Dynamics (paper, eq. in IV-A1)::

    θ̈ = (m g l sin θ − b θ̇ − K² θ̇ / R + K u / R − τ_friction) / J

integrated by one classical RK4 step per sample with u held (as the authors' toolbox ``ipsetup`` does);
u is clipped before the step, θ wrapped to [−π, π) and θ̇ saturated after it.

## Observation (= state)
| index | name | unit  | range           | bound     |
|-------|------|-------|-----------------|-----------|
| 0     | θ    | rad   | [−π, π), 0 = up | wraps     |
| 1     | θ̇    | rad/s | [−15π, 15π]     | saturates |

## Action
| index | name | unit | range   | paper's discrete set |
|-------|------|------|---------|----------------------|
| 0     | u    | V    | [−3, 3] | {−3, 0, 3}           |

## Reward
r_{k+1} = −5 θ_k² − 0.1 θ̇_k² − u_k² (current state and action), γ = 0.98.

## Starting states
Learning trials: uniform over [−π, π) × [−15π, 15π]. ``reset(options={"state": [θ, θ̇]})`` starts exactly.
Evaluation X0 = {−π, −π/2, 0, π/2} × {−10π, −5π, −2π, −π, 0, π, 2π, 5π, 10π} (36 states); on the real rig
X0 = {[−π/2, 0], [0, −2π], [π/2, 0], [0, 2π]}.

## Parameters (paper IV-A1; J as the toolbox computes it)
| name | value     | unit   | meaning                         |
|------|-----------|--------|---------------------------------|
| m    | 0.055     | kg     | mass of the weight              |
| g    | 9.81      | m/s²   | gravity                         |
| l    | 0.042     | m      | distance of the weight to the axis |
| b    | 3e−6      | Nms/rad| viscous damping                 |
| K    | 0.0536    | Nm/A   | motor torque constant           |
| R    | 9.5       | Ω      | rotor resistance                |
| J    | 1.9098e−4 | kg m²  | moment of inertia (9.396e−5 + m l²) |

Realism knobs (``Realism``): Coulomb friction and stiction at the axis (what the paper names as the gap
between its model and its rig), sensor noise, actuation delay, parameter mismatch. All off by default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numba
import numpy as np

from plants._env import Parameters, PlantEnv, Realism
from plants._kernels import clip, friction_torque, wrap_angle
from plants.spec import FloatArray, PlantSpec, arr

PI = math.pi

MASS = 0.055
GRAVITY = 9.81
LENGTH = 0.042
DAMPING = 3e-6
TORQUE_CONSTANT = 0.0536
RESISTANCE = 9.5
INERTIA = 9.396e-5 + MASS * LENGTH**2
MAX_VELOCITY = 15 * PI
MAX_VOLTAGE = 3.0
SAMPLE_TIME = 0.005

PARAM_ORDER = ("m", "g", "l", "b", "K", "R", "J", "coulomb", "stiction", "v_stribeck", "max_velocity")
DEFAULT_PARAMS: dict[str, float] = {
    "m": MASS,
    "g": GRAVITY,
    "l": LENGTH,
    "b": DAMPING,
    "K": TORQUE_CONSTANT,
    "R": RESISTANCE,
    "J": INERTIA,
    "coulomb": 0.0,
    "stiction": 0.0,
    "v_stribeck": 0.1,
    "max_velocity": MAX_VELOCITY,
}
PARAMETERS = Parameters("pendulum", DEFAULT_PARAMS, PARAM_ORDER, physical=("m", "l", "b", "K", "R", "J"))


@dataclass(frozen=True, kw_only=True)
class PendulumReacher:
    """Brings the pendulum (approximately) to a target state by energy shaping.

    The motor cannot hold the weight away from the vertical (max torque K·3/R = 0.017 Nm < m g l = 0.023 Nm),
    so the controller pumps or drains energy until the pendulum's energy equals the target's, then lets it
    swing until it passes the target within tolerance. ``reached`` says when to hand over.
    """

    target: tuple[float, float]
    """Target [θ, θ̇] (rad, rad/s)."""
    gain: float = 2000.0
    """Energy-error gain, V per J."""
    angle_tolerance: float = 0.15
    """How close θ must come to the target, rad."""
    velocity_tolerance: float = 1.5
    """How close θ̇ must come to the target, rad/s."""

    def action(self, x: FloatArray) -> float:
        u_max = MAX_VOLTAGE
        e_target = energy(np.asarray(self.target))
        e = energy(x)
        velocity = float(x[1])
        if self.target[1] == 0.0:
            direction = math.copysign(1.0, velocity) if abs(velocity) > 1e-3 else 1.0
            return float(np.clip(self.gain * (e_target - e) * direction, -u_max, u_max))
        # A target that rotates: pump only along the wanted sense, brake rotation the other way.
        wanted = math.copysign(1.0, self.target[1])
        over_the_top = e > energy(np.zeros(2))
        if over_the_top and velocity * wanted < 0:
            return -math.copysign(u_max, velocity)
        if velocity * wanted >= 0:
            return float(np.clip(self.gain * (e_target - e) * wanted, -u_max, u_max))
        return 0.0

    def reached(self, x: FloatArray) -> bool:
        dtheta = (x[0] - self.target[0] + math.pi) % (2 * math.pi) - math.pi
        return abs(dtheta) <= self.angle_tolerance and abs(x[1] - self.target[1]) <= self.velocity_tolerance


def random_excitation(
    rng: np.random.Generator, *, ts: float, u_max: float = 3.0, max_interval: float = 0.4
) -> FloatArray:
    """The paper's way to reach random starting states on the real rig: u1 = ±u_max for a random
    interval, then −u1 for another random interval. Returns the action sequence (one value per sample)."""
    first = int(rng.integers(1, max(2, round(max_interval / ts))))
    second = int(rng.integers(1, max(2, round(max_interval / ts))))
    u1 = u_max if rng.random() < 0.5 else -u_max
    return np.concatenate([np.full(first, u1), np.full(second, -u1)])


class PendulumRigStart:
    """The real pendulum's starts (paper IV-A3): ±u_max excitation for a random start, the energy reacher
    for an evaluation state. The lab drives the rig with these; the rig needs no procedure of its own."""

    def excitation(self, rng: np.random.Generator, *, ts: float) -> FloatArray:
        return random_excitation(rng, ts=ts, u_max=MAX_VOLTAGE)

    def reacher(self, target: FloatArray) -> PendulumReacher:
        return PendulumReacher(target=(float(target[0]), float(target[1])))


SPEC = PlantSpec(
    name="pendulum",
    title="DC-motor inverted pendulum swing-up",
    state_names=("theta", "theta_dot"),
    state_units=("rad", "rad/s"),
    state_low=arr(-PI, -MAX_VELOCITY),
    state_high=arr(PI, MAX_VELOCITY),
    wraps=(True, False),
    action_names=("u",),
    action_units=("V",),
    action_low=arr(-MAX_VOLTAGE),
    action_high=arr(MAX_VOLTAGE),
    actions=np.array([[-3.0], [0.0], [3.0]]),
    ts=SAMPLE_TIME,
    gamma=0.98,
    trial_steps=300,
    reward_state_weights=arr(5.0, 0.1),
    reward_action_weights=arr(1.0),
    x0_eval=np.array(
        [[a, v * PI] for a in (-PI, -PI / 2, 0.0, PI / 2) for v in (-10, -5, -2, -1, 0, 1, 2, 5, 10)]
    ),
    x0_eval_real=np.array([[-PI / 2, 0.0], [0.0, -2 * PI], [PI / 2, 0.0], [0.0, 2 * PI]]),
    rbf_points=(11, 11),
    source="Adam, Buşoniu, Babuška, Section IV-A; J from the ApproxRL toolbox (ipsetup)",
    rig_start=PendulumRigStart(),
    # the paper's settings (Section IV-A)
    defaults={"T": 300, "alpha": 0.1, "N": 10, "trajectories": 200},
    has_reference=True,
    extra={"mass": MASS, "length": LENGTH, "inertia": INERTIA},
)


@numba.njit(cache=True)
def acceleration(theta: float, omega: float, u: float, p: np.ndarray) -> float:
    m, g, l, b, K, R, J = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    driving = m * g * l * math.sin(theta) + K * u / R
    friction = friction_torque(omega, driving, p[7], p[8], p[9])
    return (driving - b * omega - K * K * omega / R + friction) / J


@numba.njit(cache=True)
def rk4(theta: float, omega: float, u: float, p: np.ndarray, h: float) -> tuple[float, float]:
    """One classical RK4 step of length h, no wrapping or saturation."""
    k1t, k1w = omega, acceleration(theta, omega, u, p)
    k2t, k2w = omega + 0.5 * h * k1w, acceleration(theta + 0.5 * h * k1t, omega + 0.5 * h * k1w, u, p)
    k3t, k3w = omega + 0.5 * h * k2w, acceleration(theta + 0.5 * h * k2t, omega + 0.5 * h * k2w, u, p)
    k4t, k4w = omega + h * k3w, acceleration(theta + h * k3t, omega + h * k3w, u, p)
    theta_next = theta + h / 6.0 * (k1t + 2 * k2t + 2 * k3t + k4t)
    omega_next = omega + h / 6.0 * (k1w + 2 * k2w + 2 * k3w + k4w)
    return theta_next, omega_next


@numba.njit(cache=True)
def step(x: np.ndarray, u: float, p: np.ndarray, out: np.ndarray) -> None:
    """One sample: clip u, RK4 over Ts, wrap θ, saturate θ̇. Writes the next state to ``out``."""
    u = clip(u, -MAX_VOLTAGE, MAX_VOLTAGE)
    theta, omega = rk4(x[0], x[1], u, p, SAMPLE_TIME)
    vmax = p[10]
    out[0] = wrap_angle(theta)
    out[1] = clip(omega, -vmax, vmax)


@numba.njit(cache=True)
def step_batch_kernel(X: np.ndarray, U: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        step(X[i], U[i, 0], p, out[i])
    return out


def params_with(realism: Realism, rng: np.random.Generator | None = None, **overrides: float) -> np.ndarray:
    """The parameter vector for a plant with the given realism knobs and explicit overrides."""
    return PARAMETERS.vector(realism, rng, **overrides)


def energy(x: FloatArray, p: np.ndarray | None = None) -> float:
    """Mechanical energy ½ J θ̇² + m g l cos θ (zero potential at the horizontal)."""
    p = p if p is not None else params_with(Realism())
    return float(0.5 * p[6] * x[1] ** 2 + p[0] * p[1] * p[2] * math.cos(x[0]))


class PendulumEnv(PlantEnv):
    """Gymnasium environment of the DC-motor pendulum (see the module docstring)."""

    spec_: ClassVar[PlantSpec] = SPEC
    parameters = PARAMETERS
    steps_exactly = True
    metadata = {  # noqa: RUF012 (Gymnasium declares it an instance attribute)
        "render_modes": ["rgb_array"],
        "render_fps": 200,
    }

    def _advance(self, u: FloatArray) -> dict[str, Any]:
        out = np.empty(2)
        step(self._x, float(u[0]), self.params, out)
        limit = abs(out[1]) >= self.params[10]
        self._x = out
        return {"velocity_limit": bool(limit)}

    def _exact_step(self, x: FloatArray, u: FloatArray, out: FloatArray) -> None:
        step(x, float(u[0]), self.params, out)

    def _step_batch(self, X: FloatArray, U: FloatArray) -> FloatArray:
        return step_batch_kernel(X, U, self.params)
