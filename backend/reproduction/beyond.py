"""``docs/reproduction/beyond.md``: the questions the paper leaves open (Section V, footnote 5), each answered
by the suite's measurements (``suites.SUITES["beyond"]``) against uniform ER with the paper's settings —
curves with CI bands, time to within 5% of near-optimal (with the interval its CI band gives), final gap,
wall time per run, replay cost per update — and a verdict stated as a measured claim."""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import plants
from backend.reproduction import figures
from backend.reproduction.metrics import gap, mean_at, settle_time
from backend.reproduction.suites import Suite

Variant = tuple[str, str, str]
"""(plan label, algorithm, name in the report)."""

REPLAY: list[Variant] = [
    ("uniform", "er-q-samples", "random samples (paper, Alg. 2)"),
    ("uniform", "er-q-trajectories", "random trajectories (paper, Alg. 3)"),
    ("backward", "er-q-trajectories", "backward trajectories"),
    ("prioritized", "er-q-samples", "prioritized (ω 0.6, β 0.4)"),
    ("sweeping", "er-q-samples", "prioritized + predecessor sweep"),
    ("prioritized-uncorrected", "er-q-samples", "prioritized, no importance correction (β 0)"),
]
PRUNING: list[Variant] = [
    ("uniform", "er-q-samples", "no pruning (D reaches 60 000)"),
    ("oldest-20k", "er-q-samples", "oldest, cap 20 000"),
    ("oldest-5k", "er-q-samples", "oldest, cap 5 000"),
    ("prototypes-20k", "er-q-samples", "prototypes, cap 20 000"),
    ("prototypes-5k", "er-q-samples", "prototypes, cap 5 000"),
]
PRUNING_MANIPULATOR: list[Variant] = [
    ("manipulator", "er-q-samples", "no pruning (D reaches 20 000)"),
    ("manipulator-oldest-5k", "er-q-samples", "oldest, cap 5 000"),
    ("manipulator-prototypes-5k", "er-q-samples", "prototypes, cap 5 000"),
]
CIRCULAR: list[Variant] = [
    ("uniform", "er-q-samples", "the paper's grid"),
    ("circular", "er-q-samples", "circular features"),
]
BATCH: list[Variant] = [
    ("uniform", "er-q-samples", "ER-Q, random samples"),
    ("fqi", "fqi-trees", "FQI, extra-trees"),
]
FOOTNOTE: list[Variant] = [
    ("batch-end", "q-lambda", "Q(λ), policy changes every sample"),
    ("batch-end", "q-batch-end", "Q(λ), policy changes at trajectory end"),
]
SARSA: list[Variant] = [
    ("uniform", "er-sarsa-samples", "ER-SARSA, paper's settings"),
    ("sarsa-best", "er-sarsa-samples", "ER-SARSA, best setting of the sweep"),
]


NOTES = {
    "order": (
        "Why: Schaul et al.'s importance weights (p_min / p_s)^β are normalised by the largest, that of the "
        "sample whose |δ| is smallest, so with β = 0.4 a typical update takes a fraction of the step α that "
        "uniform replay takes: prioritized replay with the correction learns later. Without the correction "
        "(β = 0) it learns as uniform replay does — drawing by |δ| neither helps nor hurts on this task — "
        "and the predecessor sweep changes nothing measurable. Backward replay reorders the same updates "
        "within a stage; after the first stages a trajectory's values are already consistent, so the order "
        "makes no measurable difference either."
    ),
    "pruning": (
        "Why: a cap keeps the newest samples raw, and those come from the recent, greedier policies (ε is "
        "about 0.1 by the end), which visit little of the state space; the regions the evaluation starts from "
        "lose their samples (dropped) or keep only averages of them (prototypes), and the policy there "
        "degrades the more, the smaller the cap. Before D reaches the cap the runs equal the unpruned ones "
        "(same seeds), which is why the 20k curves start on the baseline."
    ),
}
"""What the measurements suggest, by section (under its verdicts; a hypothesis, labelled as one)."""


