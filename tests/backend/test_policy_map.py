"""The policy map service: every action component, the discrete set, names, units and the fixed state."""

from __future__ import annotations

import numpy as np
import pytest

import plants
from backend.services.policy_map import policy_map
from learners.qfunction import q_function


def test_a_manipulator_map_has_both_torques_over_the_chosen_dimensions() -> None:
    spec = plants.spec("manipulator")
    q = q_function(spec, "er-q-samples", {})
    theta = np.random.default_rng(4).normal(size=q.zeros().shape)
    fixed = [0.3, 0.0, -0.2, 0.5]
    out = policy_map("manipulator", theta, q=q, dims=(0, 2), resolution=9, fixed=fixed)
    assert out["names"] == ["theta1", "theta2"] and out["units"] == ["rad", "rad"]
    assert out["fixed"] == fixed and out["action_names"] == ["tau1", "tau2"]
    assert out["action_units"] == ["Nm", "Nm"] and out["action_set"] == spec.actions.tolist()
    tau1, tau2 = (np.array(a) for a in out["actions"])
    assert tau1.shape == tau2.shape == (9, 9) and out["action"] == out["actions"][0]
    # each cell's pair of torques is the discrete action its index names, at the grid's state
    index = np.array(out["action_index"])
    assert np.array_equal(np.stack([tau1, tau2], axis=-1), spec.actions[index])
    x = np.array(fixed)
    x[0], x[2] = out["x"][4], out["y"][7]
    assert index[4, 7] == int(np.argmax(q.q_values(theta, x[None])[0]))
    assert {tuple(a) for a in spec.actions[index.ravel()]} <= {tuple(a) for a in out["action_set"]}


@pytest.mark.parametrize(
    ("dims", "fixed", "message"),
    [
        ((0, 0), None, "two different"),
        ((0, 4), None, "two different"),
        ((0, 1), [0.0, float("nan")], "finite"),
    ],
)
def test_a_map_refuses_wrong_dimensions_and_fixed_values(
    dims: tuple[int, int], fixed: list[float] | None, message: str
) -> None:
    spec = plants.spec("pendulum")
    q = q_function(spec, "er-q-samples", {})
    with pytest.raises(ValueError, match=message):
        policy_map("pendulum", q.zeros(), q=q, dims=dims, resolution=5, fixed=fixed)
