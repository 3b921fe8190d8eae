"""A variant's measurements and its paired comparison with a baseline, as the beyond report tabulates them:
returns early (15/30/60 s), over the whole run (AUC) and at the end, the gap to near-optimal, when the mean
*stays* within 5% and 2.5% of it (bootstrap intervals over runs), and for each comparison the paired
difference on the shared seeds with its Wilcoxon p."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from backend.reproduction.stats import (
    Interval,
    Paired,
    Runs,
    gap,
    mean_interval,
    p_text,
    paired,
    runs_of,
    stay_time,
)

Variant = tuple[str, str, str]
"""(plan label, algorithm, name in the report)."""

COMPARED = ("return at 15 s", "return at 30 s", "mean return over the run (AUC)", "final return")
"""What every comparison tests: how early, how much over the run, and where it ends."""
EARLY = COMPARED[:2]


@dataclass(frozen=True, eq=False)
class Row:
    """One variant's runs and what the report measures on them."""

    name: str
    runs: Runs
    wall: float
    """Median wall time of a run (s)."""
    reference: float | None

    @cached_property
    def final(self) -> Interval:
        return mean_interval(self.runs.final())

    @cached_property
    def auc(self) -> float:
        return float(self.runs.auc().mean())

    def at(self, t: float) -> float:
        return float(self.runs.at(t).mean()) if t <= self.runs.times[-1] + 1e-9 else math.nan

    def gap(self) -> Interval:
        """The final gap to near-optimal (its interval from the final return's)."""
        ref = self.reference if self.reference is not None else math.nan
        return Interval(gap(self.final.value, ref), gap(self.final.high, ref), gap(self.final.low, ref))

    @cached_property
    def stay_5(self) -> Interval:
        return stay_time(self.runs, self.reference or math.nan, 0.05)

    @cached_property
    def stay_2_5(self) -> Interval:
        return stay_time(self.runs, self.reference or math.nan, 0.025)


def row_of(results: dict[str, Any], variant: Variant, reference: float | None) -> Row | None:
    label, algorithm, name = variant
    entry = results["experiments"].get(label)
    if entry is None or algorithm not in entry["curves"]:
        return None
    runs = runs_of(entry["curves"][algorithm])
    if runs is None:
        return None
    walls = [
        s["finished_at"] - s["started_at"]
        for s in entry["sessions"]
        if s["algorithm"] == algorithm and s.get("finished_at") and s.get("started_at")
    ]
    return Row(name, runs, float(np.median(walls)) if walls else math.nan, reference)


def pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{100 * value:.1f}%"


def gap_text(interval: Interval) -> str:
    return f"{pct(interval.value)} [{pct(interval.low)}, {pct(interval.high)}]"


def variant_table(rows: list[Row]) -> list[str]:
    """One line per variant; the near-optimal columns only where there is a reference."""
    judged = bool(rows) and rows[0].reference is not None
    head = "| variant | runs | at 15 s | at 30 s | at 60 s | mean over the run | final [95% CI] |"
    rule = "|---|---|---|---|---|---|---|"
    if judged:
        head += " final gap [95% CI] | stays within 5% [95% CI] | stays within 2.5% [95% CI] | wall per run |"
        rule += "---|---|---|---|"
    out = [head, rule]
    for r in rows:
        line = (
            f"| {r.name} | {r.runs.returns.shape[0]} | {r.at(15):.1f} | {r.at(30):.1f} | {r.at(60):.1f} | "
            f"{r.auc:.1f} | {r.final.value:.1f} [{r.final.low:.1f}, {r.final.high:.1f}] |"
        )
        if judged:
            line += f" {gap_text(r.gap())} | {r.stay_5.seconds()} | {r.stay_2_5.seconds()} | {r.wall:.1f} s |"
        out.append(line)
    return out


@dataclass(frozen=True, eq=False)
class Comparison:
    variant: Row
    baseline: Row
    tests: dict[str, Paired]

    @property
    def identical(self) -> bool:
        return all(t.identical for t in self.tests.values())

    def early(self) -> str:
        """faster / slower / no difference resolved / mixed, from the returns at 15 and 30 s."""
        signs = {int(np.sign(self.tests[m].difference)) for m in EARLY if self.tests[m].resolved}
        if not signs:
            return "no difference resolved"
        return "mixed" if len(signs) > 1 else "faster" if signs == {1} else "slower"

    def end(self) -> str:
        test = self.tests["final return"]
        if not test.resolved:
            return "no difference resolved"
        return "higher" if test.difference > 0 else "lower"

    def over_run(self) -> str:
        test = self.tests["mean return over the run (AUC)"]
        if not test.resolved:
            return "no difference resolved"
        return "higher" if test.difference > 0 else "lower"

    def summary(self) -> str:
        """early / over the run / at the end, in three words each."""
        if self.identical:
            return "identical runs"
        return f"early: {self.early()}; over the run: {self.over_run()}; final: {self.end()}"

    def strongest_p(self) -> float:
        return min(t.p for t in self.tests.values())


def compare(variant: Row, baseline: Row) -> Comparison:
    return Comparison(variant, baseline, {m: paired(variant.runs, baseline.runs, m) for m in COMPARED})


def _cell(test: Paired) -> str:
    if test.identical:
        return "identical"
    text = f"{test.difference:+.1f} [{test.low:+.1f}, {test.high:+.1f}], {p_text(test.p)}"
    return f"**{text}**" if test.resolved else text


def comparison_table(comparisons: list[Comparison]) -> list[str]:
    """Variant − baseline on each statistic: the mean paired difference [95% bootstrap CI] and the
    Wilcoxon signed-rank p on the shared seeds (bold: p < 0.05); Welch's t where no seeds are shared."""
    out = [
        "| variant − baseline | pairs | " + " | ".join(COMPARED) + " |",
        "|---|---|" + "---|" * len(COMPARED),
    ]
    for c in comparisons:
        pairs = c.tests[COMPARED[0]].pairs
        cells = " | ".join(_cell(c.tests[m]) for m in COMPARED)
        out.append(f"| {c.variant.name} − {c.baseline.name} | {pairs or 'none (Welch)'} | {cells} |")
    return out


MIN_RESOLVING_PAIRS = 6
"""Below this many pairs a Wilcoxon signed-rank test cannot reach p < 0.05 at all (its smallest p is 2/2^n)."""


def sentence(c: Comparison) -> str:
    """The comparison in words, every claim with its test."""
    if c.identical:
        return (
            f"{c.variant.name} and {c.baseline.name} are the same runs (every paired return equal to the last "
            "bit): nothing is compared"
        )
    parts = []
    for metric in COMPARED:
        t = c.tests[metric]
        if t.identical:
            parts.append(f"identical {metric}")
        elif t.resolved:
            word = "higher" if t.difference > 0 else "lower"
            parts.append(f"{word} {metric} ({t.difference:+.1f}, {p_text(t.p)})")
        else:
            parts.append(f"no {metric} difference resolved ({p_text(t.p)})")
    pairs = c.tests[COMPARED[0]].pairs
    tested = f"{pairs} paired seeds" if pairs else "unpaired runs"
    if 0 < pairs < MIN_RESOLVING_PAIRS:
        tested += (
            f": the smallest two-sided p a signed-rank test of {pairs} pairs can give is {2 / 2**pairs:.3g}"
        )
    return f"{c.variant.name} against {c.baseline.name} ({tested}): " + "; ".join(parts)


def confidence(p: float) -> str:
    return "high (p < 0.01)" if p < 0.01 else "moderate (p < 0.05)" if p < 0.05 else "not resolved"
