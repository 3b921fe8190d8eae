"""``docs/reproduction/<suite>.md``: the figures, a per-algorithm table and the claims table of one run of
a suite, with the command that made it and what it cost; the raw results beside it as JSON."""

from __future__ import annotations

import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import plants
from backend.reproduction import figures
from backend.reproduction.claims import CHECKS, Claim
from backend.reproduction.metrics import catch_rates, gap, greedy_catch_rates, mean_at, time_within
from backend.reproduction.suites import Suite
from backend.reproduction.summary import provenance, summarise

NOTES = {
    "pendulum": (
        "The near-optimal reference is value iteration with bilinear interpolation on the finest grid the lab "
        "ships (its grid, convergence and residual are in backend/services/reference_data and docs/results.md). "
        "Percentages are how far the mean return over X0 is below it; times 'within' a band are from when the "
        "mean stays within it to the end."
    ),
    "manipulator": (
        "No near-optimal reference: value iteration on a 4-D grid fine enough to trust is not tractable "
        "here, so 'good' is measured against the best mean any ER variant reached in the same experiment."
    ),
    "goalkeeper": (
        "Shots that miss the goal ('wide') are left out of the catch rate; the first 25 shots are partly led "
        "by the heuristic controller (easy missions, 0.08 s less guidance per shot)."
    ),
    "realtime-pendulum": (
        "Learning trials start from states reached by ±u_max for random intervals and evaluation drives the "
        "rig to each state of the real-system X0 with a heuristic controller, as in the paper; the rig is the "
        "emulated one (`erlab rig serve`, friction, stiction and sensor noise on) over Zenoh on loopback, in "
        "real time. Its X0 differs from the simulation's, so the returns are not comparable with Fig. 4. The "
        "dashed line is value iteration on the model (no friction, no noise) from exactly X0; the rig's "
        "evaluation starts wherever the heuristic controller's approach ends (near each X0 state, within its "
        "tolerance) and the rig has friction, so learned policies can end slightly above that line: it is a "
        "scale, not a bound."
    ),
}


WHY_NOT = {
    "ER-SARSA reliably": (
        "ER-SARSA's target uses the next action stored with each sample, so on replay it estimates the value of "
        "the policies that collected the data — a mixture of all past ε-greedy policies, the early ones poor, and"
        " the stored next actions random with probability 0.39 on average after trajectory 200 — rather than of "
        "the current greedy policy, as ER-Q's max does. The loss is spread over the whole evaluation set, not one"
        " failing start (8 seeds: 112–181 below the reference on each of its 12 worst starts, where ER-Q loses "
        "1–35 but for the resting start [−π, 0], 436). Decaying ε twice as fast (`--set epsilon_decay=0.977`, 8 "
        "seeds) made ER-SARSA worse (6.7% against 5.7%) while ER-Q improved (2.1% against 2.4%): with less "
        "randomness the stored next actions come from the early greedy policies instead, so it is their "
        "staleness, not only their randomness. The paper, too, finds ER-SARSA slightly worse. The issue's 9% "
        "bound at 60 s holds, its 5% at 300 s not."
    ),
    "Q(λ) diverges": (
        "With the paper's eq. (10) traces (decay λ, no γ) and Watkins' reset on exploratory actions, Q(λ) "
        "learned slowly in every run and never diverged. The paper blames the policy changing along a "
        "trajectory, which it does here too; its exact trace variant or step size may differ."
    ),
    "LSPI reaches": (
        "LSPI here solves LSTD-Q exactly over all samples after every trajectory with a ridge of 1e-6, and is "
        "within 2.5% of near-optimal well before 300 s, earlier than ER-Q. The paper does not give its LSPI "
        "regularisation or sample handling, so its slower LSPI is not pinned down."
    ),
    "From pointing down": (
        "[−π, 0] is an equilibrium: a policy that answers it with u = 0 stays down, which costs clearly more "
        "than swinging up (see the returns measured), yet many learned approximators prefer u = 0 at exactly "
        "that state. Every run's first greedy action there decides it (beyond.md: all that pushed swung up, "
        "all that answered 0 stayed down): pushing is worth only slightly more than waiting there, so a smooth "
        "fit can lean either way. It is not the grid's ±π seam: circular features, which remove the seam, "
        "stay down at least as often (beyond.md). The exact state is a knife-edge: from 25 hanging starts around "
        "it (±0.2 rad, ±1 rad/s) the same 20 policies swing up from 96% of them (beyond.md). The policies that "
        "do swing up stabilise in about 1-1.6 s, as "
        "the paper's single run does; X0 averages over 36 states, so this one costs the mean little."
    ),
    "Replaying whole trajectories": (
        "Trajectory replay is not faster for both algorithms here; the two replay kinds' curves lie within each "
        "other's min-max bands, so 20 runs do not resolve the difference the paper saw."
    ),
    "ER-Q-learning on trajectories learns slower": (
        "On the emulated rig ER-Q on trajectories converges no slower than the others. The paper suspected the real rig's "
        "noise or its non-uniform start states; the emulation has both (sensor noise, ±u_max starts) but not "
        "the real rig's unmodelled effects, which remain the likely cause."
    ),
}
"""Why a claim did not reproduce, by the start of its text: written under the claims when it did not."""


def _why_not(claims: list[Claim]) -> list[str]:
    missed = [c for c in claims if c.verdict == "not reproduced"]
    if not missed:
        return []
    lines = ["## Differences from the paper", ""]
    for c in missed:
        why = next(
            (text for start, text in WHY_NOT.items() if c.paper.startswith(start)), "Not explained here."
        )
        lines += [f"- **{c.paper}** — measured {c.measured}. {why}", ""]
    return lines


