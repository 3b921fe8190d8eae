"""The beyond report's section on what a user would pick instead of ER: stable-baselines3's DQN and SAC
through the lab, each at the best point of a sweep of its own settings, against ER-Q on the same 60 000
samples — return against interaction time (data efficiency) and against the CPU time learning took."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from backend.reproduction import figures
from backend.reproduction.beyond_report import Report, compared, evidence, sweep_table, ties
from backend.reproduction.comparison import Row, Variant, gap_text

DEEP: list[Variant] = [
    ("uniform", "er-q-samples", "ER-Q, random samples"),
    ("dqn-best", "dqn", "DQN (SB3), best of its sweep"),
    ("sac-best", "sac", "SAC (SB3), best of its sweep"),
]
DEEP_MANIPULATOR: list[Variant] = [
    ("manipulator", "er-q-samples", "ER-Q, random samples"),
    ("manipulator-dqn", "dqn", "DQN (SB3), the pendulum's best settings"),
    ("manipulator-sac", "sac", "SAC (SB3), the pendulum's best settings"),
]
TIMED = {"er-q-samples": "er-q-timed", "dqn": "dqn-best", "sac": "sac-best"}
"""Where each variant's compute was counted: ER-Q's 20 runs predate the count, so six of them (the same
seeds, the same runs bit for bit) were run again with it."""
SWEEPS = {"dqn": "dqn-sweep", "sac": "sac-sweep"}
INSTALL_SIZE = (
    "stable-baselines3 2.9.2 with torch 2.15.0 install 5.2 GB (3.0 GB of it torch's CUDA libraries, which PyPI's "
    "Linux wheel requires even on a machine without a GPU: `import torch` fails without them); sbx-rl, the JAX "
    "edition, depends on stable-baselines3 and so on torch as well, plus JAX — no lighter. The extra is "
    "`make baselines`; the lab's default install stays without it."
)


NOTE = (
    "ER-Q replays every stored sample N·l times with a linear RBF update that costs ~0.2 µs; SAC takes one "
    "minibatch gradient step of three networks per sample, ~6 ms of CPU per 1 000 samples for 64 × 64 nets — "
    "so on the same 60 000 samples SAC can end where ER-Q ends, at ~50× the compute, and its stochastic actor "
    "reaches usable swing-ups earlier than ER-Q's ε-greedy at ε ≈ 1 in the first trajectories. DQN's ε falls "
    "to 0.05 within the first 10% of the run and its network must separate actions whose Q-values differ by "
    "little over a 5 ms step (the action gap) from returns in the thousands: its best point lies at the edge "
    "of its grid (the largest step, the most frequent target copy), so a larger learning rate or a "
    "normalised reward may do better than measured here."
)
"""What the measurements suggest (printed under the section, labelled as a hypothesis)."""
NOTE_MANIPULATOR = (
    "ER-Q's Q-function here is linear in the paper's RBF grid over the four-dimensional state, fixed before "
    "learning; the networks choose their own features, so where the grid is coarse for the task they can "
    "represent a better policy from the same 20 000 samples — at settings tuned on another plant, and against "
    "ER-Q's paper settings, not ER-Q's best."
)


def compute_of(results: dict[str, Any], label: str, algorithm: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(runs × evaluations) CPU seconds of learning and the returns there, for the runs that counted them."""
    entry = results["experiments"].get(label)
    if entry is None or "compute" not in entry or algorithm not in entry["curves"]:
        return None
    cpu_rows, return_rows = [], []
    for run in entry["curves"][algorithm]["per_run"]:
        points = {int(p[0]): p[2] for p in entry["compute"].get(str(run["session"]), [])}
        curve = [p for p in run["curve"] if p["l"] in points]
        if curve and len(curve) == len(run["curve"]):
            cpu_rows.append([points[p["l"]] for p in curve])
            return_rows.append([p["return"] for p in curve])
    lengths = {len(r) for r in cpu_rows}
    if not cpu_rows or len(lengths) != 1:
        return None
    return np.array(cpu_rows), np.array(return_rows)


def _cpu_to_within(cpu: np.ndarray, returns: np.ndarray, reference: float) -> float:
    """Median over runs of the CPU seconds after which the return stays within 5% (inf: never)."""
    bound = reference - 0.05 * abs(reference)
    times = []
    for c, r in zip(cpu, returns, strict=True):
        outside = np.flatnonzero(r < bound)
        if not outside.size:
            times.append(float(c[0]))
        elif outside[-1] == r.shape[0] - 1:
            times.append(math.inf)  # still outside at the end
        else:
            times.append(float(c[outside[-1] + 1]))
    return float(np.median(times))


def _compute_table(report: Report, rows: dict[str, Row]) -> list[str]:
    lines = [
        "| variant | runs timed | wall per run (median) | CPU of learning per run (median) | per 1 000 samples | "
        "CPU until it stays within 5% |",
        "|---|---|---|---|---|---|",
    ]
    for _, algorithm, name in DEEP:
        timed = compute_of(report.results, TIMED[algorithm], algorithm)
        row = rows.get(name)
        if timed is None or row is None:
            continue
        cpu, returns = timed
        total = float(np.median(cpu[:, -1]))
        within = "—" if report.reference is None else _cpu_to_within(cpu, returns, report.reference)
        within_text = (
            within if isinstance(within, str) else ("never" if math.isinf(within) else f"{within:.0f} s")
        )
        lines.append(
            f"| {name} | {cpu.shape[0]} | {row.wall:.0f} s | {total:.0f} s | {total / 60:.2f} s | {within_text} |"
        )
    return lines


