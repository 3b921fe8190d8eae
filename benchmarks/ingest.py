"""The lab's ingest ceiling without a cluster: how many steps a second one lab commits into its one SQLite
file for sessions that run elsewhere, against the number of sessions, and what each part of the path costs.

Synthetic sessions (``tests/backend/ingest_load.py``: producer processes, each session with the Ray
actor's own bounded outbox, pendulum-sized steps in the storage layout) are drained by the lab's own loop
(``ingest.drain_session`` → ``Ingest.commit`` → the group-committing writer), one thread per session as
for Ray. Per run: steps/s committed, lab CPU per step (this process's: producers are other processes),
commit latency p50/p99 (one drain's commit), peak memory, the largest lag and the most sessions that
waited for the lab. Each configuration three times; medians.

- **Ceiling**: producers as fast as the lab takes them, 1 … 200 sessions.
- **Levers**, at 100 sessions, each turned back alone in the same run (the baseline of each figure):
  group commit (one transaction per drain), 4 KiB pages, SQLite's checkpoints inside the writer's
  commits, its default 2 MiB page cache, a snapshot with every step.
- **Paper rate**: 100 sessions at 38 steps/s each (a 100-CPU cluster of paper pendulum sessions).
- **Profile**: per step, what the parts cost in isolation (unpickling what a node sends, old and new
  form; encoding, now on the node; SQLite inserts by page size; the WAL checkpoint), and the disk's own
  write rate beside it.

    .venv/bin/python benchmarks/ingest.py [--steps 20000] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pickle
import sqlite3
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

import storage.connection
import storage.writer
from storage import Repository, Snapshot
from storage._learning import _insert_steps
from storage.steps import snapshot_row, trajectory_rows
from tests.backend.ingest_load import SAMPLES, Load, Result, run_load, synthetic_step, template_step
from tests.conftest import free_port
from tests.storage.helpers import block as sample_block

SCRATCH = Path(__file__).resolve().parent.parent / "var" / "bench"
"""On the project's disk (not /tmp, which may be memory): the disk is part of what is measured."""


@contextlib.contextmanager
def lever(name: str) -> Iterator[None]:
    """Turn one improvement back for the runs inside."""
    saved = (
        storage.writer.GROUP_MAX,
        storage.connection.PAGE_SIZE,
        storage.writer.CHECKPOINT_THREAD,
        storage.writer.WRITER_CACHE_KIB,
    )
    if name == "one transaction per drain":
        storage.writer.GROUP_MAX = 1
    elif name == "4 KiB pages":
        storage.connection.PAGE_SIZE = 4096
    elif name == "checkpoints in the writer's commits":
        storage.writer.CHECKPOINT_THREAD = False
    elif name == "2 MiB writer cache":
        storage.writer.WRITER_CACHE_KIB = 2000  # SQLite's default
    try:
        yield
    finally:
        (
            storage.writer.GROUP_MAX,
            storage.connection.PAGE_SIZE,
            storage.writer.CHECKPOINT_THREAD,
            storage.writer.WRITER_CACHE_KIB,
        ) = saved


def one_run(load: Load) -> Result:
    SCRATCH.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=SCRATCH) as tmp, Repository(Path(tmp) / "ingest.db") as repo:
        result = run_load(repo, load, free_port=free_port)
        stored = repo._read("SELECT COUNT(*) FROM trajectories")[0][0]
        assert stored == load.sessions * load.steps == result.steps, (stored, result.steps)
        return result


def medians(results: list[Result]) -> dict[str, float]:
    return {
        "steps_per_s": statistics.median(r.steps_per_s for r in results),
        "cpu_ms_per_step": statistics.median(r.cpu_ms_per_step for r in results),
        "commit_ms_p50": statistics.median(r.commit_ms_p50 for r in results),
        "commit_ms_p99": statistics.median(r.commit_ms_p99 for r in results),
        "lab_rss_peak_mb": max(r.lab_rss_peak_mb for r in results),
        "lab_in_flight_peak_mb": max(r.lab_in_flight_peak_bytes for r in results) / 2**20,
        "outbox_peak_mb": max(r.outbox_peak_bytes for r in results) / 2**20,
        "max_lag_s": statistics.median(r.max_lag_s for r in results),
        "max_waiting": max(r.max_waiting for r in results),
        "producer_cpu_ms_per_step": statistics.median(
            1e3 * r.producer_cpu_seconds / r.steps for r in results
        ),
    }


def profile(steps: int = 2000) -> dict[str, float]:
    """Microseconds per step of each part in isolation."""
    rng = np.random.default_rng(0)
    block = sample_block(1, SAMPLES)
    snap = Snapshot(1, 1.5, rng.normal(size=(3, 121)), {"l": 1, "rng": {"s": 2**120}}, 3000, {"epsilon": 0.3})
    out: dict[str, float] = {}

    def per_step(fn: Any, n: int = steps) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        return 1e6 * (time.perf_counter() - t0) / n

    out["encode_on_node_us"] = per_step(lambda: (trajectory_rows(block), snapshot_row(snap)))
    old_form = pickle.dumps([("trajectory", block), ("snapshot", snap)], protocol=5)
    template, theta = template_step(1, rng)
    new_form = pickle.dumps(synthetic_step(template, theta, 1, Load(1, 1, snapshot_every=1)), protocol=5)
    out["unpickle_old_form_us"] = per_step(lambda: pickle.loads(old_form))
    out["unpickle_new_form_us"] = per_step(lambda: pickle.loads(new_form))
    rows = [
        synthetic_step(template, theta, l, Load(1, steps, snapshot_every=1)).rows for l in range(1, steps + 1)
    ]
    out["check_us"] = per_step(lambda: rows[0].check())
    SCRATCH.mkdir(parents=True, exist_ok=True)
    for page in (4096, 16384):
        with tempfile.TemporaryDirectory(dir=SCRATCH) as tmp:
            saved, storage.connection.PAGE_SIZE = storage.connection.PAGE_SIZE, page
            try:
                with Repository(Path(tmp) / "p.db") as repo:  # the lab's schema, in pages of this size
                    sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
            finally:
                storage.connection.PAGE_SIZE = saved
            conn = sqlite3.connect(Path(tmp) / "p.db", isolation_level=None)
            conn.execute("PRAGMA synchronous = NORMAL")
            conn.execute("PRAGMA wal_autocheckpoint = 0")
            t0 = time.perf_counter()
            for i in range(0, steps, 25):
                conn.execute("BEGIN IMMEDIATE")
                _insert_steps(conn, sid, rows[i : i + 25])
                conn.execute("COMMIT")
            out[f"sqlite_insert_{page // 1024}k_us"] = 1e6 * (time.perf_counter() - t0) / steps
            t0 = time.perf_counter()
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            out[f"wal_checkpoint_{page // 1024}k_us"] = 1e6 * (time.perf_counter() - t0) / steps
            conn.close()
    out["step_bytes"] = float(rows[0].nbytes)
    return out