def _num(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.1f}"


def _summary_rows(curves: dict[str, Any], reference: float | None) -> list[str]:
    rows = [
        "| algorithm | runs | mean at 60 s | mean at 300 s | final mean ± 95% CI | stays within 5% of near-optimal from |",
        "|---|---|---|---|---|---|",
    ]
    for name, c in curves.items():
        if not c["time"]:
            rows.append(f"| {name} | 0 | | | | |")
            continue
        high, low = c["ci_high"][-1], c["ci_low"][-1]
        half = math.nan if high is None or low is None else (high - low) / 2
        within = time_within(c, reference, 0.05) if reference is not None else None
        rows.append(
            f"| {name} | {c['runs']} | {_num(mean_at(c, 60))} | {_num(mean_at(c, 300))} | "
            f"{c['mean'][-1]:.1f} ± {half:.1f} | "
            + ("n/a" if reference is None else ("never" if within is None else f"{within:.0f} s"))
            + " |"
        )
    return rows


def _claims_table(claims: list[Claim]) -> list[str]:
    rows = ["| paper's claim | measured how | measured | verdict |", "|---|---|---|---|"]
    for c in claims:
        verdict = f"**{c.verdict}**" + (f" ({c.note})" if c.note else "")
        rows.append(f"| {c.paper} | {c.measure} | {c.measured} | {verdict} |")
    return rows


SUMMARISED = frozenset({"beyond"})
"""Suites whose raw results are too big for git (beyond's were 18 MB): git keeps their summary."""


def write(suite: Suite, results: dict[str, Any], *, out_dir: Path, command: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    results = {**results, "command": results.get("command") or command}  # the command that ran the runs
    if suite.name in SUMMARISED:
        # first: the raw results are the work (beside the summary git keeps, ignored by git)
        if not results.get("summary"):
            (out_dir / f"{suite.name}-raw.json").write_text(json.dumps(results))
        results = {**summarise(results), "summary": True}
    (out_dir / f"{suite.name}.json").write_text(json.dumps(results))
    if suite.name == "beyond":
        from backend.reproduction.beyond import write_beyond

        return write_beyond(suite, results, out_dir=out_dir, command=command)
    spec = plants.spec(suite.plant)
    reference = results["reference"].get("mean_return")
    claims = CHECKS[suite.name](results)
    lines = [
        f"# Reproduction: {suite.title} (paper {suite.section})",
        "",
        f"Generated by {provenance(results, command)} on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} — "
        f"{results['runs']} runs per algorithm{' (QUICK: a smoke run, not the paper-size experiment)' if results['quick'] else ''}, "
        f"wall time {results['wall_seconds'] / 60:.1f} min on {os.cpu_count()} cores "
        f"({platform.processor() or platform.machine()}).",
        "",
        NOTES[suite.name],
        "",
        "## Claims",
        "",
        *_claims_table(claims),
        "",
        *_why_not(claims),
    ]
    all_curves: dict[str, Any] = {}
    for label, entry in results["experiments"].items():
        curves = entry["curves"]
        all_curves.update(curves)
        png = figures.learning_curves(
            curves,
            reference=reference,
            title=f"{suite.plant}: {', '.join(curves)} ({results['runs']} runs)",
            path=out_dir / f"{suite.name}-{label}.png",
        )
        lines += [
            f"## Experiment `{label}` (lab experiment {entry['experiment']}, {entry['trajectories']} trajectories"
            f", {entry['wall_seconds'] / 60:.1f} min)",
            "",
            f"![{label}]({png.name})",
            "",
        ]
        if entry["failed"]:
            lines += [f"Runs that did not finish: {json.dumps(entry['failed'])}", ""]
        if "rollout" in entry:
            rollout = entry["rollout"]
            fig = figures.trajectory(
                rollout,
                state_names=list(spec.state_names),
                action_names=list(spec.action_names),
                title=f"greedy policy of session {rollout['session']} from {list(suite.rollout_start or ())}",
                path=out_dir / f"{suite.name}-trajectory.png",
            )
            lines += [
                f"Trajectory under the learned policy (return {rollout['return']:.1f}):",
                "",
                f"![trajectory]({fig.name})",
                "",
            ]
        if "trials" in entry and suite.plant == "goalkeeper":
            fig = figures.catch_rate(
                catch_rates(entry["trials"]),
                title="catch rate over shots",
                path=out_dir / f"{suite.name}-catch-rate.png",
                greedy=greedy_catch_rates(entry.get("evaluations", {})),
            )
            lines += [f"![catch rate]({fig.name})", ""]
        if "policy" in entry:
            fig = figures.policy_map(
                entry["policy"],
                entry.get("samples", []),
                title=f"greedy policy of session {entry['policy']['session']} after {entry['policy']['l']} shots",
                path=out_dir / f"{suite.name}-policy.png",
            )
            lines += [f"![policy]({fig.name})", ""]
    lines += ["## Per algorithm", "", *_summary_rows(all_curves, reference), ""]
    if reference is not None:
        ref_entry = results["reference"]
        residual = (
            f", residual to the grid-refinement limit {ref_entry['residual']:.2f}"
            if ref_entry.get("residual") is not None
            else ""
        )
        lines += [
            f"Near-optimal average return over X0: {reference:.1f} ({ref_entry.get('grid')}² grid{residual}).",
            "",
        ]
        gaps = {n: gap(c["mean"][-1], reference) for n, c in all_curves.items() if c["mean"]}
        lines += ["Final gap to it: " + ", ".join(f"{n} {100 * g:.1f}%" for n, g in gaps.items()) + ".", ""]
    path = out_dir / f"{suite.name}.md"
    path.write_text("\n".join(lines))
    return path
