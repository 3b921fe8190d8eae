"""Statistics over runs for the reports: per-run curves aligned by seed, the time a curve *stays* within a
band of near-optimal with a bootstrap interval over runs, the area under the curve, and paired tests of a
variant against its baseline on the seeds they share (Wilcoxon signed-rank, with a paired-bootstrap
interval of the mean difference).

Every interval resamples runs (the unit that is independent), never evaluation points; every resample is
drawn from a fixed generator so a report regenerates to the same digits."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as scipy_stats

BOOTSTRAP = 4000
"""Resamples per bootstrap interval (the percentiles move by < 0.5 s / 0.1 points between 4 000 and 20 000)."""
LEVEL = 0.95


@dataclass(frozen=True, eq=False)
class Runs:
    """One variant's per-run learning curves on a common time axis, one row per seed."""

    times: np.ndarray
    """Interaction times of the evaluations (s), shape (T,)."""
    seeds: np.ndarray
    """The run seeds, shape (R,)."""
    returns: np.ndarray
    """Mean return over the evaluation set of each run at each time, shape (R, T)."""

    @property
    def mean(self) -> np.ndarray:
        return self.returns.mean(axis=0)

    def at(self, t: float) -> np.ndarray:
        """Each run's return at interaction time ``t`` (linear between evaluations)."""
        return np.array([np.interp(t, self.times, row) for row in self.returns])

    def final(self) -> np.ndarray:
        return self.returns[:, -1]

    def auc(self) -> np.ndarray:
        """Each run's area under its curve over the interaction time, divided by that time: the mean return
        over the run (a curve that learns earlier has the larger one at the same final value)."""
        span = float(self.times[-1] - self.times[0])
        return np.trapezoid(self.returns, self.times, axis=1) / span


def runs_of(curve: dict[str, Any]) -> Runs | None:
    """The per-run curves of an aggregated curve (``services.aggregate``'s ``per_run``), cut to the times every
    run reached; None when there are none."""
    per_run = [r for r in curve.get("per_run") or [] if r["curve"]]
    if not per_run:
        return None
    length = min(len(r["curve"]) for r in per_run)
    times = np.array([p["interaction_time"] for p in per_run[0]["curve"][:length]], dtype=np.float64)
    returns = np.array([[p["return"] for p in r["curve"][:length]] for r in per_run], dtype=np.float64)
    seeds = np.array([r["seed"] for r in per_run], dtype=np.int64)
    return Runs(times=times, seeds=seeds, returns=returns)


def gap(value: float | np.ndarray, reference: float) -> Any:
    """How far below the reference, as a fraction of |reference|."""
    return (reference - value) / abs(reference)


def stays_within(times: np.ndarray, mean: np.ndarray, reference: float, fraction: float) -> float:
    """The first evaluated time from which the curve stays within ``fraction`` of ``reference`` to its end;
    ``inf`` when its last point is not within (a first crossing that falls out again does not count)."""
    good = gap(mean, reference) <= fraction
    if not good.size or not good[-1]:
        return math.inf
    outside = np.flatnonzero(~good)
    return float(times[outside[-1] + 1] if outside.size else times[0])


@dataclass(frozen=True)
class Interval:
    """A statistic over runs with its bootstrap interval (``inf`` = never, within the run's length)."""

    value: float
    low: float
    high: float

    def seconds(self) -> str:
        def s(v: float) -> str:
            return "never" if not math.isfinite(v) else f"{v:.0f} s"

        return f"{s(self.value)} [{s(self.low)}, {s(self.high)}]"


def _rng() -> np.random.Generator:
    return np.random.default_rng(20_260_418)


def stay_time(runs: Runs, reference: float, fraction: float) -> Interval:
    """When the mean over runs stays within ``fraction`` of ``reference``, with the percentile interval of
    the same over runs resampled with replacement."""
    point = stays_within(runs.times, runs.mean, reference, fraction)
    picks = _rng().integers(0, runs.returns.shape[0], (BOOTSTRAP, runs.returns.shape[0]))
    means = runs.returns[picks].mean(axis=1)
    boot = np.array([stays_within(runs.times, m, reference, fraction) for m in means])
    low, high = np.quantile(boot, [(1 - LEVEL) / 2, (1 + LEVEL) / 2], method="inverted_cdf")
    return Interval(point, float(low), float(high))


