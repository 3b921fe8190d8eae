"""The Algorithm-1 loop: learning improves, runs are deterministic and resumable, bad settings are refused."""

from __future__ import annotations

import numpy as np
import pytest

from learners import ALGORITHMS, LearningSession, resolve, simulated
from learners.baselines import BASELINES
from learners.evaluation import horizon
from learners.events import TrajectoryCollected, TrialFaulted
from learners.plant import Plant


def test_horizon_leaves_a_tail_below_a_thousandth() -> None:
    for gamma in (0.98, 0.8):
        H = horizon(gamma)
        assert gamma**H <= 1e-3 < gamma ** (H - 1)


@pytest.mark.parametrize("algorithm", [a for a in ALGORITHMS if a not in BASELINES])
def test_a_short_run_improves_over_theta_zero(algorithm: str) -> None:
    """The paper's learners, in 20 trajectories (the deep baselines learn slower: tests/learners/test_baselines.py)."""
    cfg = resolve(algorithm, "pendulum", {"trajectories": 20, "eval_every": 20})
    session = LearningSession(simulated("pendulum"), algorithm, cfg, seed=1)
    curve = session.run()
    assert curve[0]["l"] == 0 and curve[-1]["l"] == 20
    assert curve[-1]["interaction_time"] == pytest.approx(20 * 300 * 0.005)
    if algorithm != "q-lambda":  # the paper: Q(λ) may diverge; that is shown, not asserted away
        assert curve[-1]["return"] > curve[0]["return"] + 300


def test_deterministic_for_a_seed() -> None:
    def run() -> np.ndarray:
        s = LearningSession(
            simulated("pendulum"),
            "er-sarsa-samples",
            resolve("er-sarsa-samples", "pendulum", {"trajectories": 5}),
            seed=3,
        )
        s.run()
        return s.theta.copy()

    np.testing.assert_array_equal(run(), run())


def test_resume_from_snapshot_and_samples_is_bit_exact() -> None:
    cfg = resolve("er-q-trajectories", "pendulum", {"trajectories": 8, "eval_every": 4})
    full = LearningSession(simulated("pendulum"), "er-q-trajectories", cfg, seed=7)
    full.run()
    first = LearningSession(simulated("pendulum"), "er-q-trajectories", cfg, seed=7)
    trajectories = []
    for _ in range(5):
        for event in first.step():
            if isinstance(event, TrajectoryCollected):
                trajectories.append(event.trajectory)
    snap = first.snapshot()
    resumed = LearningSession(simulated("pendulum"), "er-q-trajectories", cfg, seed=7)
    resumed.restore(snap, trajectories)
    resumed.run()
    np.testing.assert_array_equal(resumed.theta, full.theta)
    assert resumed.curve == full.curve


def test_goalkeeper_with_easy_missions_runs_episodic_shots() -> None:
    cfg = resolve("er-sarsa-samples", "goalkeeper", {"trajectories": 6})
    session = LearningSession(simulated("goalkeeper"), "er-sarsa-samples", cfg, seed=0)
    outcomes = []
    for _ in range(6):
        for event in session.step():
            if isinstance(event, TrajectoryCollected):
                traj = event.trajectory
                outcomes.append(traj.outcome)
                assert traj.length < 40  # a shot ends when caught or past the arm
    assert all(o in ("caught", "goal", "wide") for o in outcomes)
    assert session.memory.terminal[: session.memory.size].sum() == 6


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"alpha": 0}, "alpha"),
        ({"alpha": 5}, "alpha"),
        ({"N": 0}, "N"),
        ({"beta": 2}, "beta"),
        ({"T": 0}, "T"),
    ],
)
def test_bad_hyperparameters_name_the_field(overrides: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}"):
        resolve("er-q-samples", "pendulum", overrides)


def test_bad_lambda_and_unknown_names() -> None:
    with pytest.raises(ValueError, match=r"^lam"):
        resolve("sarsa-lambda", "pendulum", {"lam": 1.0})
    with pytest.raises(ValueError, match="unknown algorithm 'ppo'"):
        resolve("ppo", "pendulum")
    with pytest.raises(ValueError, match="unknown hyperparameter 'lam'"):
        resolve("er-q-samples", "pendulum", {"lam": 0.5})
    with pytest.raises(ValueError, match="rbf_points"):
        LearningSession(
            simulated("pendulum"), "er-q-samples", resolve("er-q-samples", "pendulum", {"rbf_points": "3"})
        )