def _sweep_lines(report: Report, algorithm: str, best: Row | None) -> list[str]:
    label = SWEEPS[algorithm]
    entry = report.results["experiments"].get(label)
    ref = report.reference
    if entry is None or "sweep" not in entry or ref is None:
        return []
    sweep = entry["sweep"]
    top = sweep["points"][sweep["ranking"][0]]
    lines = [
        "",
        f"{algorithm.upper()}'s sweep ({sweep['spec']['runs']} runs per point, ranked by final mean return; "
        f"{ties(entry)} of the other {len(sweep['ranking']) - 1} points' CIs overlap the top one's):",
        "",
        *sweep_table(entry, ref),
        "",
    ]
    edges = at_edge(sweep)
    if edges:
        lines.append(
            f"- The top point lies at the edge of the grid ({', '.join(edges)}): a wider sweep may find a better "
            f"{algorithm.upper()} than the one measured here."
        )
    if best is not None and top["score"]["value"] is not None:
        settings = ", ".join(f"{k} = {v}" for k, v in top["params"].items())
        lines.append(
            f"- **Measured**: {algorithm.upper()}'s top point ({settings}) scored {top['score']['value']:.1f} on "
            f"its sweep runs; on {best.runs.returns.shape[0]} fresh seeds it ends at {best.final.value:.1f} "
            f"({gap_text(best.gap())} below near-optimal), {top['score']['value'] - best.final.value:+.1f} "
            "from its screen score."
        )
    return lines


def at_edge(sweep: dict[str, Any]) -> list[str]:
    """The numeric settings whose top value is the grid's smallest or largest (with more than one value)."""
    top = sweep["points"][sweep["ranking"][0]]["params"]
    edges = []
    for name, value in top.items():
        values = sorted(
            {p["params"][name] for p in sweep["points"] if isinstance(p["params"][name], int | float)}
        )
        if len(values) > 1 and value in (values[0], values[-1]):
            edges.append(f"{name} = {value}, the {'largest' if value == values[-1] else 'smallest'} tried")
    return edges


def deep_section(report: Report) -> None:
    rows = report.rows(DEEP)
    names = [v[2] for v in DEEP]
    pairs = compared(rows, [(names[1], names[0]), (names[2], names[0]), (names[2], names[1])])
    extra: list[str] = []
    series = {
        name: timed
        for _, alg, name in DEEP
        if (timed := compute_of(report.results, TIMED[alg], alg)) is not None
    }
    if series:
        path = report.out_dir / "beyond-deep-compute.png"
        title = "Return against the CPU time of learning"
        figures.against_compute(series, reference=report.reference, title=title, path=path)
        extra += ["", *_compute_table(report, rows), "", f"![{title}]({path.name})", ""]
    for algorithm in ("dqn", "sac"):
        extra += _sweep_lines(report, algorithm, rows.get(names[1] if algorithm == "dqn" else names[2]))
    extra += ["", f"- **Install**: {INSTALL_SIZE}"]
    er = rows.get(names[0])
    for c in pairs[:2]:
        if er is None or c.baseline.name != er.name:
            continue
        report.verdict(
            f"Is ER more data-efficient than {c.variant.name.split(' ')[0]}, today's standard? (the paper's claim)",
            f"{c.variant.name.split(',')[0]} — {c.summary()}; ends {gap_text(c.variant.gap())} below near-optimal "
            f"against ER-Q's {gap_text(er.gap())}",
            evidence(c, decisive=True),
            c.strongest_p(),
            f"{c.variant.runs.returns.shape[0]} runs, fresh seeds (Welch); the pendulum (the manipulator below)",
        )
    report.section(
        "ER against deep RL: stable-baselines3's DQN and SAC",
        "The paper's claim is data efficiency on real rigs; today a user would reach for stable-baselines3. "
        "`dqn` (the pendulum's three actions) and `sac` (any torque in [−3, 3] V) run through the lab like every "
        "algorithm here — the same plant, the same 300-sample trials (200 of them: 60 000 samples, 300 s), the "
        "same evaluation from the 36 X0 states — acting, storing and training as stable-baselines3's own loop "
        "does (its `_sample_action`, replay buffer, `train`), with SB3's defaults but for γ (the plant's 0.98), a "
        "buffer that keeps every sample, and the state scaled to [−1, 1]. Each is re-measured at the best point "
        "of a sweep of its main settings on fresh seeds; SAC's nets are 64 × 64 (SB3's 256 × 256 costs 2.2× the "
        "CPU a run).",
        DEEP,
        "deep",
        pairs,
        extra,
        NOTE,
    )


def deep_manipulator_section(report: Report) -> None:
    rows = report.rows(DEEP_MANIPULATOR, judged=False)
    names = [v[2] for v in DEEP_MANIPULATOR]
    pairs = compared(rows, [(names[1], names[0]), (names[2], names[0]), (names[2], names[1])])
    er = rows.get(names[0])
    against = "" if er is None else f" against ER-Q's {er.runs.returns.shape[0]}"
    for c in pairs[:2]:
        report.verdict(
            f"… and on the manipulator, {c.variant.name.split(' ')[0]}?",
            c.summary(),
            evidence(c, decisive=True),
            c.strongest_p(),
            f"{c.variant.runs.returns.shape[0]} runs at the pendulum's best settings{against}; no near-optimal "
            "reference",
        )
    report.section(
        "ER against deep RL on the manipulator",
        "The same two baselines on the two-link manipulator (its 9 torque pairs for DQN, any pair in the "
        "torque bounds for SAC; 200 trials of 100 samples: 20 000), at the settings the pendulum's sweeps "
        "chose — not swept here — against ER-Q with the paper's settings (no near-optimal reference: each "
        "against ER-Q).",
        DEEP_MANIPULATOR,
        "deep-manipulator",
        pairs,
        [],
        NOTE_MANIPULATOR,
        judged=False,
    )
