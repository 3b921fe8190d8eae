"""Sample blocks for storage tests."""

from __future__ import annotations

import numpy as np

from storage import SampleBlock


def block(l: int, n: int = 300, seed: int | None = None, state_dim: int = 2) -> SampleBlock:
    rng = np.random.default_rng(l if seed is None else seed)
    return SampleBlock(
        l=l,
        first_k=(l - 1) * n,
        x=rng.normal(size=(n, state_dim)),
        u=rng.choice([-3.0, 0.0, 3.0], size=(n, 1)),
        x_next=rng.normal(size=(n, state_dim)),
        r=rng.normal(size=n),
        u_index=rng.integers(0, 3, n),
        u_next_index=rng.integers(0, 3, n),
        terminal=rng.random(n) < 0.01,
    )
