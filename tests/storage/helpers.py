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


class WriteLockHolder:
    """Another process that takes a database's write lock for ``seconds`` once told (``take``): started
    ahead, so that the lock is taken within milliseconds of the moment the test chooses. The lab's writer
    waits for it, up to its busy timeout."""

    def __init__(self, db: Path, seconds: float) -> None:
        script = (
            f"import sqlite3,sys,time; c=sqlite3.connect({str(db)!r}, isolation_level=None); sys.stdin.readline(); "
            f"c.execute('BEGIN IMMEDIATE'); print('locked', flush=True); time.sleep({seconds}); c.execute('COMMIT')"
        )
        self.process = subprocess.Popen(
            [sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE
        )

    def take(self) -> None:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(b"go\n")
        self.process.stdin.flush()
        assert self.process.stdout.readline().strip() == b"locked"

    def holding(self) -> bool:
        return self.process.poll() is None

    def wait(self) -> None:
        self.process.wait()


def hold_write_lock(db: Path, seconds: float) -> WriteLockHolder:
    """Another process takes the database's write lock for ``seconds`` (returns once it holds it)."""
    holder = WriteLockHolder(db, seconds)
    holder.take()
    return holder