@dataclass(frozen=True)
class Row:
    """One variant's measurements."""

    name: str
    runs: int
    at_60: float
    final: float
    final_half: float
    gap: float
    gap_low: float
    gap_high: float
    within: float | None
    within_early: float | None
    within_late: float | None
    wall: float


def _first(times: list[float], values: list[Any], reference: float) -> float | None:
    for t, v in zip(times, values, strict=True):
        if v is not None and math.isfinite(v) and gap(v, reference) <= 0.05:
            return float(t)
    return None


def _row(results: dict[str, Any], variant: Variant, reference: float | None) -> Row | None:
    label, algorithm, name = variant
    entry = results["experiments"].get(label)
    if entry is None or algorithm not in entry["curves"] or not entry["curves"][algorithm]["time"]:
        return None
    c = entry["curves"][algorithm]
    high, low = c["ci_high"][-1], c["ci_low"][-1]
    half = math.nan if high is None or low is None else (high - low) / 2
    final = float(c["mean"][-1])
    ref = reference if reference is not None else math.nan
    walls = [
        s["finished_at"] - s["started_at"]
        for s in entry["sessions"]
        if s["algorithm"] == algorithm and s.get("finished_at") and s.get("started_at")
    ]
    return Row(
        name=name,
        runs=int(c["runs"]),
        at_60=mean_at(c, 60.0),
        final=final,
        final_half=half,
        gap=gap(final, ref),
        gap_low=gap(final + half, ref),
        gap_high=gap(final - half, ref),
        within=None if reference is None else _first(c["time"], c["mean"], reference),
        within_early=None if reference is None else _first(c["time"], c["ci_high"], reference),
        within_late=None if reference is None else _first(c["time"], c["ci_low"], reference),
        wall=float(np.median(walls)) if walls else math.nan,
    )


def _s(value: float | None) -> str:
    return "never" if value is None else f"{value:.0f} s"


def _pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{100 * value:.1f}%"


def _within(row: Row) -> str:
    if row.within is None and row.within_early is None:
        return "never"
    return f"{_s(row.within)} [{_s(row.within_early)}, {_s(row.within_late)}]"


def _table(rows: list[Row], reference: float | None) -> list[str]:
    head = "| variant | runs | mean at 60 s | final mean ± 95% CI | "
    head += "final gap [95% CI] | time within 5% [CI band] | wall per run |" if reference is not None else "|"
    out = [head, "|---|---|---|---|" + ("---|---|---|" if reference is not None else "")]
    for r in rows:
        line = f"| {r.name} | {r.runs} | {r.at_60:.1f} | {r.final:.1f} ± {r.final_half:.1f} |"
        if reference is not None:
            line += (
                f" {_pct(r.gap)} [{_pct(r.gap_low)}, {_pct(r.gap_high)}] | {_within(r)} | {r.wall:.1f} s |"
            )
        out.append(line)
    return out


def _versus(row: Row, base: Row) -> str:
    """A measured comparison of ``row`` with the baseline, in one sentence fragment."""
    return (
        f"{row.name} reaches 5% in {_within(row)} against {_within(base)} for {base.name}, "
        f"and ends {_pct(row.gap)} [{_pct(row.gap_low)}, {_pct(row.gap_high)}] below near-optimal "
        f"against {_pct(base.gap)} [{_pct(base.gap_low)}, {_pct(base.gap_high)}]"
    )


def _overlaps(a: Row, b: Row) -> bool:
    return (
        abs(a.final - b.final) <= (a.final_half + b.final_half)
        if math.isfinite(a.final_half + b.final_half)
        else True
    )


def _compare(a: Row, b: Row) -> str:
    """Whether the final means' 95% CIs separate."""
    if _overlaps(a, b):
        return "the final 95% CIs overlap: no difference resolved at this number of runs"
    better = a if a.final > b.final else b
    return f"the final 95% CIs do not overlap: {better.name} is better"


