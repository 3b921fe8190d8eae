"""stable-baselines3's DQN and SAC inside the lab's loop: deterministic for a seed, resumed bit-exactly from a
snapshot, SAC's actions continuous within the plant's range, θ read back or refused, and a clear error where
the optional install is missing."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from learners import LearningSession, resolve, simulated
from learners.baselines import HEADER, BaselineQ, unpack
from learners.memory import SampleMemory, Trajectory

# short runs that still train: 100-sample trials, learning from the 50th sample
SHORT = {"T": 100, "trajectories": 4, "eval_every": 2, "learning_starts": 50}


def session(algorithm: str, seed: int = 0, **params: object) -> LearningSession:
    cfg = resolve(algorithm, "pendulum", {**SHORT, **params})
    return LearningSession(simulated("pendulum"), algorithm, cfg, seed=seed)


def collected(memory: SampleMemory, l: int) -> Trajectory:
    sel = np.flatnonzero(memory.l[: memory.size] == l)
    return Trajectory(
        l=l,
        first_k=int(memory.k[sel[0]]),
        x=memory.x[sel],
        u=memory.u[sel],
        u_index=memory.u_index[sel],
        x_next=memory.x_next[sel],
        r=memory.r[sel],
        u_next_index=memory.u_next_index[sel],
        terminal=memory.terminal[sel],
    )


@pytest.mark.parametrize("algorithm", ["dqn", "sac"])
def test_a_resumed_baseline_goes_on_exactly_as_one_that_never_stopped(algorithm: str) -> None:
    straight = session(algorithm, net_arch=[16, 16])
    straight.run()
    first = session(algorithm, net_arch=[16, 16])
    first.step()
    first.step()
    snap = first.snapshot()
    resumed = session(algorithm, net_arch=[16, 16])
    # what a resume reads back from storage: the snapshot and the trajectories collected up to it
    resumed.restore(snap, [collected(first.memory, l) for l in (1, 2)])
    resumed.run()
    assert [p["return"] for p in resumed.curve] == [p["return"] for p in straight.curve]
    assert np.array_equal(resumed.theta, straight.theta)  # the networks, the optimisers, the counters
    assert resumed.updates == straight.updates > 0


def test_the_same_seed_learns_the_same_and_another_seed_does_not() -> None:
    a, b, c = session("dqn"), session("dqn"), session("dqn", seed=1)
    for s in (a, b, c):
        s.run()
    assert np.array_equal(a.theta, b.theta) and a.curve == b.curve
    assert not np.array_equal(a.theta, c.theta)
    # DQN's ε fell linearly to its end over the first 10% of the run's 400 samples, as SB3 schedules it
    assert a.exploration_state() == {"epsilon": pytest.approx(0.05)}


def test_sac_acts_on_the_continuous_range_and_its_policy_answers_as_values() -> None:
    s = session("sac", net_arch=[16, 16])
    s.run()
    u = s.memory.u[: s.memory.size, 0]
    assert np.all(np.abs(u) <= 3.0) and np.unique(u).size > 100  # not the set {−3, 0, 3}
    assert np.all(s.memory.u_index[: s.memory.size] == -1)
    q = BaselineQ(s.spec, "sac")
    X = np.array([[0.0, 0.0], [-3.0, 1.0], [1.0, -5.0]])
    actions = q.act(s.theta, X)
    assert actions.shape == (3, 1) and np.all(np.abs(actions) <= 3.0)
    assert q.q_values(s.theta, X).shape == (3, 3) and np.all(np.isfinite(q.value(s.theta, X)))
    assert set(q.greedy(s.theta, X)) <= {0, 1, 2}
    assert s.exploration_state()["entropy_coefficient"] < 1.0  # tuned down from its start


def test_a_theta_cut_short_or_altered_is_refused_not_misread() -> None:
    s = session("dqn", trajectories=1)
    s.run()
    theta = s.theta
    with pytest.raises(ValueError, match="do not match its header"):
        unpack(theta[:-5])
    altered = theta.copy()
    altered.view(np.uint8)[HEADER * 8 + 100] ^= 0xFF  # one byte of the stored networks
    with pytest.raises(ValueError, match="do not match its header"):
        unpack(altered)
    with pytest.raises(ValueError, match="header is missing"):
        unpack(np.zeros(3))
    assert unpack(BaselineQ(s.spec, "dqn").zeros()) is None


def test_without_the_optional_install_the_lab_says_how_to_add_it() -> None:
    """The default install has no torch: asking for dqn there is a clear refusal naming `make baselines`."""
    code = (
        # (torch stays: scipy looks into sys.modules for it, and stable-baselines3 missing is enough)
        "import sys; sys.modules['stable_baselines3'] = None\n"
        "from learners.baselines import available, require\n"
        "assert not available()\n"
        "try:\n    require()\nexcept RuntimeError as exc:\n    print(exc)\n"
        # `erlab reproduce beyond` refuses before a lab starts, naming the experiments that need them
        "from backend.cli._reproduce import missing_baselines\n"
        "from backend.reproduction import suite\n"
        "print(missing_baselines(suite('beyond'), None), missing_baselines(suite('beyond'), ['fqi']))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert "make baselines" in out.stdout
    assert (
        "'dqn-sweep', 'dqn-best', 'sac-sweep', 'sac-best', 'manipulator-dqn', 'manipulator-sac'] []"
        in out.stdout
    )
