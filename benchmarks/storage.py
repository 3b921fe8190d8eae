"""Storage speed: inserting pendulum trajectories (WAL, one transaction per 300-sample trajectory), reading a
60 000-sample session back into arrays, and a 200-point curve query — each beside the simple baseline of
one row per sample (``executemany`` / ``fetchall``) measured in the same run.

    .venv/bin/python benchmarks/storage.py [--json]
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import statistics
import sys
import tempfile
import time
from pathlib import Path

# This file is named like the package it measures: keep its own folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from storage import Repository, SampleBlock  # noqa: E402


def make_block(l: int, rng: np.random.Generator) -> SampleBlock:
    n = 300
    return SampleBlock(
        l=l,
        first_k=(l - 1) * n,
        x=rng.normal(size=(n, 2)),
        u=rng.normal(size=(n, 1)),
        x_next=rng.normal(size=(n, 2)),
        r=rng.normal(size=n),
        u_index=rng.integers(0, 3, n),
        u_next_index=rng.integers(0, 3, n),
        terminal=np.zeros(n, np.bool_),
    )


def lab(dirpath: Path, blocks: list[SampleBlock]) -> tuple[float, float, float]:
    with Repository(dirpath / "lab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={}, seed=0)
        t0 = time.perf_counter()
        for b in blocks:
            repo.add_trajectory(sid, b)
        insert = len(blocks) * 300 / (time.perf_counter() - t0)
        for l in range(0, 201):
            repo.add_evaluation(sid, l=l, interaction_time=1.5 * l, average_return=-1.0, returns=[0.0])
        t0 = time.perf_counter()
        arrays = repo.load_samples(sid)
        read = arrays["x"].shape[0] / (time.perf_counter() - t0)
        times = []
        for _ in range(20):
            t0 = time.perf_counter()
            repo.curve(sid)
            times.append(time.perf_counter() - t0)
        return insert, read, statistics.median(times) * 1000


def baseline(dirpath: Path, blocks: list[SampleBlock]) -> tuple[float, float]:
    conn = sqlite3.connect(dirpath / "base.db", isolation_level=None)
    conn.execute("PRAGMA journal_mode = WAL")
    conn.execute("PRAGMA synchronous = NORMAL")
    conn.execute(
        "CREATE TABLE s (session INT, k INT, l INT, tau INT, x0 REAL, x1 REAL, u REAL, y0 REAL, y1 REAL, r REAL, PRIMARY KEY (session, k))"
    )
    t0 = time.perf_counter()
    for b in blocks:
        rows = [
            (
                1,
                b.first_k + t,
                b.l,
                t,
                b.x[t, 0],
                b.x[t, 1],
                b.u[t, 0],
                b.x_next[t, 0],
                b.x_next[t, 1],
                b.r[t],
            )
            for t in range(b.count)
        ]
        conn.execute("BEGIN")
        conn.executemany("INSERT INTO s VALUES (?,?,?,?,?,?,?,?,?,?)", rows)
        conn.execute("COMMIT")
    insert = len(blocks) * 300 / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    data = np.array(
        conn.execute("SELECT k, l, tau, x0, x1, u, y0, y1, r FROM s WHERE session = 1 ORDER BY k").fetchall()
    )
    read = data.shape[0] / (time.perf_counter() - t0)
    conn.close()
    return insert, read


def main() -> None:
    parser = argparse.ArgumentParser(description="storage throughput")
    parser.add_argument("--trajectories", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    blocks = [make_block(l, rng) for l in range(1, args.trajectories + 1)]
    runs, bases = [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            runs.append(lab(Path(tmp), blocks))
            bases.append(baseline(Path(tmp), blocks))
    insert, read, curve_ms = (statistics.median(r[i] for r in runs) for i in range(3))
    b_insert, b_read = (statistics.median(b[i] for b in bases) for i in range(2))
    out = {
        "insert_samples_per_s": insert,
        "baseline_insert_samples_per_s": b_insert,
        "read_samples_per_s": read,
        "baseline_read_samples_per_s": b_read,
        "curve_query_ms": curve_ms,
    }
    if args.json:
        print(json.dumps(out))
        return
    n = args.trajectories * 300
    print(f"{n} pendulum samples in {args.trajectories} trajectories, median of {args.repeats}")
    print(
        f"  insert (one transaction per trajectory) {insert / 1e3:9.0f} k samples/s   baseline row-per-sample {b_insert / 1e3:7.0f} k/s  ({insert / b_insert:.1f}x)"
    )
    print(
        f"  read a session into arrays              {read / 1e6:9.2f} M samples/s   baseline fetchall       {b_read / 1e6:7.2f} M/s  ({read / b_read:.1f}x)"
    )
    print(f"  curve query, 201 points                 {curve_ms:9.3f} ms")


if __name__ == "__main__":
    main()
