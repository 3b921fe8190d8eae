"""Hand-written controllers the paper uses around learning: reaching evaluation states on the real
pendulum, random ±u_max excitation for its learning trials, and the goalkeeper's easy-mission guide."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plants import pendulum
from plants.spec import FloatArray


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
        u_max = pendulum.MAX_VOLTAGE
        e_target = pendulum.energy(np.asarray(self.target))
        e = pendulum.energy(x)
        velocity = float(x[1])
        if self.target[1] == 0.0:
            direction = math.copysign(1.0, velocity) if abs(velocity) > 1e-3 else 1.0
            return float(np.clip(self.gain * (e_target - e) * direction, -u_max, u_max))
        # A target that rotates: pump only along the wanted sense, brake rotation the other way.
        wanted = math.copysign(1.0, self.target[1])
        over_the_top = e > pendulum.energy(np.zeros(2))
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


@dataclass(frozen=True, kw_only=True)
class GoalkeeperGuide:
    """The heuristic that leads the first phase of an easy mission: turn the arm towards the ball."""

    gain: float = 3.0
    """Torque per rad of ball angle, Nm/rad."""
    max_torque: float = 0.3
    """Torque limit, Nm."""

    def action(self, x: FloatArray) -> float:
        return float(np.clip(self.gain * x[0], -self.max_torque, self.max_torque))