def mean_interval(values: np.ndarray) -> Interval:
    """The mean of per-run values with its bootstrap percentile interval."""
    picks = _rng().integers(0, values.size, (BOOTSTRAP, values.size))
    low, high = np.quantile(values[picks].mean(axis=1), [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
    return Interval(float(values.mean()), float(low), float(high))


@dataclass(frozen=True)
class Paired:
    """A variant against its baseline on one per-run statistic."""

    metric: str
    pairs: int
    """Seeds both ran (0: none shared, the test is Welch's on all runs instead)."""
    difference: float
    """Mean of variant − baseline (positive: the variant's return is higher, i.e. better)."""
    low: float
    high: float
    p: float
    """Two-sided: Wilcoxon signed-rank on the pairs (exact for small n), or Welch's t when unpaired; 1.0 when
    every pair is identical."""
    identical: bool
    """Every pair equal to the last bit (the same runs twice)."""

    @property
    def resolved(self) -> bool:
        return self.p < 1 - LEVEL

    def verdict(self, variant: str, baseline: str) -> str:
        if self.identical:
            return "identical runs"
        if not self.resolved:
            return "no difference resolved"
        return f"{variant} better" if self.difference > 0 else f"{baseline} better"


METRICS: dict[str, Callable[[Runs], np.ndarray]] = {
    "return at 15 s": lambda r: r.at(15.0),
    "return at 30 s": lambda r: r.at(30.0),
    "return at 60 s": lambda r: r.at(60.0),
    "mean return over the run (AUC)": Runs.auc,
    "final return": Runs.final,
}
"""What a variant is compared on: early learning, the whole run, and the end."""


def paired(variant: Runs, baseline: Runs, metric: str) -> Paired:
    """``metric`` of the variant against the baseline over the seeds they share."""
    statistic = METRICS[metric]
    return paired_values(metric, statistic(variant), variant.seeds, statistic(baseline), baseline.seeds)


def paired_values(
    metric: str, a: np.ndarray, seeds_a: np.ndarray, b: np.ndarray, seeds_b: np.ndarray
) -> Paired:
    """Per-run values ``a`` (of runs ``seeds_a``) against ``b``: paired on the shared seeds, else Welch."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    common = np.intersect1d(seeds_a, seeds_b)
    if common.size >= 2:
        ia = np.array([np.flatnonzero(seeds_a == s)[0] for s in common])
        ib = np.array([np.flatnonzero(seeds_b == s)[0] for s in common])
        diff = a[ia] - b[ib]
        identical = bool(np.all(diff == 0.0))
        p = 1.0 if identical else float(scipy_stats.wilcoxon(diff).pvalue)
        picks = _rng().integers(0, diff.size, (BOOTSTRAP, diff.size))
        low, high = np.quantile(diff[picks].mean(axis=1), [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
        return Paired(metric, int(common.size), float(diff.mean()), float(low), float(high), p, identical)
    if a.size < 2 or b.size < 2:  # a quick run: nothing can be tested
        return Paired(metric, 0, float(a.mean() - b.mean()), math.nan, math.nan, math.nan, False)
    p = float(scipy_stats.ttest_ind(a, b, equal_var=False).pvalue)
    rng = _rng()
    boot = rng.choice(a, (BOOTSTRAP, a.size)).mean(axis=1) - rng.choice(b, (BOOTSTRAP, b.size)).mean(axis=1)
    low, high = np.quantile(boot, [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
    return Paired(metric, 0, float(a.mean() - b.mean()), float(low), float(high), p, False)


def fisher(hits_a: int, n_a: int, hits_b: int, n_b: int) -> float:
    """Two-sided Fisher exact p of hits_a/n_a against hits_b/n_b."""
    table = [[hits_a, n_a - hits_a], [hits_b, n_b - hits_b]]
    return float(scipy_stats.fisher_exact(table).pvalue)


def p_text(p: float) -> str:
    if not math.isfinite(p):
        return "p n/a"
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.2g}" if p < 0.1 else f"p = {p:.2f}"
