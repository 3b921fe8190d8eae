"""One 3D scene per plant, built from viser primitives, and how a state vector poses it."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import viser

Pose = Callable[[np.ndarray], None]
Camera = tuple[tuple[float, float, float], tuple[float, float, float]]
SCENES: dict[str, Callable[[viser.SceneApi], Pose]] = {}
"""The scenes the lab draws, by plant name; a plant without one gets ``generic``."""
CAMERAS: dict[str, Camera] = {}


def scene_of(
    plant: str, *, camera: Camera
) -> Callable[[Callable[[viser.SceneApi], Pose]], Callable[[viser.SceneApi], Pose]]:
    """Register a plant's scene and the camera that frames it (position, look-at)."""

    def register(build: Callable[[viser.SceneApi], Pose]) -> Callable[[viser.SceneApi], Pose]:
        SCENES[plant], CAMERAS[plant] = build, camera
        return build

    return register


def _about_y(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0)


def _about_z(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


# each framed so the plant fills most of the embedded view's height (issue 19, point 9: it looked small)
@scene_of("pendulum", camera=((0.0, -0.24, 0.03), (0.0, 0.0, -0.01)))
def pendulum(scene: viser.SceneApi) -> Pose:
    """The DC-motor disk and its weight in a vertical plane; θ = 0 up, the axis along y."""
    scene.add_box(
        "/plant/base", color=(90, 90, 100), dimensions=(0.03, 0.04, 0.12), position=(0.0, 0.035, -0.06)
    )
    rotor = scene.add_frame("/plant/rotor", show_axes=False)
    scene.add_cylinder(
        "/plant/rotor/disk",
        radius=0.05,
        height=0.008,
        color=(60, 110, 200),
        wxyz=(math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0),
    )
    scene.add_box(
        "/plant/rotor/rod",
        color=(200, 200, 200),
        dimensions=(0.006, 0.004, 0.042),
        position=(0.0, -0.006, 0.021),
    )
    scene.add_icosphere(
        "/plant/rotor/weight", radius=0.012, color=(230, 120, 20), position=(0.0, -0.006, 0.042)
    )

    def pose(x: np.ndarray) -> None:
        rotor.wxyz = _about_y(float(x[0]))

    return pose


@scene_of("manipulator", camera=((0.0, -1.15, 1.05), (0.0, 0.0, 0.0)))
def manipulator(scene: viser.SceneApi) -> Pose:
    """Two links of 0.4 m in the horizontal plane; θ2 relative to link 1."""
    scene.add_cylinder("/plant/shoulder", radius=0.04, height=0.06, color=(90, 90, 100))
    link1 = scene.add_frame("/plant/link1", show_axes=False)
    scene.add_box(
        "/plant/link1/body", color=(60, 110, 200), dimensions=(0.4, 0.05, 0.03), position=(0.2, 0.0, 0.0)
    )
    link2 = scene.add_frame("/plant/link1/link2", show_axes=False, position=(0.4, 0.0, 0.0))
    scene.add_cylinder("/plant/link1/link2/elbow", radius=0.03, height=0.05, color=(90, 90, 100))
    scene.add_box(
        "/plant/link1/link2/body",
        color=(230, 120, 20),
        dimensions=(0.4, 0.04, 0.025),
        position=(0.2, 0.0, 0.02),
    )

    def pose(x: np.ndarray) -> None:
        link1.wxyz = _about_z(float(x[0]))
        link2.wxyz = _about_z(float(x[2]))

    return pose


@scene_of("goalkeeper", camera=((0.0, -0.6, 0.5), (0.0, 0.4, 0.0)))
def goalkeeper(scene: viser.SceneApi) -> Pose:
    """Goal, the 0.2 m main arm, the 0.05 m camera arm held facing the field, and the camera's line of
    sight to the ball (θ_b); y points into the field, as in plants/goalkeeper.py."""
    scene.add_box(
        "/plant/field", color=(40, 125, 45), dimensions=(1.6, 2.4, 0.002), position=(0.0, 1.0, -0.001)
    )
    scene.add_box(
        "/plant/goal_line", color=(240, 240, 240), dimensions=(0.4, 0.01, 0.003), position=(0.0, 0.0, 0.0)
    )
    for side in (-1, 1):
        scene.add_box(
            f"/plant/post{side}",
            color=(240, 240, 240),
            dimensions=(0.02, 0.02, 0.1),
            position=(0.2 * side, 0.0, 0.05),
        )
    arm = scene.add_frame("/plant/arm", show_axes=False)
    scene.add_box(
        "/plant/arm/body", color=(60, 110, 200), dimensions=(0.024, 0.2, 0.03), position=(0.0, 0.1, 0.015)
    )
    tip = scene.add_frame("/plant/arm/tip", show_axes=False, position=(0.0, 0.2, 0.0))
    scene.add_box(
        "/plant/arm/tip/camera_arm",
        color=(230, 120, 20),
        dimensions=(0.02, 0.05, 0.02),
        position=(0.0, 0.025, 0.05),
    )
    scene.add_box(
        "/plant/arm/tip/camera", color=(30, 30, 30), dimensions=(0.03, 0.02, 0.02), position=(0.0, 0.05, 0.07)
    )
    sight = scene.add_frame("/plant/arm/tip/sight", show_axes=False, position=(0.0, 0.05, 0.07))
    scene.add_line_segments(
        "/plant/arm/tip/sight/ray",
        points=np.array([[[0.0, 0.0, 0.0], [0.0, 2.0, -0.05]]]),
        colors=(255, 212, 0),
        thickness=0.006,
    )

    def pose(x: np.ndarray) -> None:
        theta_b, theta1 = float(x[0]), float(x[1])
        arm.wxyz = _about_z(-theta1)  # θ1 > 0 moves the tip to +x
        tip.wxyz = _about_z(theta1)  # θ2 = −θ1: the camera faces the field
        sight.wxyz = _about_z(-theta_b)

    return pose


GENERIC_CAMERA = ((0.0, -1.4, 0.45), (0.0, 0.0, 0.45))


def generic(low: np.ndarray, high: np.ndarray) -> Callable[[viser.SceneApi], Pose]:
    """The scene of a plant that brought none: a rail per state dimension (stacked upwards) and a bead on it
    at the state's place between the dimension's bounds."""

    def build(scene: viser.SceneApi) -> Pose:
        beads = []
        for i in range(len(low)):
            z = 0.1 + 0.15 * i
            scene.add_box(
                f"/plant/rail{i}", color=(180, 180, 190), dimensions=(1.0, 0.01, 0.01), position=(0.0, 0.0, z)
            )
            beads.append(
                scene.add_icosphere(
                    f"/plant/bead{i}", radius=0.03, color=(60, 120, 220), position=(0.0, 0.0, z)
                )
            )

        def pose(x: np.ndarray) -> None:
            span = np.where(high > low, high - low, 1.0)
            where = np.clip((np.asarray(x, dtype=np.float64) - low) / span, 0.0, 1.0) - 0.5
            for i, bead in enumerate(beads):
                bead.position = (float(where[i]), 0.0, 0.1 + 0.15 * i)

        return pose

    return build
