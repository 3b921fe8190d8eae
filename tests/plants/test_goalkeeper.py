"""The camera goalkeeper: catches, misses, and the ball angle measured from rendered frames."""

from __future__ import annotations

import numpy as np

import plants
from plants.goalkeeper import GoalkeeperGuide


def run_shot(shot: dict[str, object], controller: GoalkeeperGuide | None, seed: int = 0) -> dict[str, object]:
    env = plants.make("goalkeeper")
    obs, info = env.reset(seed=seed, options={"shot": shot})
    for _ in range(60):
        tau = 0.0 if controller is None else controller.action(obs)
        obs, _, terminated, _, info = env.step([tau])
        if terminated:
            return info
    raise AssertionError("shot did not end")


def test_straight_shot_with_tracking_arm_is_caught() -> None:
    info = run_shot({"start": [0.0, 2.0], "target": 0.0, "duration": 1.0}, GoalkeeperGuide())
    assert info["outcome"] == "caught"


def test_angled_shot_with_tracking_arm_is_caught() -> None:
    info = run_shot({"start": [-0.4, 2.0], "target": 0.1, "duration": 1.0}, GoalkeeperGuide())
    assert info["outcome"] == "caught"


def test_motionless_arm_misses_a_corner_shot() -> None:
    info = run_shot({"start": [0.3, 2.0], "target": 0.18, "duration": 1.0}, None)
    assert info["outcome"] == "goal"


def test_wide_shot_is_reported_wide() -> None:
    info = run_shot({"start": [0.6, 2.0], "target": 0.5, "duration": 1.0}, None)
    assert info["outcome"] == "wide"


def test_frame_is_rgb_and_shows_the_ball() -> None:
    env = plants.make("goalkeeper")
    _, info = env.reset(seed=0, options={"shot": {"start": [0.0, 1.0]}})
    frame = info["frame"]
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    orange = (frame[..., 0].astype(int) - frame[..., 1].astype(int)) > 60
    assert orange.sum() >= 3
    assert np.array_equal(env.render(), frame)


def test_the_detected_ball_pixel_lies_on_the_ball_below_the_horizon() -> None:
    # the dashboard's marker goes where the detector found the ball (issue 19, point 5: it sat at the horizon)
    env = plants.make("goalkeeper")
    for seed, start in enumerate(([0.0, 1.0], [0.3, 1.5], [-0.4, 2.0])):
        _, info = env.reset(seed=seed, options={"shot": {"start": start}})
        assert info["ball_visible"]
        fu, fv = info["ball_pixel"]
        frame = info["frame"].astype(int)
        u, v = int(fu * frame.shape[1]), int(fv * frame.shape[0])
        assert v > frame.shape[0] / 2  # the ball rolls on the field: below the horizon
        patch = frame[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
        assert ((patch[..., 0] - patch[..., 1]) > 30).any(), (seed, u, v)
    # a ball out of view: not seen, and no pixel
    _, info = env.reset(seed=9, options={"shot": {"start": [3.0, 0.5]}})
    assert not info["ball_visible"] and info["ball_pixel"] is None


def test_measured_ball_angle_agrees_with_truth_within_stated_noise() -> None:
    # Stated noise: with the ball in view and beyond 0.5 m, |θ_b measured − true| ≤ 0.03 rad (2.4 px) and
    # RMS ≤ 0.01 rad; closer in, motion blur and the ball's size in the frame make it larger.
    env = plants.make("goalkeeper")
    errors = []
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        for _ in range(40):
            obs, _, terminated, _, info = env.step([GoalkeeperGuide().action(obs)])
            if terminated:
                break
            if (
                info["ball_visible"]
                and info["full_state"][6] > 0.5
                and abs(info["true_theta_b"]) < np.pi / 4 - 0.05
            ):
                errors.append(obs[0] - info["true_theta_b"])
    errors_arr = np.abs(np.array(errors))
    assert len(errors_arr) > 200
    assert errors_arr.max() <= 0.03
    assert np.sqrt(np.mean(errors_arr**2)) <= 0.01
    assert errors_arr.max() > 0  # it is a measurement, not the simulator's value


def test_observation_is_reduced_and_full_state_is_in_info() -> None:
    env = plants.make("goalkeeper")
    obs, info = env.reset(seed=2)
    assert obs.shape == (2,)
    assert info["full_state"].shape == (8,)
    assert info["full_state"][0] == obs[1]
    assert info["full_state"][2] == -obs[1]  # camera arm held at θ2 = −θ1


def test_the_evaluation_shots_tell_a_tracking_arm_from_an_idle_one() -> None:
    # X0's shots cross the goal: an arm that does nothing (or pushes one way) lets some in; tracking saves all
    spec = plants.spec("goalkeeper")
    guide = GoalkeeperGuide()

    def caught(policy: object) -> int:
        env = plants.make("goalkeeper")
        total = 0
        for x0 in spec.x0_eval:
            obs, _ = env.reset(seed=0, options={"state": x0.tolist()})
            info: dict[str, object] = {}
            for _ in range(spec.trial_steps):
                obs, _, terminated, _, info = env.step(np.array([policy(obs)]))  # type: ignore[operator]
                if terminated:
                    break
            total += info.get("outcome") == "caught"
        return total

    n = len(spec.x0_eval)
    assert caught(guide.action) == n
    assert caught(lambda _obs: 0.0) < n
    assert caught(lambda _obs: -0.3) < n  # θ = 0's greedy choice: the first action, always