def disk_write_mb_s(megabytes: int = 256) -> float:
    """The disk's own sequential write rate (fsync'd), where the benchmark's files are."""
    SCRATCH.mkdir(parents=True, exist_ok=True)
    path = SCRATCH / "disk-rate"
    chunk = os.urandom(2**20)
    t0 = time.perf_counter()
    with path.open("wb") as fh:
        for _ in range(megabytes):
            fh.write(chunk)
        fh.flush()
        os.fsync(fh.fileno())
    seconds = time.perf_counter() - t0
    path.unlink()
    return megabytes / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description="the lab's ingest ceiling, synthetic sessions")
    parser.add_argument("--steps", type=int, default=20_000, help="steps per run (all sessions)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sessions", type=int, nargs="*", default=[1, 10, 50, 100, 200])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    def runs(load: Load) -> dict[str, float]:
        return medians([one_run(load) for _ in range(args.repeats)])

    def load_of(sessions: int, **kw: Any) -> Load:
        return Load(sessions=sessions, steps=max(60, args.steps // sessions), **kw)

    out: dict[str, Any] = {"ceiling": {}}
    for sessions in args.sessions:
        out["ceiling"][str(sessions)] = runs(load_of(sessions))
        print(f"  {sessions:4d} sessions: {out['ceiling'][str(sessions)]}", file=sys.stderr, flush=True)
    # the levers in interleaved rounds (the machine's speed drifts: each round runs every configuration once)
    base = load_of(100)
    configs = {
        "all on": ("", base),
        "one transaction per drain": ("one transaction per drain", base),
        "4 KiB pages": ("4 KiB pages", base),
        "checkpoints in the writer's commits": ("checkpoints in the writer's commits", base),
        "2 MiB writer cache": ("2 MiB writer cache", base),
        "a snapshot with every step": ("", replace(base, snapshot_every=1)),
    }
    rounds: dict[str, list[Result]] = {name: [] for name in configs}
    for _ in range(args.repeats):
        for name, (turned_back, load) in configs.items():
            with lever(turned_back):
                rounds[name].append(one_run(load))
    out["levers"] = {name: medians(results) for name, results in rounds.items()}
    paper = Load(sessions=100, steps=380, rate=38.0)
    out["paper_rate"] = {"offered_steps_per_s": 3800.0, **runs(paper)}
    out["profile_us_per_step"] = profile()
    out["disk_write_mb_s"] = disk_write_mb_s()
    if args.json:
        print(json.dumps(out))
        return
    print(f"ingest ceiling, synthetic pendulum sessions (medians of {args.repeats}; {os.cpu_count()} CPUs)")
    print(
        "  sessions  steps/s  lab CPU ms/step  producers' ms/step  commit p50/p99 ms  lab RSS MB  lag s  waited"
    )
    for sessions, m in out["ceiling"].items():
        print(
            f"  {sessions:>8}  {m['steps_per_s']:7.0f}  {m['cpu_ms_per_step']:15.3f}  "
            f"{m['producer_cpu_ms_per_step']:18.3f}  {m['commit_ms_p50']:7.0f} / {m['commit_ms_p99']:5.0f}  "
            f"{m['lab_rss_peak_mb']:10.0f}  {m['max_lag_s']:5.2f}  {m['max_waiting']:6d}"
        )
    print("  levers at 100 sessions (each turned back alone; interleaved rounds):")
    top = out["levers"]["all on"]
    for name, m in out["levers"].items():
        print(
            f"    {name:32s} {m['steps_per_s']:7.0f} steps/s ({m['steps_per_s'] / top['steps_per_s']:.2f}×), "
            f"{m['cpu_ms_per_step']:.3f} ms lab CPU/step ({m['cpu_ms_per_step'] / top['cpu_ms_per_step']:.2f}×)"
        )
    p = out["paper_rate"]
    print(
        f"  paper rate, 100 sessions × 38 steps/s offered: {p['steps_per_s']:.0f} steps/s committed, "
        f"lag ≤ {p['max_lag_s']:.2f} s, {p['max_waiting']} sessions waited"
    )
    print(
        "  profile, µs per step: " + ", ".join(f"{k} {v:.1f}" for k, v in out["profile_us_per_step"].items())
    )
    mb_per_s = top["steps_per_s"] * out["profile_us_per_step"]["step_bytes"] / 2**20
    print(
        f"  disk: {out['disk_write_mb_s']:.0f} MB/s sequential (fsync'd); the ceiling writes {mb_per_s:.0f} MB/s of steps"
    )


if __name__ == "__main__":
    main()