def _stages(kernel: Any, data: Any, n: int, rng: np.random.Generator) -> dict[str, Callable[[Any], object]]:
    """One stage of each order (N = 10, 200 trajectories of n/200) on θ in the kernels' layout."""
    from learners.replay import PriorityRule, PriorityTrees

    updates = 10 * n
    backward_order = np.tile(np.arange(199, -1, -1), 10)

    def prioritized(th: Any, sweep: bool) -> object:
        rule = PriorityRule(0.6, 0.4, sweep)
        trees = PriorityTrees.of(kernel.priorities(th, data, rule.exponent))
        return kernel.replay_prioritized(th, rng.random(updates), trees, data, rule)

    return {
        "random samples": lambda th: kernel.replay_samples(th, rng.integers(0, n, updates), data),
        "random trajectories": lambda th: kernel.replay_trajectories(th, rng.integers(0, 200, 2000), data),
        "backward": lambda th: kernel.replay_trajectories(th, backward_order, data, backward=True),
        "prioritized": lambda th: prioritized(th, False),
        "prioritized + sweep": lambda th: prioritized(th, True),
    }


def replay_costs(n: int = 60_000, repeats: int = 3) -> dict[str, float]:
    """Microseconds per update of one stage of each order on this machine (the pendulum's grid and D of
    ``n`` chained samples in 200 trajectories), median of ``repeats``: what a replay order costs."""
    from learners.rbf import Approximator, RBFGrid
    from learners.replay import ReplayData, kernel_for, to_layout

    spec = plants.spec("pendulum")
    rng = np.random.default_rng(0)
    x = rng.uniform(spec.state_low, spec.state_high, (n + 1, 2))
    lens = np.full(200, n // 200, np.int64)
    starts = np.arange(200, dtype=np.int64) * (n // 200)
    u = rng.integers(0, 3, n)
    out: dict[str, float] = {}
    for circular in (False, True):
        approx = Approximator(RBFGrid.for_spec(spec, circular=circular), 3)
        data = ReplayData(
            x[:-1], x[1:], u, np.roll(u, -1), -rng.random(n), np.zeros(n, np.bool_), starts, lens,
            0.1, 0.98, False, *approx.kernel_grid,
        )  # fmt: skip
        stages = _stages(kernel_for(approx.grid.points, 3, circular=circular), data, n, rng)
        if circular:
            stages = {"random samples, circular features (numba)": stages["random samples"]}
        th0 = to_layout(rng.normal(size=(3, 121)), approx.grid.points)
        for name, stage in stages.items():
            times = []
            for _ in range(repeats):
                th = th0.copy()
                start = time.perf_counter()
                stage(th)
                times.append(time.perf_counter() - start)
            out[name] = 1e6 * float(np.median(times)) / (10 * n)
    return out


def _swing_ups(entry: dict[str, Any]) -> tuple[int, int]:
    rollouts = entry.get("rollouts") or []
    return sum(settle_time(r) is not None for r in rollouts), len(rollouts)


def _hanging_return(entry: dict[str, Any]) -> float:
    """The mean over runs of the final evaluation's return from X0's state [−π, 0]."""
    x0 = plants.spec("pendulum").x0_eval
    index = int(np.flatnonzero((np.abs(x0[:, 0] + math.pi) < 1e-9) & (x0[:, 1] == 0.0))[0])
    finals = [run[-1]["returns"][index] for run in (entry.get("evaluations") or {}).values() if run]
    return float(np.mean(finals)) if finals else math.nan


def _rows(results: dict[str, Any], variants: list[Variant], reference: float | None) -> list[Row]:
    return [r for r in (_row(results, v, reference) for v in variants) if r is not None]


def _curves(results: dict[str, Any], variants: list[Variant]) -> dict[str, Any]:
    out = {}
    for label, algorithm, name in variants:
        entry = results["experiments"].get(label)
        if entry is not None and algorithm in entry["curves"] and entry["curves"][algorithm]["time"]:
            out[name] = entry["curves"][algorithm]
    return out


def _figure(
    results: dict[str, Any], variants: list[Variant], ref: float | None, title: str, path: Path
) -> str:
    figures.overlaid(_curves(results, variants), reference=ref, title=title, path=path)
    return f"![{title}]({path.name})"


def _sweep_table(entry: dict[str, Any], reference: float) -> list[str]:
    sweep = entry["sweep"]
    out = [
        "| rank | settings | runs | final mean [95% CI] | final gap |",
        "|---|---|---|---|---|",
    ]
    for rank, index in enumerate(sweep["ranking"], 1):
        point = sweep["points"][index]
        s = point["score"]
        settings = ", ".join(f"{k} = {v}" for k, v in point["params"].items())
        ci = "" if s["ci_low"] is None else f" [{s['ci_low']:.1f}, {s['ci_high']:.1f}]"
        value = "—" if s["value"] is None else f"{s['value']:.1f}{ci}"
        g = "—" if s["value"] is None else _pct(gap(s["value"], reference))
        out.append(f"| {rank} | {settings} | {s['runs']} | {value} | {g} |")
    return out


def write_beyond(suite: Suite, results: dict[str, Any], *, out_dir: Path, command: str) -> Path:
    ref = results["reference"].get("mean_return")
    exps = results["experiments"]
    lines = [
        f"# {suite.title}",
        "",
        f"Written by `{command}` (the runs per variant are in each table's `runs` column, "
        f"{results['wall_seconds'] / 60:.1f} min on {os.cpu_count()} cores, {platform.machine()}"
        + (", **quick: too few runs and trajectories to read anything from**" if results["quick"] else "")
        + "). Every variant ran through the lab's REST API as an experiment of the same seeds; the raw "
        "results are in `beyond.json`. Pendulum unless said: 200 trajectories of 1.5 s (300 s of interaction),"
        f" evaluated over the paper's 36 X0 states every 10 trajectories; near-optimal = {ref:.1f} (value "
        "iteration, as in pendulum.md). Time within 5% is the first evaluation at which the mean over runs is "
        "within 5% of near-optimal, with the interval from the first time the upper edge of its 95% CI band is "
        "to the first time the lower edge is.",
        "",
    ]

    def section(title: str, question: str, variants: list[Variant], figure: str, extra: list[str]) -> None:
        rows = _rows(results, variants, ref)
        lines.extend([f"## {title}", "", question, "", *_table(rows, ref), ""])
        lines.extend(
            [_figure(results, variants, ref, title, out_dir / f"beyond-{figure}.png"), "", *extra, ""]
        )

    # 1. replay order
    costs = replay_costs(n=6000 if results["quick"] else 60_000, repeats=1 if results["quick"] else 3)
    rows = {r.name: r for r in _rows(results, REPLAY, ref)}
    base, trajectories = rows.get(REPLAY[0][2]), rows.get(REPLAY[1][2])
    verdicts = []
    for label, _alg, name in REPLAY[2:]:
        row = rows.get(name)
        reference_row = trajectories if label == "backward" else base
        if row is not None and reference_row is not None:
            verdicts.append(f"- **Measured**: {_versus(row, reference_row)}; {_compare(row, reference_row)}.")
    cost_rows = ["| stage | µs per update |", "|---|---|"] + [f"| {k} | {v:.3f} |" for k, v in costs.items()]
    section(
        "Replay order: backward and prioritized",
        "Section V: would replaying samples in backward temporal order, or the most promising first "
        "(prioritized sweeping), learn faster than random order? Backward = every stored trajectory from its "
        "last sample to its first, newest first, N times per stage; prioritized = samples drawn in proportion "
        "to (|δ| + 10⁻⁴)^0.6, importance weight (p_min/p)^0.4, priorities from every sample's |δ| at the "
        "stage's start; sweep = after each update the sample leading into its state gets its new |δ| as "
        "priority. Same N·l·T budget as the paper's.",
        REPLAY,
        "order",
        [*verdicts, "", "Replay cost per update on this machine (one stage, N = 10, |D| = 60 000):", "",
         *cost_rows],
    )  # fmt: skip

    # 2. pruning
    rows = {r.name: r for r in _rows(results, PRUNING, ref)}
    base = rows.get(PRUNING[0][2])
    verdicts = [
        f"- **Measured**: {_versus(r, base)}; {_compare(r, base)}."
        for name, r in rows.items()
        if base is not None and name != base.name
    ]
    manip = _rows(results, PRUNING_MANIPULATOR, None)
    manip_base = manip[0] if manip else None
    manip_lines = ["Manipulator (no near-optimal reference: compared with its own unpruned runs):", ""]
    manip_lines += _table(manip, None)
    manip_lines += [""] + [
        f"- **Measured** (manipulator): {r.name} ends at {r.final:.1f} ± {r.final_half:.1f} against "
        f"{manip_base.final:.1f} ± {manip_base.final_half:.1f} unpruned; {_compare(r, manip_base)}."
        for r in manip[1:]
        if manip_base is not None
    ]
    manip_lines += [
        "",
        _figure(
            results,
            PRUNING_MANIPULATOR,
            None,
            "Pruning, manipulator",
            out_dir / "beyond-pruning-manipulator.png",
        ),
    ]
    section(
        "Database pruning",
        "Section III-A: the N·l·T budget grows with D, so a long-running rig must bound D — drop the oldest "
        "samples (whole trajectories) or cluster old samples into prototypes (k-means per action on (x, x′), "
        "the newest cap/2 samples kept raw, the rest reduced to cap/4 prototypes). How does it affect "
        "learning? A 60 000 cap never prunes on the pendulum (D reaches exactly 60 000), nor do 20 000 and 60 000 "
        "on the manipulator (D reaches 20 000): those runs would equal the unpruned ones.",
        PRUNING,
        "pruning",
        [*verdicts, "", *manip_lines],
    )

    # 3. circular features
    rows = {r.name: r for r in _rows(results, CIRCULAR, ref)}
    extra = []
    if "uniform" in exps and "circular" in exps:
        flat_up, flat_n = _swing_ups(exps["uniform"])
        circ_up, circ_n = _swing_ups(exps["circular"])
        flat_h, circ_h = _hanging_return(exps["uniform"]), _hanging_return(exps["circular"])
        extra = [
            f"- **Measured**: from hanging at [−π, 0], the greedy policy swings up and stays up (within 0.2 rad"
            f" to the end of a 4 s rollout) in **{circ_up} of {circ_n}** runs with circular features against "
            f"**{flat_up} of {flat_n}** on the paper's grid; the final return from that start averages "
            f"{circ_h:.1f} against {flat_h:.1f}.",
        ]
        a, b = rows.get(CIRCULAR[1][2]), rows.get(CIRCULAR[0][2])
        if a is not None and b is not None:
            extra.append(f"- **Measured** (X0 average): {_versus(a, b)}; {_compare(a, b)}.")
    section(
        "Circular features for the angle",
        "pendulum.md found 13 of 20 ER-Q policies staying down at [−π, 0]: the paper's grid puts RBF centres "
        "at −π and +π, the same angle, as far apart as the grid allows. With circular features the distance "
        "to a centre is measured around the circle (11 centres 2π/11 apart, radius = spacing): does the swing-up"
        " from hanging come back, and what does it cost the X0 average?",
        CIRCULAR,
        "circular",
        extra,
    )

    # 4. fitted Q-iteration
    rows = {r.name: r for r in _rows(results, BATCH, ref)}
    a, b = rows.get(BATCH[1][2]), rows.get(BATCH[0][2])
    extra = []
    if a is not None and b is not None:
        extra = [
            f"- **Measured**: {_versus(a, b)}; {_compare(a, b)}. A run takes {a.wall:.0f} s of wall time "
            f"against {b.wall:.0f} s (median): the trees are refitted on all of D after every trajectory.",
        ]
    section(
        "Fitted Q-iteration with extremely randomized trees",
        "Section V: compare ER with another batch method, fitted Q-iteration with a non-parametric "
        "approximator (ref. [11], Ernst et al. 2005). `fqi-trees`: after every trajectory, one Q-iteration "
        "(y = r + γ max Q(x′, ·)) fitted by scikit-learn's ExtraTreesRegressor (10 trees, ≥ 5 samples a leaf, "
        "≤ 1024 leaves a tree) on all samples, inputs (x, u); like online LSPI, the policy improves once per "
        "trajectory.",
        BATCH,
        "fqi",
        extra,
    )

    # 5. footnote 5
    rows = {r.name: r for r in _rows(results, FOOTNOTE, ref)}
    a, b = rows.get(FOOTNOTE[1][2]), rows.get(FOOTNOTE[0][2])
    extra = []
    if a is not None and b is not None:
        extra = [f"- **Measured**: {_versus(a, b)}; {_compare(a, b)}."]
        worst = {
            name: min(run["curve"][-1]["return"] for run in exps["batch-end"]["curves"][alg]["per_run"])
            for label, alg, name in FOOTNOTE
        }
        extra.append(
            "- Worst run's final return: " + "; ".join(f"{n}: {v:.1f}" for n, v in worst.items()) + "."
        )
    section(
        "Q-learning that updates its policy only at the end of each trajectory",
        "Footnote 5: the paper's Q(λ) diverged while ER-Q did not, perhaps because ER holds the policy "
        "constant along a trajectory. `q-batch-end` is the same Q(λ) (α = 0.1, λ = 0.9, the paper's eq. (10) "
        "traces, Watkins' reset), learning on a working copy of θ during the trial; the policy takes it at "
        "the trial's end.",
        FOOTNOTE,
        "batch-end",
        extra,
    )

    # 6. the ER-SARSA sweep
    rows = {r.name: r for r in _rows(results, SARSA, ref)}
    extra = []
    if "sarsa-sweep" in exps and ref is not None:
        extra = [
            "The screen (3 runs per setting, ranked by final mean return):",
            "",
            *_sweep_table(exps["sarsa-sweep"], ref),
            "",
        ]
        a, b = rows.get(SARSA[1][2]), rows.get(SARSA[0][2])
        if a is not None and b is not None:
            best = exps["sarsa-best"]["params"]
            settings = ", ".join(
                f"{k} = {v}" for k, v in best.items() if k in ("alpha", "N", "epsilon_decay")
            )
            reached = a.gap_high <= 0.05 if math.isfinite(a.gap_high) else a.gap <= 0.05
            extra.append(
                f"- **Measured**: the best setting of the screen ({settings}), run {a.runs} times, ends "
                f"{_pct(a.gap)} [{_pct(a.gap_low)}, {_pct(a.gap_high)}] below near-optimal at 300 s against "
                f"{_pct(b.gap)} [{_pct(b.gap_low)}, {_pct(b.gap_high)}] with the paper's settings: "
                + (
                    "**within 5%**."
                    if reached
                    else "**not within 5%**" + (" (its mean is, its CI is not)." if a.gap <= 0.05 else ".")
                )
            )
    section(
        "Can any setting bring ER-SARSA within 5% at 300 s?",
        "pendulum.md measured ER-SARSA 5.8–6.1% below near-optimal at 300 s with the paper's settings. A grid "
        "over α ∈ {0.05, 0.1, 0.2}, N ∈ {10, 20} and ε decay ∈ {0.9886, 0.977} (`POST /api/sweeps`), 3 runs "
        "each, then the best point with the suite's runs.",
        SARSA,
        "sarsa",
        extra,
    )
    path = out_dir / f"{suite.name}.md"
    path.write_text("\n".join(lines) + "\n")
    return path
