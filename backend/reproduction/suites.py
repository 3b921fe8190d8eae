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
    plant: str | None = None
    """The plant of this experiment where it is not the suite's."""
    sweep: dict[str, Any] | None = None
    """A sweep instead of one experiment: POST /api/sweeps with this body (its ``space``, ``runs``,
    ``metric``) and the plan's algorithm, plant, trajectories and params."""
    best_of: str | None = None
    """Run the best point (by its ``metric``) of the sweep plan with this label, with the suite's runs."""
    neighbourhood: bool = False
    """Also roll every run's policy out from each of the suite's ``neighbourhood`` starts."""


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
    keep_evaluations: bool = False
    """Collect every run's evaluations (the return from each X0 state), not only the curves."""
    neighbourhood: tuple[tuple[float, ...], ...] = ()
    """Starts around ``rollout_start`` that a plan with ``neighbourhood`` rolls each policy out from: a
    behaviour judged on one exact state is a knife-edge test."""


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

_PROTO = {"prune": "prototypes"}
_SCHAUL_MAX = {"order": "prioritized", "priority_weights": "max", "priority_correction_end": 0.4}
_OLDEST = {"prune": "oldest"}
_LAMBDA = {"alpha": 0.1, "lam": 0.9}

SUITES["beyond"] = Suite(
    name="beyond",
    plant="pendulum",
    title="Beyond the paper: the questions of its Section V, measured",
    section="V (future work), footnote 5",
    plans=(
        # the paper's settings, the line every variant is compared with
        Plan(
            "uniform",
            ("er-q-samples", "er-q-trajectories", "er-sarsa-samples"),
            200,
            quick_trajectories=3,
            neighbourhood=True,
        ),
        Plan("backward", ("er-q-trajectories",), 200, {"order": "backward"}, quick_trajectories=3),
        # Schaul et al.'s weights as first measured: normalised by the largest (the least likely sample's),
        # β fixed at 0.4 — with β > 0 every step shrinks (to ~0.08 α here)
        Plan("prioritized", ("er-q-samples",), 200, _SCHAUL_MAX, quick_trajectories=3),
        Plan(
            "sweeping",
            ("er-q-samples",),
            200,
            {**_SCHAUL_MAX, "priority_sweep": True},
            quick_trajectories=3,
        ),
        # the same draw without the correction tells the draw and the shrunken step apart
        Plan(
            "prioritized-uncorrected",
            ("er-q-samples",),
            200,
            {"order": "prioritized", "priority_correction": 0.0, "priority_correction_end": 0.0},
            quick_trajectories=3,
        ),
        # the fair baseline, one change at a time: the step compensated (weights normalised by their mean,
        # β fixed at 0.4), then also β annealed 0.4 → 1 over the run as Schaul et al. do (the lab's default)
        Plan(
            "prioritized-mean",
            ("er-q-samples",),
            200,
            {"order": "prioritized", "priority_weights": "mean", "priority_correction_end": 0.4},
            quick_trajectories=3,
        ),
        Plan("prioritized-annealed", ("er-q-samples",), 200, {"order": "prioritized"}, quick_trajectories=3),
        # pruning at 5k and 20k samples (D reaches 60 000 after 200 trajectories: a 60k cap never prunes)
        Plan("oldest-5k", ("er-q-samples",), 200, {**_OLDEST, "prune_cap": 5000}, quick_trajectories=3),
        Plan("oldest-20k", ("er-q-samples",), 200, {**_OLDEST, "prune_cap": 20000}, quick_trajectories=3),
        Plan("prototypes-5k", ("er-q-samples",), 200, {**_PROTO, "prune_cap": 5000}, quick_trajectories=3),
        Plan("prototypes-20k", ("er-q-samples",), 200, {**_PROTO, "prune_cap": 20000}, quick_trajectories=3),
        Plan(
            "circular",
            ("er-q-samples",),
            200,
            {"circular_features": True},
            quick_trajectories=3,
            neighbourhood=True,
        ),
        # fitted Q-iteration at Ernst et al.'s settings (the lab's defaults: 50 fully grown trees per action,
        # refits every 20 trajectories of up to 20 warm-started iterations); a refit is minutes of CPU, so
        # the suite runs fewer of these than of the others (--runs of the suite's command, see beyond.md)
        Plan("fqi", ("fqi-trees",), 200, quick_trajectories=3),
        Plan("batch-end", ("q-lambda", "q-batch-end"), 200, _LAMBDA, quick_trajectories=3),
        # the manipulator, where pruning bites (D reaches 20 000: the 20k and 60k caps never prune)
        Plan("manipulator", ("er-q-samples",), 200, plant="manipulator", quick_trajectories=2),
        Plan(
            "manipulator-oldest-5k",
            ("er-q-samples",),
            200,
            {**_OLDEST, "prune_cap": 5000},
            plant="manipulator",
            quick_trajectories=2,
        ),
        Plan(
            "manipulator-prototypes-5k",
            ("er-q-samples",),
            200,
            {**_PROTO, "prune_cap": 5000},
            plant="manipulator",
            quick_trajectories=2,
        ),
        # can any setting of ER-SARSA get within 5% of near-optimal at 300 s? A screen of 12 settings with
        # 3 runs each, then the best of them with the suite's 20 runs
        Plan(
            "sarsa-sweep",
            ("er-sarsa-samples",),
            200,
            sweep={
                "space": {"alpha": [0.05, 0.1, 0.2], "N": [10, 20], "epsilon_decay": [0.9886, 0.977]},
                "runs": 3,
                "metric": "final",
            },
            quick_trajectories=2,
        ),
        Plan("sarsa-best", ("er-sarsa-samples",), 200, best_of="sarsa-sweep", quick_trajectories=2),
        # what a user would pick instead of ER: stable-baselines3's DQN (the discrete set) and SAC (the
        # continuous range), the same 60 000 samples and evaluation, each at the best point of a sweep of its
        # main settings (SAC's nets 64 × 64: at SB3's 256 × 256 a run is 16 CPU-minutes, 7 at 64)
        # ER-Q's runs again with their compute counted (the lab counts it since the deep baselines came): the
        # same seeds as "uniform"'s first, so the same runs bit for bit
        Plan("er-q-timed", ("er-q-samples",), 200, quick_trajectories=2),
        Plan(
            "dqn-sweep",
            ("dqn",),
            200,
            sweep={
                "space": {"learning_rate": [1e-4, 1e-3], "target_update_interval": [1000, 10000]},
                "runs": 2,
                "metric": "final",
            },
            quick_trajectories=2,
        ),
        Plan("dqn-best", ("dqn",), 200, best_of="dqn-sweep", quick_trajectories=2),
        Plan(
            "sac-sweep",
            ("sac",),
            200,
            {"net_arch": [64, 64]},
            sweep={"space": {"learning_rate": [3e-4, 1e-3]}, "runs": 2, "metric": "final"},
            quick_trajectories=2,
        ),
        Plan("sac-best", ("sac",), 200, {"net_arch": [64, 64]}, best_of="sac-sweep", quick_trajectories=2),
        # the same two on the manipulator (20 000 samples), at the settings the pendulum's sweeps found
        Plan(
            "manipulator-dqn", ("dqn",), 200, plant="manipulator", best_of="dqn-sweep", quick_trajectories=2
        ),
        Plan(
            "manipulator-sac",
            ("sac",),
            200,
            {"net_arch": [64, 64]},
            plant="manipulator",
            best_of="sac-sweep",
            quick_trajectories=2,
        ),
    ),
    default_runs=20,
    quick_runs=1,
    rollout_start=(-PI, 0.0),
    rollout_algorithm="er-q-samples",
    rollout_seconds=4.0,
    keep_evaluations=True,
    # 25 hanging starts: the angle within ±0.2 rad of down, the velocity within ±1 rad/s
    neighbourhood=tuple(
        (-PI + da, dw) for da in (-0.2, -0.1, 0.0, 0.1, 0.2) for dw in (-1.0, -0.5, 0.0, 0.5, 1.0)
    ),
)

RIG_REALISM = ("--friction", "0.0005", "--stiction", "0.0008", "--noise", "0.002")
"""What the emulated rig adds to the model (the paper's real pendulum had Coulomb friction, stiction and
sensor noise the simulator lacks); the same values as docker-compose.yml's rig-pendulum."""


def suite(name: str) -> Suite:
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; choose from {sorted(SUITES)}")
    return SUITES[name]
