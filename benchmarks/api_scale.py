"""The API at scale: 10 000 sessions in the database, 20 of them with 60 000 samples each. Measures the
session list (``GET /api/sessions?limit=100`` at offsets across the table), a page of samples
(``GET /api/sessions/{id}/samples?limit=100000``: all 60 000 of one session, and a full page of 100 000
from one session of 120 000) with the server's RSS before
and after, and one session's summary — each beside ``GET /api/health`` on the same server in the same run
(the baseline: a route that reads nothing). A real server on loopback; the database is built with the
repository first (one transaction per trajectory, as sessions write them).

    .venv/bin/python benchmarks/api_scale.py [--sessions 10000] [--big 20] [--samples 60000] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from storage import Repository, SampleBlock, Snapshot
from tests.conftest import start_server, stop_server


def build(db: Path, sessions: int, big: int, samples: int, huge: int = 0) -> list[int]:
    """Sessions with a config, a curve of 21 points and a snapshot each; ``big`` of them with ``samples``
    samples, and the first of those with ``huge`` instead when it is larger (for a full 100 000-sample page)."""
    rng = np.random.default_rng(0)
    config = {"T": 300, "trajectories": 200, "alpha": 0.1, "N": 10, "eval_every": 10}
    big_ids = []
    with Repository(db) as repo:
        for i in range(sessions):
            sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config=config, seed=i)
            repo.set_status(sid, "finished")
            for l in range(0, 201, 10):
                repo.add_evaluation(
                    sid, l=l, interaction_time=l * 1.5, average_return=-3000 + 8 * l, returns=[0.0] * 4
                )
            repo.add_snapshot(
                sid,
                Snapshot(
                    200,
                    300.0,
                    np.zeros((3, 121)),
                    {"l": 200, "k": 60000, "updates": 1_206_000, "exploration": {"epsilon": 0.1}},
                ),
            )
            if i < big:
                big_ids.append(sid)
                count = max(samples, huge) if i == 0 else samples
                for l in range(1, count // 300 + 1):
                    n = 300
                    repo.add_trajectory(
                        sid,
                        SampleBlock(
                            l=l,
                            first_k=(l - 1) * n,
                            x=rng.normal(size=(n, 2)),
                            u=rng.choice([-3.0, 0.0, 3.0], size=(n, 1)),
                            x_next=rng.normal(size=(n, 2)),
                            r=rng.normal(size=n),
                            u_index=rng.integers(0, 3, n),
                            u_next_index=rng.integers(0, 3, n),
                            terminal=np.zeros(n, np.bool_),
                        ),
                    )
    return big_ids


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def timed(client: httpx.Client, path: str, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = client.get(path)
        out.append((time.perf_counter() - t0) * 1000)
        assert r.status_code == 200, (path, r.status_code, r.text[:200])
    return out


def summary(ms: list[float]) -> dict[str, float]:
    return {
        "p50_ms": round(statistics.median(ms), 2),
        "p99_ms": round(float(np.percentile(ms, 99)), 2),
        "n": len(ms),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, default=10_000)
    parser.add_argument("--big", type=int, default=20)
    parser.add_argument("--samples", type=int, default=60_000)
    parser.add_argument("--huge", type=int, default=120_000, help="samples of the first big session")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        big = build(Path(tmp) / "erlab.db", args.sessions, args.big, args.samples, args.huge)
        built = time.perf_counter() - t0
        srv = start_server(Path(tmp))
        try:
            with srv.client() as client:
                timed(client, "/api/sessions?limit=100", 5)  # warm up
                health = timed(client, "/api/health", 200)
                offsets = np.linspace(0, args.sessions - 100, 20).astype(int)
                listing = [
                    m for o in offsets for m in timed(client, f"/api/sessions?limit=100&offset={o}", 10)
                ]
                one = timed(client, f"/api/sessions/{big[0]}", 200)
                rss_before = rss_mb(srv.process.pid)
                full = timed(client, f"/api/sessions/{big[0]}/samples?offset=10000&limit=100000", 10)
                pages = [
                    m
                    for sid in big[1:6]
                    for m in timed(client, f"/api/sessions/{sid}/samples?limit=100000", 2)
                ]
                rss_peak = rss_mb(srv.process.pid)
                time.sleep(1.0)
                rss_after = rss_mb(srv.process.pid)
        finally:
            stop_server(srv)
    result = {
        "database": {
            "sessions": args.sessions,
            "sessions_with_samples": args.big,
            "samples_each": args.samples,
            "build_s": round(built, 1),
        },
        "baseline_health": summary(health),
        "list_100": summary(listing),
        "one_session": summary(one),
        "samples_page_all": summary(pages),
        "samples_page_100000": summary(full),
        "list_p99_over_baseline_p99": round(float(np.percentile(listing, 99) / np.percentile(health, 99)), 1),
        "rss_mb": {
            "before_pages": round(rss_before, 1),
            "after_pages": round(rss_peak, 1),
            "1_s_later": round(rss_after, 1),
        },
    }
    print(json.dumps(result, indent=None if args.json else 1))


if __name__ == "__main__":
    main()
