"""The learners the paper's future work names: fitted Q-iteration with extra-trees (``fqi-trees``) and Q(λ)
updating its policy at the end of each trajectory (``q-batch-end``, footnote 5)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor

import plants
from learners import LearningSession, TrajectoryCollected, fqi, resolve, simulated
from learners.fqi import ForestQ, forest_q, pack


def test_the_packed_forest_predicts_what_scikit_learn_predicts() -> None:
    spec = plants.spec("manipulator")  # two action dimensions, four state dimensions
    rng = np.random.default_rng(0)
    X = rng.uniform(spec.state_low, spec.state_high, (400, 4))
    U = spec.actions[rng.integers(0, spec.n_actions, 400)]
    y = np.sin(X[:, 0]) + X[:, 1] * U[:, 0] - U[:, 1] ** 2
    model = ExtraTreesRegressor(n_estimators=7, min_samples_leaf=2, random_state=3).fit(np.hstack([X, U]), y)
    theta = pack(model)
    assert theta.shape[1] == 4 and int(theta[0, 0]) == 7
    probe = rng.uniform(spec.state_low, spec.state_high, (50, 4))
    got = forest_q(theta, probe, spec.actions)
    for a, action in enumerate(spec.actions):
        inputs = np.hstack([probe, np.repeat(action[None], 50, axis=0)])
        np.testing.assert_allclose(got[:, a], model.predict(inputs), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(fqi.q_of([theta], probe, spec.actions), got)  # one joint forest
    # a session stored before θ became the fit kept the packed forest itself: still read as its Q
    np.testing.assert_array_equal(ForestQ(spec).q_values(theta, probe), got)
    q = ForestQ(spec)
    np.testing.assert_array_equal(q.q_values(q.zeros(), probe), 0.0)  # no trees yet: Q = 0


def test_fqi_learns_the_pendulum_and_resumes_exactly_from_a_theta_it_refits() -> None:
    """Refits every 4 trajectories, warm-started; θ holds the last fit's inputs, targets and seed, and a
    session restored in a process that never fitted it (the cache emptied) grows the same forests again."""
    params = {"trajectories": 8, "eval_every": 4, "trees": 5, "fqi_every": 4, "fqi_iterations": 6}
    cfg = resolve("fqi-trees", "pendulum", params)
    session = LearningSession(simulated("pendulum"), "fqi-trees", cfg, seed=1)
    kept = []
    for _ in range(4):
        kept += [e.trajectory for e in session.step() if isinstance(e, TrajectoryCollected)]
    snap = session.snapshot()
    assert snap["theta"].shape == (fqi.HEADER + session.memory.size, 4)  # the fit, not the forest
    updates_at_4 = session.updates
    assert 1 <= updates_at_4 <= 6
    session.run()
    first, last = session.curve[0]["return"], session.curve[-1]["return"]
    assert last > first  # two refits of fitted Q-iteration already beat the zero Q-function
    assert updates_at_4 < session.updates <= 12
    fqi._FITTED.clear()  # as in another process
    resumed = LearningSession(simulated("pendulum"), "fqi-trees", cfg, seed=1)
    resumed.restore(snap, kept)
    resumed.run()
    np.testing.assert_array_equal(resumed.theta, session.theta)
    assert resumed.curve == session.curve


def test_a_compact_theta_fits_again_to_the_same_forests() -> None:
    spec = plants.spec("pendulum")
    rng = np.random.default_rng(5)
    x = rng.uniform(spec.state_low, spec.state_high, (600, 2))
    u = rng.integers(0, 3, 600)
    y = np.cos(x[:, 0]) * (u - 1.0)
    for joint in (False, True):
        fit = fqi.Fit(x=x, u_index=u, y=y, seed=11, joint=joint, trees=4, n_min=2)
        theta = fqi.compact(fit)
        forests = fqi.fit_forests(fit, spec.actions)
        fqi._FITTED.clear()
        again = fqi.forests_of(theta, 2, spec.actions)
        assert again is not None and len(again) == (1 if joint else 3)
        for a, b in zip(forests, again, strict=True):
            np.testing.assert_array_equal(a, b)
        q = fqi.q_of(again, x, spec.actions)
        if not joint:  # fully grown trees on distinct states reproduce their own targets
            np.testing.assert_allclose(q[np.arange(600), u], y, atol=1e-12)
    assert fqi.forests_of(fqi.EMPTY, 2, spec.actions) is None


def test_fqi_targets_stop_at_terminal_samples() -> None:
    """On the goalkeeper (episodic) a terminal sample's target is its reward alone: after one iteration from
    Q = 0 every target is r, so the fit predicts within the rewards' range."""
    cfg = resolve(
        "fqi-trees", "goalkeeper", {"trajectories": 3, "trees": 3, "fqi_every": 1, "fqi_iterations": 1}
    )
    session = LearningSession(simulated("goalkeeper"), "fqi-trees", cfg, seed=0)
    session.step()
    v = session.memory.view()
    q = session.approx.q_values(session.theta, v["x"])
    assert q.min() >= v["r"].min() - 1e-9 and q.max() <= v["r"].max() + 1e-9


def test_q_batch_end_holds_its_policy_along_a_trajectory() -> None:
    cfg = resolve("q-batch-end", "pendulum", {"trajectories": 3, "T": 50})
    session = LearningSession(simulated("pendulum"), "q-batch-end", cfg, seed=2)
    session.step()
    seen: list[np.ndarray] = []
    session.observer = lambda *_: seen.append(session.theta.copy())
    before = session.theta.copy()
    session.step()
    assert len(seen) == 50
    for theta in seen:  # the policy's θ did not move during the trial
        np.testing.assert_array_equal(theta, before)
    assert not np.array_equal(session.theta, before)  # it took the trial's updates at its end


def test_q_batch_end_makes_the_same_updates_as_q_lambda_on_one_trajectory() -> None:
    """Along the first trajectory both act the same way (ε = 1: every action random) and make the same online
    updates; only when the policy sees them differs. (λ = 0: with traces, Watkins' reset follows the greedy
    action of the policy's θ, which is what differs.)"""
    algorithms = ("q-lambda", "q-batch-end")
    thetas = []
    for algorithm in algorithms:
        cfg = resolve(algorithm, "pendulum", {"trajectories": 1, "T": 80, "epsilon0": 1.0, "lam": 0.0})
        session = LearningSession(simulated("pendulum"), algorithm, cfg, seed=5)
        session.step()
        thetas.append(session.theta)
    np.testing.assert_allclose(thetas[0], thetas[1], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("algorithm", ["fqi-trees", "q-batch-end"])
def test_new_algorithms_describe_their_settings(algorithm: str) -> None:
    from learners import describe

    names = {field["name"] for field in describe(algorithm, "pendulum")}
    assert {"T", "alpha", "trajectories"} <= names
    assert ("trees" in names) == (algorithm == "fqi-trees")
    assert ("lam" in names) == (algorithm == "q-batch-end")


def test_every_wrong_setting_is_reported_at_once() -> None:
    from learners.config import ConfigError

    with pytest.raises(ConfigError) as caught:
        resolve("er-q-samples", "pendulum", {"alpha": 5.0, "N": 0, "T": "abc", "no_such": 1}, strict=True)
    assert sorted(e.field for e in caught.value.errors) == ["N", "T", "alpha", "no_such"]
    with pytest.raises(ConfigError) as one:
        resolve("er-q-samples", "pendulum", {"N": 0})
    assert [e.field for e in one.value.errors] == ["N"] and one.value.field == "N"
