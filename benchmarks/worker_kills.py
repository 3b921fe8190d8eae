"""Random SIGKILLs of local workers under a queue (issue 24): does the pool ever wedge, and does every
killed session end with the θ of a run never interrupted?

A lab with two worker slots runs a queue of pendulum sessions twice: first untouched (the baseline, in the
same run), then while a killer SIGKILLs a randomly chosen running worker at random moments until it has
killed ``--kills`` of them. A session killed again after the lab's own resume stays interrupted; the
benchmark then resumes it as a user would. A wedge is a minute with sessions waiting or running and no
trajectory committed anywhere. Every session's final θ is compared with the same session run in-process.
``/api/health`` is timed beside the kills.

    .venv/bin/python benchmarks/worker_kills.py [--kills 100] [--sessions 12] [--trajectories 60] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from learners import LearningSession, resolve, simulated
from storage import Repository
from tests.conftest import LabServer, start_server, stop_server

WEDGE_SECONDS = 60.0


def make_sessions(srv: LabServer, n: int, trajectories: int, first_seed: int = 0) -> list[int]:
    with srv.client() as client:
        body = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": trajectories}
        sids = [
            int(
                client.post(
                    "/api/sessions", json={**body, "seed": seed, "params": {"eval_every": 20}}
                ).json()["id"]
            )
            for seed in range(first_seed, first_seed + n)
        ]
        for sid in sids:
            client.post(f"/api/sessions/{sid}/start")
    return sids


def drive(
    srv: LabServer, sids: list[int], kills: int, rng: random.Random, batch: tuple[int, int]
) -> dict[str, Any]:
    """Kill workers until ``kills`` are done (a new batch of sessions queued whenever all have finished
    before that), resume what stays interrupted, wait until all finished. ``sids`` grows with the batches;
    session ``sids[i]`` has seed i."""
    killed, user_resumes, wedges = 0, 0, 0
    health_ms: list[float] = []
    last_total, last_progress = -1, time.monotonic()
    next_kill = time.monotonic() + rng.uniform(0.2, 1.5)
    t0 = time.monotonic()
    with srv.client() as client:
        while True:
            t = time.perf_counter()
            health = client.get("/api/health").json()
            health_ms.append((time.perf_counter() - t) * 1000)
            sessions = client.get("/api/sessions", params={"limit": 1000}).json()["items"]
            mine = [s for s in sessions if s["id"] in sids]
            total = sum(s["progress"]["trajectories"] for s in mine)
            if total != last_total:
                last_total, last_progress = total, time.monotonic()
            busy = health["workers"]["running"] or health["workers"]["queued"]
            if busy and time.monotonic() - last_progress > WEDGE_SECONDS:
                wedges += 1
                print(f"WEDGE: no trajectory in {WEDGE_SECONDS:.0f} s; health {health}", flush=True)
                break
            for s in mine:
                if s["status"] == "interrupted":
                    client.post(f"/api/sessions/{s['id']}/resume")
                    user_resumes += 1
                if s["status"] == "failed":
                    raise SystemExit(f"session {s['id']} failed: {s['error']}")
            if all(s["status"] == "finished" for s in mine):
                if killed >= kills:
                    break
                sids += make_sessions(srv, batch[0], batch[1], first_seed=len(sids))
                continue
            pids = health["workers"]["pids"]
            if killed < kills and pids and time.monotonic() >= next_kill:
                pid = int(rng.choice(sorted(pids.values())))
                with contextlib.suppress(ProcessLookupError):  # it ended by itself meanwhile
                    os.kill(pid, signal.SIGKILL)
                    killed += 1
                next_kill = time.monotonic() + rng.uniform(0.05, 1.5)
            time.sleep(0.05)
    return {
        "kills": killed,
        "user_resumes": user_resumes,
        "wedges": wedges,
        "wall_s": time.monotonic() - t0,
        "health_p50_ms": statistics.median(health_ms),
        "health_p99_ms": float(np.percentile(health_ms, 99)),
    }


def untouched(srv: LabServer, sids: list[int]) -> float:
    t0 = time.monotonic()
    with srv.client() as client:
        while not all(client.get(f"/api/sessions/{sid}").json()["status"] == "finished" for sid in sids):
            time.sleep(0.2)
    return time.monotonic() - t0


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--kills", type=int, default=100)
    parser.add_argument("--sessions", type=int, default=12)
    parser.add_argument("--trajectories", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        srv = start_server(Path(tmp) / "lab", extra_env={"ERLAB_WORKERS": "2"})
        try:
            baseline = make_sessions(srv, args.sessions, args.trajectories)
            baseline_s = untouched(srv, baseline)
            sids = make_sessions(srv, args.sessions, args.trajectories)
            result = drive(srv, sids, args.kills, rng, (args.sessions, args.trajectories))
        finally:
            stop_server(srv)
        exact, events = 0, {"interrupted": 0, "lab_resumes": 0}
        with Repository(Path(tmp) / "lab" / "erlab.db") as repo:
            for seed, sid in enumerate(sids):
                cfg = resolve(
                    "er-q-samples", "pendulum", {"trajectories": args.trajectories, "eval_every": 20}
                )
                reference = LearningSession(simulated("pendulum"), "er-q-samples", cfg, seed=seed)
                reference.run()
                snap = repo.latest_snapshot(sid)
                if (
                    snap is not None
                    and snap.l == args.trajectories
                    and np.array_equal(snap.theta, reference.theta)
                ):
                    exact += 1
                for e in repo.events(sid):
                    events["interrupted"] += e["kind"] == "status" and e["message"].startswith("interrupted")
                    events["lab_resumes"] += e["kind"] == "resume" and (e["data"] or {}).get("by") == "lab"
    out = {
        **result,
        **events,
        "sessions": len(sids),
        "bit_exact": exact,
        "baseline_wall_s": baseline_s,
        "wall_ratio": (result["wall_s"] / len(sids)) / (baseline_s / args.sessions),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{out['kills']} SIGKILLs of local workers, {len(sids)} sessions on 2 slots: {out['wedges']} wedges; "
            f"{out['interrupted']} interruptions, {out['lab_resumes']} resumed by the lab, {out['user_resumes']} by "
            f"the user; {out['bit_exact']}/{len(sids)} sessions bit-exact with an uninterrupted run\n"
            f"wall {out['wall_s']:.1f} s against {baseline_s:.1f} s untouched for {args.sessions} "
            f"(×{out['wall_ratio']:.2f}, per session); "
            f"/api/health beside the kills: p50 {out['health_p50_ms']:.1f} ms, p99 {out['health_p99_ms']:.1f} ms"
        )
    if out["wedges"] or out["bit_exact"] != len(sids) or out["kills"] < args.kills:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
