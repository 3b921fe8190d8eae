"""Experiment curves in the paper's Fig. 4 form: per algorithm, on a common interaction-time grid, the mean,
min, max and the 95% confidence interval of the mean over runs."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# two-sided 97.5% quantiles of Student's t for 1 … 30 degrees of freedom; beyond, the normal's 1.96
_T975 = [
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
]


def t975(dof: int) -> float:
    if dof < 1:
        return math.nan
    return _T975[dof - 1] if dof <= len(_T975) else 1.96


def aggregate(runs: list[list[dict[str, float]]], points: int = 0) -> dict[str, Any]:
    """Aggregate per-run curves [{interaction_time, return}, ...] onto a common grid.

    Where every run was evaluated at the same times (fixed-length trials) those times are the grid;
    otherwise ``points`` equidistant times over the span all runs cover, each run interpolated linearly."""
    runs = [r for r in runs if r]
    if not runs:
        return {"time": [], "mean": [], "min": [], "max": [], "ci_low": [], "ci_high": [], "runs": 0}
    times = [np.array([p["interaction_time"] for p in r]) for r in runs]
    values = [np.array([p["return"] for p in r]) for r in runs]
    n_common = min(len(t) for t in times)
    same = all(np.allclose(t[:n_common], times[0][:n_common]) for t in times) and points == 0
    if same:
        grid = times[0][:n_common]
        matrix = np.array([v[:n_common] for v in values])
    else:
        end = min(t[-1] for t in times)
        grid = np.linspace(0.0, end, points or 50)
        matrix = np.array([np.interp(grid, t, v) for t, v in zip(times, values, strict=True)])
    n = matrix.shape[0]
    mean = matrix.mean(axis=0)
    if n > 1:
        half = t975(n - 1) * matrix.std(axis=0, ddof=1) / math.sqrt(n)
    else:
        half = np.full_like(mean, np.nan)
    return {
        "time": grid.tolist(),
        "mean": mean.tolist(),
        "min": matrix.min(axis=0).tolist(),
        "max": matrix.max(axis=0).tolist(),
        "ci_low": (mean - half).tolist(),
        "ci_high": (mean + half).tolist(),
        "runs": n,
    }
