"""Which compiled code a session's learning runs on, for its provenance: ER's replay stages run the C kernel
built for the approximator's shape where a C compiler works (``learners.native``), else numba's; the trace
learners and LSPI run numba kernels; FQI grows scikit-learn's trees and walks them with numba; the deep
baselines run torch under stable-baselines3."""

from __future__ import annotations

from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from learners import native
from learners.baselines import BASELINES
from learners.rbf import RBFGrid
from plants.spec import PlantSpec


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def compute_backend(algorithm: str, config: Mapping[str, Any], spec: PlantSpec) -> str:
    """A short description of the kernels this session's learning runs on here (builds ER's C kernel if
    it is not in the cache yet, as the session's first stage would)."""
    if algorithm in BASELINES:
        return f"torch {_version('torch')}, stable-baselines3 {_version('stable-baselines3')}"
    if algorithm == "fqi-trees":
        return f"scikit-learn {_version('scikit-learn')} extra-trees, numba {_version('numba')}"
    if algorithm.startswith("er-"):
        points = config.get("rbf_points")
        grid = RBFGrid.for_spec(spec, None if points is None else tuple(points))
        if not config.get("circular_features") and native.kernel_for(grid.points, spec.n_actions) is not None:
            return "C replay kernel (cc -O3 -march=native)"
    return f"numba {_version('numba')}"
