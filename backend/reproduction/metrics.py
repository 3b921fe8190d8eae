"""The arithmetic the claims are measured with: curve lookups, gaps to a reference, times to a band,
dips, settling times, catch rates and rig timing, over a suite's results (``runner.py``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from backend.reproduction.stats import stays_within

Curve = dict[str, Any]
"""One algorithm's aggregated curve: time, mean, min, max, ci_low, ci_high, runs (services.aggregate)."""
Results = dict[str, Any]
"""A suite's results as ``runner.run_suite`` returns them (and ``docs/reproduction/<suite>.json`` keeps)."""


def curves(results: Results) -> dict[str, Curve]:
    """Every algorithm's curve, over all experiments of the suite."""
    out: dict[str, Curve] = {}
    for entry in results["experiments"].values():
        out.update(entry["curves"])
    return out


def mean_at(curve: Curve, t: float) -> float:
    times, mean = np.asarray(curve["time"]), np.asarray(curve["mean"])
    if times.size == 0 or t > times[-1] + 1e-9:
        return math.nan
    return float(np.interp(t, times, mean))


def gap(value: float, reference: float) -> float:
    """How far below the reference, as a fraction of |reference|."""
    return (reference - value) / abs(reference)


def time_within(curve: Curve, target: float, fraction: float) -> float | None:
    """First evaluated interaction time from which the mean stays within ``fraction`` of ``target`` to the
    end (a first crossing that falls out again does not count); None when its last point is not within."""
    t = stays_within(np.asarray(curve["time"], float), np.asarray(curve["mean"], float), target, fraction)
    return t if math.isfinite(t) else None


def dip(curve: Curve) -> float:
    """The largest drop of the mean after its first point within 10% of its best, relative to |best|."""
    mean = np.asarray(curve["mean"])
    best = mean.max()
    good = np.nonzero(mean >= best - 0.10 * abs(best))[0]
    if good.size == 0:
        return 0.0
    after = mean[good[0] :]
    peak = np.maximum.accumulate(after)
    return float(np.max(peak - after) / abs(best))


def spread(curve: Curve) -> float:
    """The mean spread (max − min over runs) over the second half of a curve."""
    half = len(curve["time"]) // 2
    return float(np.mean(np.array(curve["max"][half:]) - np.array(curve["min"][half:])))


def settle_time(rollout: dict[str, Any], band: float = 0.2) -> float | None:
    """First time after which the (wrapped) angle stays within ``band`` of upright to the end."""
    angles = np.array([s[0] for s in rollout["states"]])
    up = np.abs(np.angle(np.exp(1j * angles))) < band
    if not up[-1]:
        return None
    last_out = np.nonzero(~up)[0]
    return float(rollout["t"][last_out[-1] + 1 if last_out.size else 0])


def catch_rates(trials: dict[str, list[dict[str, Any]]]) -> np.ndarray:
    """(runs, shots): 1 caught, 0 goal, NaN wide (a shot that misses the goal says nothing of the keeper)."""
    rows = []
    for run in trials.values():
        rows.append(
            [1.0 if t["outcome"] == "caught" else 0.0 if t["outcome"] == "goal" else math.nan for t in run]
        )
    width = max((len(r) for r in rows), default=0)
    return np.array([r + [math.nan] * (width - len(r)) for r in rows])


def greedy_catch_rates(evaluations: dict[str, list[dict[str, Any]]]) -> tuple[list[int], list[float]]:
    """Shot indices l of the evaluations and the greedy policy's catch rate there, over runs."""
    runs = list(evaluations.values())
    if not runs:
        return [], []
    points = [e["l"] for e in runs[0]]
    rates = []
    for i in range(len(points)):
        outcomes = [o for run in runs if i < len(run) for o in run[i].get("outcomes") or [] if o != "wide"]
        rates.append(sum(o == "caught" for o in outcomes) / max(len(outcomes), 1))
    return points, rates


def nanmean(a: np.ndarray) -> float:
    """The mean of the finite entries, NaN when there is none."""
    return float(np.nanmean(a)) if a.size and np.isfinite(a).any() else math.nan


def rig_timing(results: Results) -> str:
    """Every trial's timing over the suite, summarised: p99 latency, missed deadlines, rig overruns."""
    p99, missed, overruns, samples = [], 0, 0, 0
    for entry in results["experiments"].values():
        for run in entry.get("trials", {}).values():
            for trial in run:
                timing = trial.get("timing") or {}
                if timing.get("latency_ms_p99") is not None:
                    p99.append(timing["latency_ms_p99"])
                missed += int(timing.get("missed_deadlines") or 0)
                overruns += int(timing.get("rig_overruns") or 0)
                samples += int(timing.get("samples") or 0)
    if not p99:
        return "no timing stored"
    return (
        f"p99 latency median {np.median(p99):.2f} ms; {missed} missed of {samples} samples"
        f" ({100 * missed / max(samples, 1):.2f}%); the rigs overran {overruns} times"
    )


def seconds(value: float | None) -> str:
    return "never" if value is None else f"{value:.0f} s"


def percent(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{100 * value:.1f}%"
