"""Sample blocks for storage tests, and another process that holds a database's write lock."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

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


def hold_write_lock(db: Path, seconds: float) -> subprocess.Popen[bytes]:
    """Another process takes the database's write lock for ``seconds`` (returns once it holds it): the
    lab's writer waits for it, up to its busy timeout."""
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import sqlite3,time; c=sqlite3.connect({str(db)!r}, isolation_level=None); "
            f"c.execute('BEGIN IMMEDIATE'); print('locked', flush=True); time.sleep({seconds}); c.execute('COMMIT')",
        ],
        stdout=subprocess.PIPE,
    )
    assert holder.stdout is not None and holder.stdout.readline().strip() == b"locked"
    return holder
