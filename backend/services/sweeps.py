"""Hyperparameter sweeps: the points of a grid or random search, and their ranking by a metric of the runs.

A sweep point is an ordinary experiment (R runs of one algorithm with one setting); this module only says
which settings (``expand``) and how they compare (``rank``). Metrics, per point:

* ``final``: the mean over runs of each run's last evaluated return, with the 95% CI of that mean;
* ``auc``: the mean over runs of each run's average return over its interaction time (the area under the
  curve divided by its span), with its 95% CI;
* ``time_to_5``: the first interaction time at which the mean curve over runs is within 5% of the
  near-optimal reference (the reports' "time to within 5%"), with the interval given by the 95% CI band:
  from the first time its upper edge is within 5% to the first time its lower edge is.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from backend.services.aggregate import aggregate, t975

Metric = Literal["final", "auc", "time_to_5"]
METRICS: tuple[Metric, ...] = ("final", "auc", "time_to_5")
Curve = list[dict[str, Any]]

MAX_POINTS = 200
"""Most points a sweep may have."""


class SweepError(ValueError):
    """A sweep that cannot be made, with the field it is about."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def _values(name: str, dimension: Any) -> list[Any]:
    if isinstance(dimension, Mapping) and "values" in dimension:
        dimension = dimension["values"]
    if not isinstance(dimension, list) or not dimension:
        raise SweepError(
            name, f"space.{name}: a grid takes a non-empty list of values (or {{'values': [...]}})"
        )
    return list(dimension)


def _draw(name: str, dimension: Any, rng: np.random.Generator) -> Any:
    if isinstance(dimension, list) or (isinstance(dimension, Mapping) and "values" in dimension):
        values = _values(name, dimension)
        return values[int(rng.integers(len(values)))]
    if not isinstance(dimension, Mapping) or not {"low", "high"} <= set(dimension):
        raise SweepError(name, f"space.{name}: a list of values, or {{'low', 'high'[, 'log', 'integer']}}")
    low, high = dimension["low"], dimension["high"]
    if not all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in (low, high)
    ):
        raise SweepError(name, f"space.{name}: low and high must be finite numbers")
    if low > high:
        raise SweepError(name, f"space.{name}: low {low} is above high {high}")
    log, integer = bool(dimension.get("log", False)), bool(dimension.get("integer", False))
    if log and low <= 0:
        raise SweepError(name, f"space.{name}: a log scale needs low > 0, got {low}")
    value = math.exp(rng.uniform(math.log(low), math.log(high))) if log else rng.uniform(low, high)
    return round(value) if integer else float(value)


def expand(space: Mapping[str, Any], method: str, *, samples: int, seed: int) -> list[dict[str, Any]]:
    """The settings of every point: the grid's cartesian product (in the order the space lists them), or
    ``samples`` random draws (uniform, or log-uniform with ``log``) from a Generator seeded with ``seed``."""
    if not space:
        raise SweepError("space", "space: name at least one hyperparameter to sweep")
    names = list(space)
    if method == "grid":
        axes = [_values(name, space[name]) for name in names]
        count = math.prod(len(a) for a in axes)
        if count > MAX_POINTS:
            raise SweepError("space", f"space: the grid has {count} points; at most {MAX_POINTS}")
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]
    if method == "random":
        if not 1 <= samples <= MAX_POINTS:
            raise SweepError("samples", f"samples: between 1 and {MAX_POINTS}, got {samples}")
        rng = np.random.default_rng(seed)
        return [{name: _draw(name, space[name], rng) for name in names} for _ in range(samples)]
    raise SweepError("method", f"method: 'grid' or 'random', got {method!r}")


@dataclass(frozen=True)
class Score:
    """One point's metric: its value and 95% CI (None where it cannot be measured), over ``runs`` runs."""

    value: float | None
    low: float | None
    high: float | None
    runs: int


def _mean_ci(values: Sequence[float]) -> Score:
    if not values:
        return Score(None, None, None, 0)
    a = np.asarray(values, dtype=np.float64)
    mean = float(a.mean())
    if a.size < 2:
        return Score(mean, None, None, 1)
    half = t975(a.size - 1) * float(a.std(ddof=1)) / math.sqrt(a.size)
    return Score(mean, mean - half, mean + half, int(a.size))


def _area(curve: Curve) -> float:
    t = np.array([p["interaction_time"] for p in curve])
    r = np.array([p["return"] for p in curve])
    if t.size < 2 or t[-1] <= t[0]:
        return float(r.mean())
    return float(np.sum((r[1:] + r[:-1]) / 2 * np.diff(t)) / (t[-1] - t[0]))


def _first_within(times: Sequence[float], values: Sequence[float], reference: float) -> float | None:
    for t, v in zip(times, values, strict=True):
        if (reference - v) / abs(reference) <= 0.05:
            return float(t)
    return None


def score(curves: list[Curve], metric: Metric, reference: float | None) -> Score:
    """The metric of one point from its runs' curves (finished runs only)."""
    curves = [c for c in curves if c]
    if metric == "final":
        return _mean_ci([c[-1]["return"] for c in curves])
    if metric == "auc":
        return _mean_ci([_area(c) for c in curves])
    if reference is None:
        raise SweepError("metric", "metric time_to_5 needs the plant's near-optimal reference; it has none")
    band = aggregate(curves)
    if not band["time"]:
        return Score(None, None, None, 0)
    return Score(
        _first_within(band["time"], band["mean"], reference),
        _first_within(band["time"], band["ci_high"], reference),
        _first_within(band["time"], band["ci_low"], reference),
        int(band["runs"]),
    )


def rank(scores: list[Score], metric: Metric) -> list[int]:
    """Point indices best first: highest return for ``final`` and ``auc``, earliest time for ``time_to_5``;
    points without a value last, in their order."""
    measured = [i for i, s in enumerate(scores) if s.value is not None]
    missing = [i for i, s in enumerate(scores) if s.value is None]
    sign = 1.0 if metric == "time_to_5" else -1.0
    return sorted(measured, key=lambda i: (sign * float(scores[i].value or 0.0), i)) + missing
