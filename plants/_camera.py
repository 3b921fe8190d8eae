"""The goalkeeper's camera: a pinhole render of the ball over the field, and ball detection in the frame.

Rendering is anti-aliased (pixel coverage of the ball's disk) and motion-blurred over the exposure, then
sensor noise is added; detection thresholds the frame's "orangeness" (R − G) and takes the weighted
centroid, so the measured ball angle carries the quantisation, blur and noise that a real camera gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

FIELD_RGB = (40.0, 125.0, 45.0)
BALL_RGB = (255.0, 120.0, 0.0)
SKY_RGB = (200.0, 200.0, 210.0)


@dataclass(frozen=True, kw_only=True)
class Camera:
    """Pinhole camera looking along +y (forward), mounted on the camera arm."""

    width: int = 160
    """Frame width, pixels."""
    height: int = 120
    """Frame height, pixels."""
    hfov: float = math.pi / 2
    """Horizontal field of view, rad."""
    mount_height: float = 0.07
    """Height of the optical centre above the field, m."""
    exposure: float = 0.01
    """Exposure time over which the ball's motion blurs, s."""
    pixel_noise: float = 2.0
    """Standard deviation of sensor noise, in 0–255 intensity units."""

    @property
    def focal_px(self) -> float:
        return (self.width / 2) / math.tan(self.hfov / 2)


@numba.njit(cache=True)
def _render(
    width: int,
    height: int,
    focal: float,
    positions: np.ndarray,  # (S, 3) ball centre in camera coordinates (right, forward, up) over the exposure
    radius: float,
    horizon_v: float,
) -> np.ndarray:
    frame = np.empty((height, width, 3), dtype=np.float64)
    for v in range(height):
        base = SKY_RGB if v + 0.5 < horizon_v else FIELD_RGB
        for u in range(width):
            frame[v, u, 0] = base[0]
            frame[v, u, 1] = base[1]
            frame[v, u, 2] = base[2]
    n = positions.shape[0]
    weight = 1.0 / n
    for s in range(n):
        X, Y, Z = positions[s, 0], positions[s, 1], positions[s, 2]
        if radius >= Y:
            continue
        uc = width / 2 + focal * X / Y
        vc = height / 2 - focal * Z / Y
        rp = focal * radius / Y
        u0 = max(int(uc - rp - 2), 0)
        u1 = min(int(uc + rp + 2), width - 1)
        v0 = max(int(vc - rp - 2), 0)
        v1 = min(int(vc + rp + 2), height - 1)
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                dist = math.hypot(u + 0.5 - uc, v + 0.5 - vc)
                cover = min(max(rp + 0.5 - dist, 0.0), 1.0) * weight
                if cover > 0.0:
                    for c in range(3):
                        frame[v, u, c] += cover * (BALL_RGB[c] - frame[v, u, c])
    return frame


def render(
    camera: Camera, ball_positions: np.ndarray, ball_radius: float, rng: np.random.Generator | None
) -> np.ndarray:
    """An RGB uint8 frame (H, W, 3) of the ball seen from the camera; positions are camera-relative."""
    frame = _render(
        camera.width,
        camera.height,
        camera.focal_px,
        np.ascontiguousarray(ball_positions, dtype=np.float64),
        ball_radius,
        camera.height / 2.0,
    )
    if rng is not None and camera.pixel_noise > 0:
        frame = frame + rng.normal(0.0, camera.pixel_noise, frame.shape)
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8)


@numba.njit(cache=True)
def _centroid(frame: np.ndarray, threshold: float) -> tuple[float, float, float]:
    total = 0.0
    su = 0.0
    sv = 0.0
    for v in range(frame.shape[0]):
        for u in range(frame.shape[1]):
            score = float(frame[v, u, 0]) - float(frame[v, u, 1]) - threshold
            if score > 0.0:
                total += score
                su += score * (u + 0.5)
                sv += score * (v + 0.5)
    if total <= 0.0:
        return -1.0, -1.0, 0.0
    return su / total, sv / total, total


def detect_ball(
    frame: np.ndarray, camera: Camera, threshold: float = 30.0
) -> tuple[float, float, float] | None:
    """Ball bearing θ_b (rad, positive to the right) and the detected centroid's pixel column and row in the
    frame, or None if not seen."""
    u, v, mass = _centroid(frame, threshold)
    if mass <= 0.0:
        return None
    return math.atan((u - camera.width / 2) / camera.focal_px), u, v
