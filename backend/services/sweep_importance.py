"""Which swept settings the metric depends on: an extremely-randomized-trees fit of the measured points'
scores on their settings, and the trees' mean decrease in impurity per setting (scikit-learn's
``feature_importances_``: fractions summing to 1). A handful of points says little: below ``MIN_POINTS``
measured points, or with one setting only, there is no estimate. Cached per sweep and set of scores (the
sweep page asks every few seconds; a fit takes ~0.1 s)."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

MIN_POINTS = 4
TREES = 200


def _encode(values: Sequence[Any]) -> np.ndarray:
    """Numbers as they are (booleans as 0/1), anything else as its category's index."""
    if all(isinstance(v, int | float) for v in values):
        return np.asarray(values, dtype=np.float64)
    categories = sorted({str(v) for v in values})
    return np.asarray([categories.index(str(v)) for v in values], dtype=np.float64)


@functools.lru_cache(maxsize=64)
def _fit(
    names: tuple[str, ...], rows: tuple[tuple[Any, ...], ...], scores: tuple[float, ...]
) -> tuple[float, ...]:
    from sklearn.ensemble import ExtraTreesRegressor

    X = np.column_stack([_encode([r[i] for r in rows]) for i in range(len(names))])
    model = ExtraTreesRegressor(n_estimators=TREES, min_samples_leaf=1, random_state=0, n_jobs=1)
    model.fit(X, np.asarray(scores))
    return tuple(float(v) for v in model.feature_importances_)


def importance(points: Sequence[tuple[Mapping[str, Any], float | None]]) -> dict[str, float] | None:
    """Each setting's share of the explained variation of the score, or None when there is too little."""
    measured = [(p, v) for p, v in points if v is not None and np.isfinite(v)]
    if len(measured) < MIN_POINTS:
        return None
    names = tuple(sorted(measured[0][0]))
    if len(names) < 2 or len({v for _, v in measured}) < 2:
        return None
    rows = tuple(tuple(p.get(n) for n in names) for p, _ in measured)
    shares = _fit(names, rows, tuple(float(v) for _, v in measured))
    return dict(zip(names, shares, strict=True))
