"""``docs/reproduction/beyond.md``: the questions the paper leaves open (Section V, footnote 5), each answered
by the suite's measurements (``suites.SUITES["beyond"]``) against uniform ER with the paper's settings —
curves with CI bands; returns early, over the run and at the end; when the mean stays within 5% and 2.5% of
near-optimal (bootstrap intervals over runs); every variant against its baseline by a paired test on the
seeds they share — and a verdict table at the top that states each answer with its evidence and confidence."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

from backend.reproduction.beyond_deep import deep_manipulator_section, deep_section
from backend.reproduction.beyond_report import (
    Report,
    compared,
    evidence,
    grouped,
    speed_answer,
    sweep_table,
    ties,
)
from backend.reproduction.comparison import Variant, gap_text, pct
from backend.reproduction.metrics import gap
from backend.reproduction.replay_costs import replay_costs
from backend.reproduction.stats import fisher, p_text, paired_values
from backend.reproduction.suites import Suite
from backend.reproduction.summary import provenance
from backend.reproduction.swing_up import (
    NEIGHBOURHOOD_TEXT,
    hanging_return,
    neighbourhood,
    pushed_iff_up,
    swing_ups,
)

REPLAY: list[Variant] = [
    ("uniform", "er-q-samples", "random samples (paper, Alg. 2)"),
    ("uniform", "er-q-trajectories", "random trajectories (paper, Alg. 3)"),
    ("backward", "er-q-trajectories", "backward trajectories"),
    ("prioritized", "er-q-samples", "prioritized, weights ÷ their max (Schaul; β 0.4)"),
    ("sweeping", "er-q-samples", "prioritized ÷ max + predecessor sweep"),
    ("prioritized-uncorrected", "er-q-samples", "prioritized, no importance correction (β 0)"),
    ("prioritized-mean", "er-q-samples", "prioritized, weights ÷ their mean (β 0.4)"),
    ("prioritized-annealed", "er-q-samples", "prioritized, weights ÷ their mean, β 0.4 → 1"),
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
    ("fqi", "fqi-trees", "FQI, Ernst et al.'s settings"),
    ("fqi-cheap", "fqi-trees", "FQI, cheap settings (first measured)"),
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
        "Schaul et al.'s importance weights (p_min / p)^β are normalised by the largest, that of the least "
        "likely sample, so with β = 0.4 the typical update takes a small fraction of the step α that uniform "
        "replay takes (the mean weight under the draw is ~0.08 here): that, not the order it draws in, is "
        "why prioritized replay with Schaul's weights learns later. Drawing by |δ| itself learns faster early "
        "— with the correction off, or with the weights divided by their mean so that the expected step is "
        "α again — and ends where uniform replay ends, at about twice its cost per run. What each change to "
        "Schaul's rule does alone is in the last two rows of the paired table. The lab's default prioritized "
        "replay is now the compensated, annealed one."
    ),
    "pruning": (
        "A cap keeps the newest samples raw, and those come from the recent, greedier policies (ε is about 0.1 "
        "by the end), which visit little of the state space; the regions the evaluation starts from lose their "
        "samples (dropped) or keep only averages of them (prototypes), and the policy there degrades the more, "
        "the smaller the cap. Before D reaches the cap the runs equal the unpruned ones (same seeds): the "
        "identical early returns in the paired table."
    ),
    "fqi": (
        "Fully grown trees resolve the small action gaps of a 5 ms step that the cheap configuration's wide "
        "leaves average away, and many iterations propagate the return further back (γ^200 ≈ 0.02); "
        "between refits FQI's policy does not improve, which costs it early in the run. An independent offline "
        "check on the stored samples of one ER-Q run (Ernst's settings, 200–300 iterations from scratch) reached "
        "3.1–4.1% below near-optimal."
    ),
}
"""What the measurements suggest, by section: printed under its verdicts, labelled as a hypothesis."""


def _header(report: Report, suite: Suite, command: str) -> list[str]:
    results, ref = report.results, report.reference
    reference = results["reference"]
    residual = (
        f" (its residual to the grid-refinement limit {reference['extrapolated']:.1f} is "
        f"{reference['residual']:.2f}, {pct(reference['residual_fraction'])}: below every gap reported)"
        if reference.get("residual") is not None
        else ""
    )
    near = "n/a" if ref is None else f"{ref:.1f}"
    return [
        f"# {suite.title}",
        "",
        f"Written by {provenance(results, command)} (runs per variant in each table's `runs` column, "
        f"{results['wall_seconds'] / 60:.1f} min of runs on {os.cpu_count()} cores, {platform.machine()}"
        + (", **quick: too few runs and trajectories to read anything from**" if results["quick"] else "")
        + "). Every variant ran through the lab's REST API as an experiment of the same seeds; `beyond.json` "
        "keeps what this report is computed from (`erlab reproduce beyond --from docs/reproduction/beyond.json` "
        "rewrites it without a lab). Pendulum unless said: 200 trajectories of 1.5 s (300 s of interaction), "
        f"evaluated over the paper's 36 X0 states every 10 trajectories; near-optimal = {near} (value "
        f"iteration on a {reference.get('grid')}² grid{residual}).",
        "",
        "How it is measured: *at 15/30/60 s* and *final* are mean returns over runs; *mean over the run* is the "
        "area under a run's curve divided by its 300 s (a variant that learns earlier has the larger one at "
        "the same final return); *stays within 5%* is the first evaluation from which the mean over runs "
        "stays within 5% of near-optimal to the end (not the first crossing), with a 95% bootstrap interval "
        "over runs (4 000 resamples). Each variant is compared with its baseline on the seeds they share: the "
        "mean paired difference with a 95% paired-bootstrap interval and the two-sided Wilcoxon signed-rank p "
        "(bold below 0.05; no correction for the number of tests, so read p near 0.05 with care).",
        "",
    ]


def write_beyond(suite: Suite, results: dict[str, Any], *, out_dir: Path, command: str) -> Path:
    report = Report(results, out_dir)
    exps = results["experiments"]
    ref = report.reference

    # 1. replay order
    costs = replay_costs(n=6000 if results["quick"] else 60_000, repeats=1 if results["quick"] else 3)
    names = [v[2] for v in REPLAY]
    rows = report.rows(REPLAY)
    against_random = [(names[1], names[0]), (names[2], names[1])] + [(n, names[0]) for n in names[3:]]
    # what each change to Schaul et al.'s rule does alone: the step compensated, then β annealed
    ablations = [(names[6], names[3]), (names[7], names[6])]
    order = compared(rows, against_random + ablations)
    random_order = order[: len(order) - len(compared(rows, ablations))]
    cost_rows = ["| stage | µs per update |", "|---|---|"] + [f"| {k} | {v:.3f} |" for k, v in costs.items()]
    report.section(
        "Replay order: backward and prioritized",
        "Section V: would replaying samples in backward temporal order, or the most promising first "
        "(prioritized sweeping), learn faster than random order? Backward = every stored trajectory from its "
        "last sample to its first, newest first, N times per stage; prioritized = samples drawn in proportion "
        "to (|δ| + 10⁻⁴)^0.6, importance weight (p_min/p)^β normalised by the largest (Schaul et al.; the step "
        "shrinks) or by their mean under the draw at each stage's start (the expected step stays α), β fixed or "
        "annealed from 0.4 to 1 over the 200 trajectories; priorities from every "
        "sample's |δ| at the stage's start and each drawn sample's refreshed after its update; sweep = after "
        "each update the sample leading into its state gets its new |δ| as priority. Same N·l·T budget as the "
        "paper's.",
        REPLAY,
        "order",
        order,
        ["", "Replay cost per update on this machine (one stage, N = 10, |D| = 60 000):", "", *cost_rows],
        NOTES["order"],
    )
    report.verdict("Does backward or prioritized replay learn faster than random order? (V)",
                   *speed_answer(random_order[1:]))  # fmt: skip

    # 2. pruning
    names = [v[2] for v in PRUNING]
    pruning = compared(report.rows(PRUNING), [(n, names[0]) for n in names[1:]])
    report.section(
        "Database pruning",
        "Section III-A: the N·l·T budget grows with D, so a long-running rig must bound D — drop the oldest "
        "samples (whole trajectories) or cluster old samples into prototypes (k-means per action on (x, x′), "
        "the newest cap/2 samples kept raw, the rest reduced to cap/4 prototypes). How does it affect "
        "learning? A 60 000 cap never prunes on the pendulum (D reaches exactly 60 000), nor do 20 000 and "
        "60 000 on the manipulator (D reaches 20 000): those runs would equal the unpruned ones.",
        PRUNING,
        "pruning",
        pruning,
        [],
        NOTES["pruning"],
    )
    names = [v[2] for v in PRUNING_MANIPULATOR]
    manipulator = compared(report.rows(PRUNING_MANIPULATOR, judged=False), [(n, names[0]) for n in names[1:]])
    report.section(
        "Database pruning on the manipulator",
        "The same caps on the two-link manipulator, where D reaches 20 000 (no near-optimal reference: each "
        "cap against its own unpruned runs).",
        PRUNING_MANIPULATOR,
        "pruning-manipulator",
        manipulator,
        [],
        judged=False,
    )
    both = pruning + manipulator
    report.verdict(
        "How does bounding D (oldest first, or prototypes) affect learning? (III-A)",
        grouped(both, name=lambda c: c.variant.name + (" (manipulator)" if c in manipulator else "")),
        "; ".join(f"{c.variant.name}: {evidence(c, decisive=True)}" for c in both),
        min((c.tests["final return"].p for c in pruning), default=None),
        "the manipulator's 4 runs cannot resolve p < 0.05 (a signed-rank test of 4 pairs gives at least 0.125)"
        if manipulator
        else "",
    )

    # 3. circular features
    extra: list[str] = []
    names = [v[2] for v in CIRCULAR]
    circular = compared(report.rows(CIRCULAR), [(names[1], names[0])])
    if "uniform" in exps and "circular" in exps:
        flat_up, flat_n, flat_push = swing_ups(exps["uniform"])
        circ_up, circ_n, circ_push = swing_ups(exps["circular"])
        p = fisher(circ_up, circ_n, flat_up, flat_n)
        (flat_h, flat_runs), (circ_h, circ_runs) = (
            hanging_return(exps["uniform"], "er-q-samples"),
            hanging_return(exps["circular"], "er-q-samples"),
        )
        decided = pushed_iff_up(exps["uniform"]) and pushed_iff_up(exps["circular"])
        around = neighbourhood(exps["uniform"]), neighbourhood(exps["circular"])
        extra = [
            "",
            f"- **Measured**: from hanging at [−π, 0], the greedy policy swings up and stays up (within 0.2 rad"
            f" to the end of a 4 s rollout) in **{circ_up} of {circ_n}** runs with circular features against "
            f"**{flat_up} of {flat_n}** on the paper's grid (Fisher exact {p_text(p)}: "
            + ("not resolved" if p >= 0.05 else "resolved")
            + f"); the final return from that start averages {circ_h:.1f} over the {circ_runs} ER-Q runs "
            f"against {flat_h:.1f} over {flat_runs}.",
            (
                f"- **Measured**: the first greedy action at [−π, 0] decides it: every run that pushed "
                f"({flat_push} + {circ_push}) swung up and every run that answered u = 0 stayed down. "
                if decided
                else "- **Measured**: the first greedy action at [−π, 0] does not alone decide the swing-up. "
            )
            + "[−π, 0] is an equilibrium where pushing is worth only slightly more than waiting, so a smooth "
            "fit can lean either way there; removing the ±π seam does not bring the swing-up back (its runs "
            "stay down at least as often), so the seam is not the cause pendulum.md once gave.",
        ]
        flat_near, circ_near = around
        if flat_near is not None and circ_near is not None:
            test = paired_values("swing-up fraction", circ_near[0], circ_near[1], flat_near[0], flat_near[1])
            extra.append(
                f"- **Measured** on a neighbourhood ({NEIGHBOURHOOD_TEXT}): each run's policy swings up from "
                f"{100 * circ_near[0].mean():.0f}% of those starts with circular features against "
                f"{100 * flat_near[0].mean():.0f}% on the paper's grid (per run: paired difference "
                f"{100 * test.difference:+.0f} points [{100 * test.low:+.0f}, {100 * test.high:+.0f}], Wilcoxon "
                f"{p_text(test.p)}, {test.pairs} seeds)."
            )
            p = test.p
            circ_up, flat_up = round(100 * circ_near[0].mean()), round(100 * flat_near[0].mean())
            circ_n = flat_n = 100
        else:
            extra.append("- One exact start is a knife-edge test: a neighbourhood of hanging starts is the "
                         "measurement to make (`Suite.neighbourhood`; these runs predate it).")  # fmt: skip
        near = flat_near is not None and circ_near is not None
        counted = (
            f"policies swing up from {circ_up}% of 25 hanging starts with circular features against "
            f"{flat_up}% on the paper's grid (mean over runs)"
            if near
            else f"{circ_up}/{circ_n} runs swing up from [−π, 0] with circular features against {flat_up}/{flat_n}"
        )
        better = (circ_up > flat_up) and p < 0.05
        report.verdict(
            "Do circular angle features bring back the swing-up from hanging? (pendulum.md)",
            ("yes: " if better else "no: ")
            + counted
            + (f"; X0 average final {circular[0].end()}" if circular else ""),
            ("paired Wilcoxon " if near else "Fisher ")
            + p_text(p)
            + (f"; X0 average {evidence(circular[0], decisive=True)}" if circular else ""),
            p,
            "" if near else "from one exact start",
        )
    report.section(
        "Circular features for the angle",
        "pendulum.md found 13 of 20 ER-Q policies staying down at [−π, 0]: the paper's grid puts RBF centres "
        "at −π and +π, the same angle, as far apart as the grid allows. With circular features the distance "
        "to a centre is measured around the circle (11 centres 2π/11 apart, radius = spacing): does the "
        "swing-up from hanging come back, and what does it cost the X0 average?",
        CIRCULAR,
        "circular",
        circular,
        extra,
    )

    # 4. fitted Q-iteration
    names = [v[2] for v in BATCH]
    rows = report.rows(BATCH)
    batch = compared(rows, [(names[1], names[0]), (names[2], names[0]), (names[1], names[2])])
    extra = []
    ernst = next((c for c in batch if c.variant.name == names[1] and c.baseline.name == names[0]), None)
    if ernst is not None:
        a, b = ernst.variant, ernst.baseline
        runs = a.runs.returns.shape[0]
        walls = [
            s["finished_at"] - s["started_at"]
            for s in exps["fqi"]["sessions"]
            if s.get("finished_at") and s.get("started_at")
        ]
        iterations = sorted({s["updates"] for s in exps["fqi"]["sessions"] if s.get("updates") is not None})
        extra = [
            f"- **Compute**: a run of FQI at Ernst's settings took {min(walls):.0f}–{max(walls):.0f} s of wall "
            f"time ({min(walls) / b.wall:.0f}× ER-Q's {b.wall:.0f} s median; the shortest ran two to the 2 "
            "cores as ER-Q's runs did, the longest beside other work)"
            + (f", {'/'.join(str(i) for i in iterations)} Q-iterations a run" if iterations else "")
            + f" — growing 50 fully grown trees per action is the cost, so {runs} runs here, not "
            f"{b.runs.returns.shape[0]}."
        ]
        report.verdict(
            "Does ER beat fitted Q-iteration with trees? (V, ref. [11])",
            f"FQI at Ernst's settings — {ernst.summary()}; ends {gap_text(a.gap())} below near-optimal against "
            f"ER-Q's {gap_text(b.gap())}, at {min(walls) / b.wall:.0f}× the wall time",
            evidence(ernst, decisive=True),
            ernst.strongest_p(),
            f"{runs} FQI runs" if runs < 10 else "",
        )
    report.section(
        "Fitted Q-iteration with extremely randomized trees",
        "Section V: compare ER with another batch method, fitted Q-iteration with a non-parametric "
        "approximator (ref. [11], Ernst et al. 2005). `fqi-trees` at Ernst et al.'s settings (the lab's "
        "defaults): 50 extremely randomized trees per discrete action on the state, fully grown (n_min = 2), "
        "every input tried at each split; every 20 trajectories a refit of up to 20 Q-iterations on all "
        "samples (y = r + γ max Q(x′, ·)), each warm-started from the last (200 iterations over the run, as "
        "many as Ernst's offline runs), ended early when the greedy action changes on < 0.2% of the stored "
        "successor states; between refits the policy is fixed, as an FQI user on a rig would run it. The cheap "
        "settings first measured here (one iteration after every trajectory, 10 joint trees, ≥ 5 samples a "
        "leaf, ≤ 1024 leaves) are kept beside it.",
        BATCH,
        "fqi",
        batch,
        extra,
        NOTES["fqi"],
    )

    # 5. footnote 5
    names = [v[2] for v in FOOTNOTE]
    footnote = compared(report.rows(FOOTNOTE), [(names[1], names[0])])
    extra = []
    if footnote and "batch-end" in exps:
        worst = {
            name: min(run["curve"][-1]["return"] for run in exps["batch-end"]["curves"][alg]["per_run"])
            for label, alg, name in FOOTNOTE
        }
        extra = ["- Worst run's final return: " + "; ".join(f"{n}: {v:.1f}" for n, v in worst.items()) + "."]
        report.verdict(
            "Does Q(λ) diverge because its policy changes along a trajectory? (footnote 5)",
            f"neither diverged; holding the policy to the trajectory's end — {footnote[0].summary()}",
            evidence(footnote[0], decisive=True),
            footnote[0].strongest_p(),
            "over the run only" if not footnote[0].tests["final return"].resolved else "",
        )
    report.section(
        "Q-learning that updates its policy only at the end of each trajectory",
        "Footnote 5: the paper's Q(λ) diverged while ER-Q did not, perhaps because ER holds the policy "
        "constant along a trajectory. `q-batch-end` is the same Q(λ) (α = 0.1, λ = 0.9, the paper's eq. (10) "
        "traces, Watkins' reset), learning on a working copy of θ during the trial; the policy takes it at "
        "the trial's end.",
        FOOTNOTE,
        "batch-end",
        footnote,
        extra,
    )

    # 6. what a user would pick instead: deep RL
    deep_section(report)
    deep_manipulator_section(report)

    # 7. the ER-SARSA sweep
    names = [v[2] for v in SARSA]
    rows = report.rows(SARSA)
    sarsa = compared(rows, [(names[1], names[0])])
    extra = []
    if "sarsa-sweep" in exps and ref is not None:
        sweep = exps["sarsa-sweep"]["sweep"]
        per_point = sweep["spec"]["runs"]
        top = sweep["points"][sweep["ranking"][0]]
        extra = [
            "",
            f"The screen ({per_point} runs per setting, ranked by final mean return; "
            f"{ties(exps['sarsa-sweep'])} of the other {len(sweep['ranking']) - 1} points' 95% CIs overlap the "
            "top one's, so the ranking is mostly noise):",
            "",
            *sweep_table(exps["sarsa-sweep"], ref),
            "",
        ]
        best = rows.get(names[1])
        if best is not None:
            settings = ", ".join(f"{k} = {v}" for k, v in top["params"].items())
            shrink = top["score"]["value"] - best.final.value
            extra.append(
                f"- **Measured**: the screen's top point ({settings}) scored {top['score']['value']:.1f} "
                f"({pct(gap(top['score']['value'], ref))} below near-optimal) on its {per_point} runs; re-measured"
                f" over {best.runs.returns.shape[0]} runs it ends at {best.final.value:.1f}, "
                f"{gap_text(best.gap())} below: {shrink:.1f} lower than its screen score (the winner's curse). "
                f"It stays within 5% {best.stay_5.seconds()}."
            )
            if sarsa and sarsa[0].identical:
                extra.append(
                    "- The top point is the paper's own setting and the re-measurement ran the baseline's seeds, "
                    "so its runs are bit-identical to the baseline's: the suite now re-measures a sweep's best "
                    "point on fresh seeds (1 000 on)."
                )
            report.verdict(
                "Can any setting bring ER-SARSA within 5% of near-optimal at 300 s? (pendulum.md)",
                f"not found: the best of {len(sweep['ranking'])} settings ends {gap_text(best.gap())} below, "
                f"stays within 5% {best.stay_5.seconds()}",
                f"{per_point} runs a point, the top one re-measured over {best.runs.returns.shape[0]}",
                None,
                "a 12-point grid, not an exhaustive search",
            )
    report.section(
        "Can any setting bring ER-SARSA within 5% at 300 s?",
        "pendulum.md measured ER-SARSA 5.8–6.1% below near-optimal at 300 s with the paper's settings. A grid "
        "over α ∈ {0.05, 0.1, 0.2}, N ∈ {10, 20} and ε decay ∈ {0.9886, 0.977} (`POST /api/sweeps`), then the "
        "best point with the suite's runs.",
        SARSA,
        "sarsa",
        sarsa,
        extra,
    )
    table = [
        "## Verdicts",
        "",
        "| Section V question | answer | evidence | confidence |",
        "|---|---|---|---|",
    ]
    lines = [*_header(report, suite, command), *table, *report.verdicts, "", *report.lines]
    path = out_dir / f"{suite.name}.md"
    path.write_text("\n".join(lines) + "\n")
    return path
