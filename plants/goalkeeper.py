"""Robotic soccer goalkeeper with a camera (Adam, Buşoniu & Babuška, Section IV-C).

A fixed robot arm in front of a goal must catch balls shot at it, seeing them only through a camera at
25 frames/s on a short camera arm. The main arm (0.2 m, angle θ1 from straight ahead) pivots at the centre
of the goal line; the camera arm (0.05 m) is held at θ2 = −θ1 by a fast inner loop so the camera always
faces the field. The learner sees the reduced state x̃ = [θ_b, θ1] and chooses τ1.

The paper gives the arm lengths, the frame rate, the shot duration (~1 s, ~25 samples), the reward,
γ, the RBF grid and the learning settings. Everything else is not public and is chosen here at small-size
robot-soccer scale; all of it is a constructor parameter:

| parameter        | value          | unit   | meaning                                              |
|------------------|----------------|--------|------------------------------------------------------|
| arm_length       | 0.2            | m      | main arm (paper)                                     |
| camera_arm       | 0.05           | m      | camera arm (paper)                                   |
| goal_half_width  | 0.2            | m      | the arm reaches both posts                           |
| arm_inertia      | 0.003          | kg m²  | arm + camera assembly about the pivot                |
| arm_damping      | 0.06           | Nms/rad| viscous + back-EMF damping (time constant 50 ms)     |
| max_torque       | 0.3            | Nm     | |τ1| limit; top speed τ/b = 5 rad/s                 |
| arm_half_width   | 0.012          | m      | half thickness of the arm, for contact              |
| ball_radius      | 0.0215         | m      | golf ball, as in the small-size league              |
| shot_distance    | [1.8, 2.2]     | m      | start distance of a shot from the goal line          |
| shot_lateral     | [−0.6, 0.6]    | m      | start position across the field                      |
| shot_duration    | [0.9, 1.1]     | s      | time the ball needs to reach the goal line           |
| eval_target      | 0.12           | m      | where an evaluation shot crosses the goal line       |
| camera           | 160×120, 90°   |        | pinhole, 7 cm above the field, 10 ms exposure blur   |

Ball angle θ_b is **measured from the rendered frame** (``plants._camera.detect_ball``); where the ball is
not in view the last measurement is held and ``info["ball_visible"]`` is False; ``info["ball_pixel"]`` is
where in the frame the detector found it (fractions of width and height), None when not seen.

## Observation (reduced state)
| index | name    | unit | range        | bound     |
|-------|---------|------|--------------|-----------|
| 0     | θ_b     | rad  | [−π/4, π/4]  | saturates (half field of view) |
| 1     | θ1      | rad  | [−π/2, π/2]  | saturates (mechanical stops)   |

``info["full_state"]`` is the paper's 8-dimensional state [θ1, θ̇1, θ2, θ̇2, θ_b, θ̇_b, d_b, ḋ_b] (true
values); ``info["frame"]`` is the RGB frame (H, W, 3) uint8.

## Action
| index | name | unit | range          | discrete set (chosen here) |
|-------|------|------|----------------|----------------------------|
| 0     | τ1   | Nm   | [−0.3, 0.3]    | {−0.3, 0, 0.3}             |

## Reward
r = −x̃ᵀ diag(1, 0.01) x̃ (current reduced state), γ = 0.8.

## Episodes
A shot ends (terminated) when the ball touches the arm (``outcome = "caught"``) or crosses the goal line
(``"goal"`` between the posts, ``"wide"`` outside). Learning shots: θ1 uniform in [−0.5, 0.5] rad, the ball
from a random start to a random point of the goal mouth. ``reset(options={"shot": {...}})`` fixes a shot:
``start`` [x, y] m, ``target`` x on the goal line m, ``duration`` s, and optionally ``theta1``.
``options={"state": [θ_b, θ1]}`` (the evaluation shots of X0) places the arm at θ1 and the ball at 2 m range
at bearing θ_b, shot in 1 s to 0.12 m from the goal centre on its own side (+0.12 m for θ_b = 0): a shot
at the centre would hit the arm's pivot whatever the policy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numba
import numpy as np

from plants._camera import Camera, detect_ball, render
from plants._env import PlantEnv, Realism, check_vector
from plants.spec import FloatArray, PlantSpec, arr

PI = math.pi
SAMPLE_TIME = 0.04
SUBSTEPS = 10
HALF_FOV = PI / 4
ARM_LIMIT = PI / 2
MAX_TORQUE = 0.3


@dataclass(frozen=True, kw_only=True)
class GoalkeeperGuide:
    """The heuristic that leads the first phase of an easy mission: turn the arm towards the ball."""

    gain: float = 3.0
    """Torque per rad of ball angle, Nm/rad."""
    max_torque: float = 0.3
    """Torque limit, Nm."""

    def action(self, x: FloatArray) -> float:
        return float(np.clip(self.gain * x[0], -self.max_torque, self.max_torque))


SPEC = PlantSpec(
    name="goalkeeper",
    title="Robotic soccer goalkeeper with a camera",
    state_names=("theta_b", "theta1"),
    state_units=("rad", "rad"),
    state_low=arr(-HALF_FOV, -ARM_LIMIT),
    state_high=arr(HALF_FOV, ARM_LIMIT),
    wraps=(False, False),
    action_names=("tau1",),
    action_units=("Nm",),
    action_low=arr(-MAX_TORQUE),
    action_high=arr(MAX_TORQUE),
    actions=np.array([[-MAX_TORQUE], [0.0], [MAX_TORQUE]]),
    ts=SAMPLE_TIME,
    gamma=0.8,
    trial_steps=40,
    reward_state_weights=arr(1.0, 0.01),
    reward_action_weights=arr(0.0),
    x0_eval=np.array([[b, a] for b in (-0.3, -0.1, 0.0, 0.1, 0.3) for a in (-0.4, 0.0, 0.4)]),
    rbf_points=(4, 4),
    episodic=True,
    easy_mission_guide=GoalkeeperGuide(),
    has_camera=True,
    source="Adam, Buşoniu, Babuška, Section IV-C; geometry and motor chosen here (see plants/goalkeeper.py)",
    # the paper's settings (Section IV-C)
    defaults={
        "T": 40,
        "alpha": 0.2,
        "N": 10,
        "trajectories": 50,
        "exploration": "softmax",
        "temperature": 0.5,
        "temperature_decay": 0.95,
        "beta": 0.5,
        # 0.08 s of guidance less per shot at 25 frames/s = 2 samples; all 25 samples guided at first
        "easy_mission_steps": 25,
        "easy_mission_shrink": 2,
        "eval_every": 5,
    },
    extra={"arm_length": 0.2, "camera_arm": 0.05, "goal_half_width": 0.2, "frame": [160, 120]},
)


@dataclass(frozen=True, kw_only=True)
class Geometry:
    arm_length: float = 0.2
    camera_arm: float = 0.05
    goal_half_width: float = 0.2
    arm_inertia: float = 0.003
    arm_damping: float = 0.06
    arm_half_width: float = 0.012
    ball_radius: float = 0.0215
    shot_distance: tuple[float, float] = (1.8, 2.2)
    shot_lateral: tuple[float, float] = (-0.6, 0.6)
    shot_duration: tuple[float, float] = (0.9, 1.1)
    eval_target: float = 0.12
    """Where an evaluation shot crosses the goal line, m from the centre, on the side of the ball's start
    (the centre itself would be the arm's pivot: caught whatever the arm does)."""


@numba.njit(cache=True)
def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    dx, dy = bx - ax, by - ay
    t = ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


@numba.njit(cache=True)
def advance(
    arm: np.ndarray,  # [θ1, θ̇1]
    ball: np.ndarray,  # [x, y, vx, vy]
    tau: float,
    g: np.ndarray,  # [L, Lc, inertia, damping, contact, coulomb, stiction]
    h: float,
    substeps: int,
) -> int:
    """Advance arm and ball over one sample. Returns 1 if the ball touched the arm, 2 if it crossed the
    goal line, 0 otherwise. Arm: J θ̈ = τ − b θ̇ − friction, with hard stops at ±π/2."""
    for _ in range(substeps):
        th, w = arm[0], arm[1]
        fr = -math.copysign(g[5], w) if abs(w) > 1e-6 else 0.0
        if abs(w) <= 1e-6 and abs(tau) <= g[6]:
            acc = 0.0
        else:
            acc = (tau - g[3] * w + fr) / g[2]
        # semi-implicit Euler on the arm is exact enough at 4 ms and keeps the hard stop simple
        w = w + h * acc
        th = th + h * w
        if th > ARM_LIMIT:
            th, w = ARM_LIMIT, 0.0
        elif th < -ARM_LIMIT:
            th, w = -ARM_LIMIT, 0.0
        arm[0], arm[1] = th, w
        ball[0] += h * ball[2]
        ball[1] += h * ball[3]
        tipx, tipy = g[0] * math.sin(th), g[0] * math.cos(th)
        d1 = _segment_distance(ball[0], ball[1], 0.0, 0.0, tipx, tipy)
        d2 = _segment_distance(ball[0], ball[1], tipx, tipy, tipx, tipy + g[1])
        if min(d1, d2) <= g[4]:
            return 1
        if ball[1] <= 0.0:
            return 2
    return 0


class GoalkeeperEnv(PlantEnv):
    """Gymnasium environment of the camera goalkeeper (see the module docstring)."""

    spec_: ClassVar[PlantSpec] = SPEC
    metadata = {  # noqa: RUF012 (Gymnasium declares it an instance attribute)
        "render_modes": ["rgb_array"],
        "render_fps": 25,
    }
    reset_options: ClassVar[frozenset[str]] = frozenset({"state", "shot"})

    def __init__(
        self,
        *,
        realism: Realism | None = None,
        render_mode: str | None = None,
        geometry: Geometry | None = None,
        camera: Camera | None = None,
    ) -> None:
        super().__init__(realism=realism, render_mode=render_mode)
        self.geometry = geometry or Geometry()
        self.camera = camera or Camera()
        gm = self.geometry
        self._g = np.array(
            [
                gm.arm_length,
                gm.camera_arm,
                gm.arm_inertia,
                gm.arm_damping,
                gm.ball_radius + gm.arm_half_width,
                self.realism.coulomb_friction,
                max(self.realism.stiction, self.realism.coulomb_friction),
            ]
        )
        self._arm = np.zeros(2)
        self._ball = np.zeros(4)
        self._theta_b = 0.0
        self._visible = True
        self._ball_pixel: tuple[float, float] | None = None
        self._frame = np.zeros((self.camera.height, self.camera.width, 3), dtype=np.uint8)
        self._outcome: str | None = None

    # --- geometry ----------------------------------------------------------------------------------
    def camera_position(self) -> tuple[float, float]:
        th = self._arm[0]
        gm = self.geometry
        return gm.arm_length * math.sin(th), gm.arm_length * math.cos(th) + gm.camera_arm

    def true_ball_angle(self) -> float:
        cx, cy = self.camera_position()
        return math.atan2(self._ball[0] - cx, self._ball[1] - cy)

    def _full_state_dim(self) -> int:
        return 8

    def _full_state(self) -> FloatArray:
        cx, cy = self.camera_position()
        rx, ry = self._ball[0] - cx, self._ball[1] - cy
        th, w = self._arm
        # the camera moves with the arm tip: relative velocity of the ball seen from the camera
        cvx = self.geometry.arm_length * math.cos(th) * w
        cvy = -self.geometry.arm_length * math.sin(th) * w
        vx, vy = self._ball[2] - cvx, self._ball[3] - cvy
        d = math.hypot(rx, ry)
        theta_b = math.atan2(rx, ry)
        theta_b_dot = (ry * vx - rx * vy) / (d * d) if d > 0 else 0.0
        d_dot = (rx * vx + ry * vy) / d if d > 0 else 0.0
        return np.array([th, w, -th, -w, theta_b, theta_b_dot, d, d_dot])

    # --- trials ------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        options = dict(options or {})
        unknown = set(options) - self.reset_options
        if unknown:
            raise ValueError(
                f"options: unknown keys {sorted(unknown)}; allowed: {sorted(self.reset_options)}"
            )
        self._shot = options.pop("shot", None)
        obs, info = super().reset(seed=seed, options=options)
        info["frame"] = self._frame
        info["ball_visible"] = self._visible
        info["ball_pixel"] = self._ball_pixel
        return obs, info

    def _initial_state(self, state: FloatArray | None) -> FloatArray:
        gm = self.geometry
        rng = self.np_random
        shot = self._shot
        if state is not None:
            theta_b = float(np.clip(state[0], -HALF_FOV, HALF_FOV))
            theta1 = float(np.clip(state[1], -ARM_LIMIT, ARM_LIMIT))
            self._arm = np.array([theta1, 0.0])
            cx, cy = self.camera_position()
            start = (cx + 2.0 * math.sin(theta_b), cy + 2.0 * math.cos(theta_b))
            target, duration = (-gm.eval_target if theta_b < 0 else gm.eval_target), 1.0
        elif shot is not None:
            if not isinstance(shot, dict):
                raise ValueError('options["shot"]: expected a dict with start, target, duration')
            unknown = set(shot) - {"start", "target", "duration", "theta1"}
            if unknown:
                raise ValueError(f'options["shot"]: unknown keys {sorted(unknown)}')
            start_v = check_vector('options["shot"]["start"]', shot.get("start", [0.0, 2.0]), 2)
            start = (float(start_v[0]), float(start_v[1]))
            target = float(check_vector('options["shot"]["target"]', shot.get("target", 0.0), 1)[0])
            duration = float(check_vector('options["shot"]["duration"]', shot.get("duration", 1.0), 1)[0])
            if start[1] <= gm.arm_length + gm.camera_arm or duration <= 0:
                raise ValueError('options["shot"]: start must lie beyond the arm and duration be > 0')
            theta1 = float(check_vector('options["shot"]["theta1"]', shot.get("theta1", 0.0), 1)[0])
            self._arm = np.array([float(np.clip(theta1, -ARM_LIMIT, ARM_LIMIT)), 0.0])
        else:
            self._arm = np.array([rng.uniform(-0.5, 0.5), 0.0])
            start = (rng.uniform(*gm.shot_lateral), rng.uniform(*gm.shot_distance))
            target = rng.uniform(-0.9, 0.9) * gm.goal_half_width
            duration = rng.uniform(*gm.shot_duration)
        vx = (target - start[0]) / duration
        vy = -start[1] / duration
        self._ball = np.array([start[0], start[1], vx, vy])
        self._outcome = None
        self._theta_b = self.true_ball_angle()
        self._visible = True
        return self._full_state()

    def _advance(self, u: FloatArray) -> dict[str, Any]:
        event = advance(self._arm, self._ball, float(u[0]), self._g, SAMPLE_TIME / SUBSTEPS, SUBSTEPS)
        if event == 1:
            self._outcome = "caught"
        elif event == 2:
            self._outcome = "goal" if abs(self._ball[0]) <= self.geometry.goal_half_width else "wide"
        self._x = self._full_state()
        return {}

    def _observe_true(self) -> FloatArray:
        # The observation is measured from the frame; sensor noise lives in the pixels, not here.
        self._frame = self._render_frame()
        seen = detect_ball(self._frame, self.camera)
        self._visible = seen is not None
        # where in the frame the detector found the ball, as fractions of its width and height
        self._ball_pixel = (
            None if seen is None else (seen[1] / self.camera.width, seen[2] / self.camera.height)
        )
        if seen is not None:
            self._theta_b = seen[0]
        return np.array([self._theta_b, self._arm[0]])

    def _measure(self) -> FloatArray:
        return self.wrap_and_bound(self._observe_true())

    def _render_frame(self) -> np.ndarray:
        cx, cy = self.camera_position()
        exposure = self.camera.exposure
        steps = np.linspace(-exposure, 0.0, 4)
        positions = np.stack(
            [
                self._ball[0] + steps * self._ball[2] - cx,
                self._ball[1] + steps * self._ball[3] - cy,
                np.full(4, self.geometry.ball_radius - self.camera.mount_height),
            ],
            axis=1,
        )
        return render(self.camera, positions, self.geometry.ball_radius, self.np_random)

    def _done(self) -> tuple[bool, dict[str, Any]]:
        return self._outcome is not None, {
            "outcome": self._outcome,
            "frame": self._frame,
            "ball_visible": self._visible,
            "ball_pixel": self._ball_pixel,
            "true_theta_b": self.true_ball_angle(),
        }

    def render(self) -> np.ndarray:
        return self._frame.copy()

    def _exact_step(self, x: FloatArray, u: FloatArray, out: FloatArray) -> None:
        raise ValueError(
            "goalkeeper: the reduced state [θ_b, θ1] does not determine the next state (the ball's "
            "position and speed are hidden), so exact stepping from reduced states is not defined"
        )