@pytest.mark.parametrize("policy", ["oldest", "prototypes"])
def test_pruning_bounds_the_replay_set_and_learning_goes_on(policy: str) -> None:
    cfg = resolve(
        "er-q-samples", "pendulum", {"trajectories": 12, "eval_every": 12, "prune": policy, "prune_cap": 1500}
    )
    session = LearningSession(simulated("pendulum"), "er-q-samples", cfg, seed=0)
    sizes = []
    for _ in range(12):
        session.step()
        sizes.append(session.memory.size)
    assert max(sizes) <= 1500 + 300
    assert session.pruned > 0
    assert session.curve[-1]["return"] > session.curve[0]["return"] + 300
    if policy == "oldest":
        assert session.memory.l[: session.memory.size].min() > 1  # the first trajectories are gone
    else:
        assert (session.memory.l[: session.memory.size] == 0).any()  # prototypes stand in for them


def test_pruned_sessions_resume_bit_exactly() -> None:
    cfg = resolve("er-q-samples", "pendulum", {"trajectories": 8, "prune": "prototypes", "prune_cap": 1000})
    full = LearningSession(simulated("pendulum"), "er-q-samples", cfg, seed=4)
    full.run()
    part = LearningSession(simulated("pendulum"), "er-q-samples", cfg, seed=4)
    trajs = []
    for _ in range(5):
        trajs += [e.trajectory for e in part.step() if isinstance(e, TrajectoryCollected)]
    resumed = LearningSession(simulated("pendulum"), "er-q-samples", cfg, seed=4)
    resumed.restore(part.snapshot(), trajs)
    resumed.run()
    np.testing.assert_array_equal(resumed.theta, full.theta)


class _RigLike(Plant):
    """A simulator that reports what it applied, like a protocol-2 rig: from sample ``safe_from`` of trial
    ``fault_trial`` on it goes safe (applies zero and says why), as a rig whose watchdog fired."""

    def __init__(self, fault_trial: int, safe_from: int = 20) -> None:
        self.inner = simulated("pendulum")
        self.spec = self.inner.spec
        self.fault_trial, self.safe_from = fault_trial, safe_from
        self.trial, self.tau = 0, 0

    def reset(self, rng: np.random.Generator, state: np.ndarray | None = None) -> np.ndarray:
        if state is None:
            self.trial += 1
        self.tau = 0
        return self.inner.reset(rng, state)

    def step(self, u: np.ndarray) -> tuple[np.ndarray, float, bool, dict[str, object]]:
        self.tau += 1
        faulted = self.trial == self.fault_trial and self.tau >= self.safe_from
        applied = np.zeros_like(u) if faulted else u
        x, r, term, info = self.inner.step(applied)
        info = {**info, "applied": applied}
        if faulted:
            info["fault"] = "rig test watchdog fired"
        return x, r, term, info


@pytest.mark.parametrize("algorithm", ["er-q-samples", "sarsa-lambda"])
def test_a_faulted_trial_is_kept_but_not_learned_from(algorithm: str) -> None:
    cfg = resolve(algorithm, "pendulum", {"trajectories": 3, "T": 100, "eval_every": 100})
    session = LearningSession(_RigLike(fault_trial=2), algorithm, cfg, seed=2)
    events = session.step()
    theta_before_fault = session.theta.copy()
    events += session.step()  # the second trial faults
    # not learned from: no learning stage, and an online learner's updates during it are undone
    np.testing.assert_array_equal(session.theta, theta_before_fault)
    traj = next(e.trajectory for e in events if isinstance(e, TrajectoryCollected) and e.l == 2)
    assert traj.fault == "rig test watchdog fired" and traj.length == 20  # the trial ends at the fault
    assert (
        traj.applied_differs is not None and traj.applied_differs[-1] and not traj.applied_differs[:-1].any()
    )
    assert traj.u[-1].tolist() == [0.0]  # the stored action is what the plant applied
    assert [type(e) for e in events[-2:]] == [TrajectoryCollected, TrialFaulted]
    assert session.last_fault == traj.fault
    assert session.memory.size == 100  # only the first trial is in D
    # a fresh session restored from the stored trajectories leaves the faulted one out of D as well
    again = LearningSession(_RigLike(fault_trial=2), algorithm, cfg, seed=2)
    again.restore(session.snapshot(), [e.trajectory for e in events if isinstance(e, TrajectoryCollected)])
    assert again.memory.size == 100
    np.testing.assert_array_equal(again.theta, session.theta)
