"""Which compiled code a session's learning runs on, for its provenance: ER's replay stages run the C kernel
built for the approximator's shape where a C compiler works (``learners.native``), else numba's; the trace
learners and LSPI run numba kernels; FQI grows scikit-learn's trees and walks them with numba; the deep
baselines run torch under stable-baselines3."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from plants.spec import PlantSpec


def compute_backend(algorithm: str, config: Mapping[str, Any], spec: PlantSpec) -> str:
    """A short description of the kernels this session's learning runs on here (its registered
    ``Algorithm.provenance``; ER's builds its C kernel if it is not in the cache yet, as its first stage would)."""
    from learners.config import ALGORITHMS

    return ALGORITHMS[algorithm].provenance(config, spec)
