"""The paper's experiments (Section IV) as experiment plans for the lab, full and ``--quick``.

A suite is what ``erlab reproduce <name>`` runs: one or more experiments (algorithms × runs with one set of
hyperparameters each), created through the service's REST API like any user's, plus the figures the
report draws. The claims checked against the results live in ``claims.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

ER_VARIANTS = ("er-q-samples", "er-q-trajectories", "er-sarsa-samples", "er-sarsa-trajectories")


@dataclass(frozen=True)
class Plan:
    """One experiment of a suite."""

    label: str
    """Key of the experiment inside the suite (figures and claims refer to it)."""
    algorithms: tuple[str, ...]
    trajectories: int
    params: dict[str, Any] = field(default_factory=dict)
    quick_trajectories: int = 10


@dataclass(frozen=True)
class Suite:
    name: str
    plant: str
    title: str
    section: str
    plans: tuple[Plan, ...]
    default_runs: int = 20
    quick_runs: int = 2
    rollout_start: tuple[float, ...] | None = None
    """Start state of the trajectory figure (Figs. 7 and 11), with its algorithm and length."""
    rollout_algorithm: str = "er-q-samples"
    rollout_seconds: float = 2.0
    realtime: bool = False
    """Runs against emulated rigs over Zenoh in real time instead of the simulator."""


PI = 3.141592653589793

SUITES: dict[str, Suite] = {
    "pendulum": Suite(
        name="pendulum",
        plant="pendulum",
        title="Inverted pendulum swing-up in simulation",
        section="IV-A2, Figs. 4-7",
        plans=(
            Plan("er", ER_VARIANTS, 200, quick_trajectories=10),
            # SARSA(λ) needs about 800 s in the paper: run it to 900 s (600 trajectories of 1.5 s)
            Plan("sarsa-lambda", ("sarsa-lambda",), 600, {"alpha": 0.1, "lam": 0.9}, quick_trajectories=10),
            Plan("q-lambda", ("q-lambda",), 600, {"alpha": 0.1, "lam": 0.9}, quick_trajectories=10),
            Plan("lspi", ("lspi-online",), 200, quick_trajectories=10),
        ),
        rollout_start=(-PI, 0.0),
        rollout_algorithm="er-q-samples",
        rollout_seconds=4.0,
    ),
    "manipulator": Suite(
        name="manipulator",
        plant="manipulator",
        title="Two-link manipulator stabilisation in simulation",
        section="IV-B, Figs. 10-11",
        plans=(
            Plan(
                "er",
                ER_VARIANTS,
                200,
                {"alpha": 0.3, "N": 10, "epsilon_decay": 0.9886},
                quick_trajectories=5,
            ),
            Plan("classic", ("q-lambda", "sarsa-lambda"), 200, quick_trajectories=5),
        ),
        default_runs=20,
        rollout_start=(PI, 0.0, PI, 0.0),
        rollout_algorithm="er-q-trajectories",
        rollout_seconds=5.0,
    ),
    "goalkeeper": Suite(
        name="goalkeeper",
        plant="goalkeeper",
        title="Robotic soccer goalkeeper with a camera",
        section="IV-C, Fig. 13",
        plans=(Plan("er", ("er-sarsa-samples",), 50, quick_trajectories=10),),
    ),
    "realtime-pendulum": Suite(
        name="realtime-pendulum",
        plant="pendulum",
        title="Real-time pendulum swing-up on an emulated rig over Zenoh",
        section="IV-A3, Fig. 8",
        # 100 trials (150 s of interaction, past the paper's ~100 s): a run takes about 7 min of real time
        # on one rig (trials, ±u_max starts, and every evaluation driving the rig to each X0 state), so the
        # default is 4 runs rather than 20; more rigs (--rigs) run in parallel
        plans=(Plan("er", ER_VARIANTS, 100, quick_trajectories=2),),
        default_runs=4,
        quick_runs=1,
        realtime=True,
    ),
}

RIG_REALISM = ("--friction", "0.0005", "--stiction", "0.0008", "--noise", "0.002")
"""What the emulated rig adds to the model (the paper's real pendulum had Coulomb friction, stiction and
sensor noise the simulator lacks); the same values as docker-compose.yml's rig-pendulum."""


def suite(name: str) -> Suite:
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; choose from {sorted(SUITES)}")
    return SUITES[name]
