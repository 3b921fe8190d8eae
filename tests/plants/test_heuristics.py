"""Heuristic controllers used around learning on the real rigs."""

from __future__ import annotations

import numpy as np

import plants
from plants.pendulum import PendulumReacher, random_excitation


def test_reacher_brings_the_pendulum_to_each_real_evaluation_state() -> None:
    spec = plants.spec("pendulum")
    assert spec.x0_eval_real is not None
    for target in spec.x0_eval_real:
        env = plants.make("pendulum")
        obs, _ = env.reset(options={"state": [-np.pi, 0.0]})
        reacher = PendulumReacher(target=(float(target[0]), float(target[1])))
        for _ in range(int(10 / spec.ts)):
            if reacher.reached(obs):
                break
            obs, *_ = env.step([reacher.action(obs)])
        assert reacher.reached(obs), f"did not reach {target.tolist()} (at {obs.tolist()})"


def test_random_excitation_is_bang_bang_with_a_sign_change() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        seq = random_excitation(rng, ts=0.005)
        assert set(np.abs(seq)) == {3.0}
        changes = np.count_nonzero(np.diff(seq))
        assert changes == 1
