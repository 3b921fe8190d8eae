"""Section III-B (Fig. 1) on a tabular chain, LSPI against exact policy iteration, trace resets."""

from __future__ import annotations

import numpy as np

from learners.lspi import lstdq_system
from learners.replay import NumbaReplay, ReplayData

KAPPA = np.array([400.0])  # so sharp that the RBFs are one-hot: the same kernels, tabular


def tabular(n: int) -> tuple[np.ndarray, ...]:
    """(low, spacing, counts, kappa, period) of a 1-D grid with a centre at each integer state 0 … n−1."""
    return np.array([0.0]), np.array([1.0]), np.array([n]), KAPPA, np.array([0.0])


def states_of(s: np.ndarray) -> np.ndarray:
    return s.astype(np.float64).reshape(-1, 1)


def chain_trajectory(n: int) -> dict[str, np.ndarray]:
    # S = 0 → 1 → … → n−1 = G; reward 1 on the step into G, which is terminal (Fig. 1a as a corridor)
    x = np.arange(n - 1)
    return {
        "x": states_of(x),
        "xn": states_of(x + 1),
        "u": np.zeros(n - 1, np.int64),
        "r": (x + 1 == n - 1).astype(float),
        "terminal": x + 1 == n - 1,
    }


def replay(theta: np.ndarray, order: np.ndarray, t: dict[str, np.ndarray], gamma: float, n: int) -> None:
    one = np.array([0], np.int64), np.array([n - 1], np.int64)
    data = ReplayData(
        t["x"], t["xn"], t["u"], t["u"], t["r"], t["terminal"], *one, 1.0, gamma, False, *tabular(n)
    )
    NumbaReplay().replay_samples(theta, order, data)


def test_fig1_plain_q_learning_propagates_one_step_er_the_whole_trajectory() -> None:
    n, gamma = 8, 0.9
    t = chain_trajectory(n)
    plain = np.zeros((1, 1, 8))
    # one pass in the order experienced, α = 1: only the state before G learns (Fig. 1b)
    replay(plain, np.arange(n - 1), t, gamma, n)
    values = plain[0, 0, : n - 1]
    assert values[-1] == 1.0 and np.all(values[:-1] == 0.0)
    er = np.zeros((1, 1, 8))
    replay(er, np.random.default_rng(0).integers(0, n - 1, 10 * (n - 1) * 10), t, gamma, n)
    # replayed samples carry the reward back along the whole trajectory, discounted (Fig. 1d)
    np.testing.assert_allclose(er[0, 0, : n - 1], gamma ** np.arange(n - 2, -1, -1), rtol=1e-12)


def exact_policy_iteration(P: np.ndarray, R: np.ndarray, gamma: float) -> np.ndarray:
    n_s = R.shape[0]
    policy = np.zeros(n_s, np.int64)
    for _ in range(100):
        Ppi = P[np.arange(n_s), policy]
        Rpi = R[np.arange(n_s), policy]
        V = np.linalg.solve(np.eye(n_s) - gamma * Ppi, Rpi)
        Q = R + gamma * P @ V
        new = np.argmax(Q, axis=1)
        if np.array_equal(new, policy):
            return Q
        policy = new
    raise AssertionError("policy iteration did not converge")


def test_lspi_on_a_chain_equals_exact_policy_iteration() -> None:
    # 5-state chain, actions left/right (deterministic), reward 1 for being in the rightmost state
    n, gamma = 5, 0.9
    P = np.zeros((n, 2, n))
    R = np.zeros((n, 2))
    for s in range(n):
        P[s, 0, max(s - 1, 0)] = 1
        P[s, 1, min(s + 1, n - 1)] = 1
        R[s, :] = 1.0 if s == n - 1 else 0.0
    Q_star = exact_policy_iteration(P, R, gamma)
    s_all = np.repeat(np.arange(n), 2)
    actions = np.tile([0, 1], n)
    nxt = np.array([np.argmax(P[s, a]) for s, a in zip(s_all, actions, strict=True)])
    theta = np.zeros((2, n))
    no_terminal = np.zeros(2 * n, np.bool_)
    for _ in range(20):
        A, b = lstdq_system(
            theta,
            states_of(s_all),
            states_of(nxt),
            actions,
            R[s_all, actions],
            no_terminal,
            gamma,
            *tabular(n),
        )
        theta = np.linalg.solve(A, b).reshape(2, n)
    np.testing.assert_allclose(theta.T, Q_star, rtol=1e-10)


def test_q_lambda_resets_its_trace_after_exploration_and_sarsa_does_not() -> None:
    import plants
    from learners.config import resolve
    from learners.rbf import Approximator, RBFGrid
    from learners.traces import TraceLearner

    spec = plants.spec("pendulum")
    approx = Approximator(RBFGrid.for_spec(spec), 3)
    x, xn = np.array([0.1, 0.0]), np.array([0.2, 0.0])
    for sarsa in (False, True):
        learner = TraceLearner(resolve("q-lambda", "pendulum"), approx, 0.98, sarsa=sarsa)  # type: ignore[arg-type]
        learner.begin_trajectory()
        learner.observe(x, 0, -1.0, xn, 1, False, False)
        assert learner.trace.max() > 0
        learner.observe(xn, 1, -1.0, x, 2, False, True)  # the next action is exploratory
        assert (learner.trace.max() == 0.0) == (not sarsa)


def test_lspi_block_system_equals_the_per_sample_reference() -> None:
    import plants
    from learners.lspi import LSTDQSystem
    from learners.memory import SampleMemory, Trajectory
    from learners.rbf import Approximator, RBFGrid

    spec = plants.spec("pendulum")
    approx = Approximator(RBFGrid.for_spec(spec), 3)
    rng = np.random.default_rng(2)
    memory = SampleMemory(2, 1)
    system = LSTDQSystem(approx, 0.98)
    theta = rng.normal(size=(3, 121))
    for l in range(3):  # samples arrive trajectory by trajectory
        n = 40
        x = rng.uniform(spec.state_low, spec.state_high, (n, 2))
        u_index = rng.integers(0, 3, n)
        terminal = np.zeros(n, np.bool_)
        terminal[-1] = True
        memory.add(
            Trajectory(
                l=l,
                first_k=l * n,
                x=x,
                u=spec.actions[u_index],
                x_next=rng.uniform(spec.state_low, spec.state_high, (n, 2)),
                r=rng.normal(-5, 1, n),
                u_index=u_index,
                u_next_index=rng.integers(0, 3, n),
                terminal=terminal,
            )
        )
        system.add(memory)
        got_A, got_b = system.system(theta, memory.u_index)
        k = memory.size
        want_A, want_b = lstdq_system(
            theta,
            memory.x[:k],
            memory.x_next[:k],
            memory.u_index[:k],
            memory.r[:k],
            memory.terminal[:k],
            0.98,
            *approx.kernel_grid,
        )
        np.testing.assert_allclose(got_A, want_A, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got_b, want_b, rtol=1e-9, atol=1e-12)
