"""The Ray executor against the local worker pool, in one run on this machine: the same experiment (the
four ER variants × 4 runs, pendulum, 200 trajectories) through a lab with local workers and through a lab
whose sessions run on a local Ray instance with as many CPUs; then Ray's multi-node harness (two one-CPU
nodes on loopback) to show the sessions spread over both nodes.

Per session it takes the wall time from running to finished (``started_at`` → ``finished_at``), and the
time a session waits from its start request to running (the actor's start on Ray, a process spawn locally).
Ray's overhead per session is the median of (Ray wall − local wall) / local wall over matching sessions.

    .venv/bin/python benchmarks/cluster.py [--runs 4] [--trajectories 200] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # the harness's nodes on loopback
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from storage import Repository
from tests.conftest import free_port, start_server, stop_server
from tests.polling import wait_status

VARIANTS = ["er-q-samples", "er-q-trajectories", "er-sarsa-samples", "er-sarsa-trajectories"]


def experiment(env: dict[str, str], runs: int, trajectories: int, data: Path) -> list[dict[str, Any]]:
    """Run the experiment on a fresh lab with ``env``; per session: algorithm, seed, waited, wall, node."""
    srv = start_server(data, extra_env=env)
    try:
        with srv.client() as client:
            body = {"name": "bench", "plant": "pendulum", "algorithms": VARIANTS, "runs": runs}
            sessions = client.post("/api/experiments", json={**body, "trajectories": trajectories}).json()[
                "sessions"
            ]
            for s in sessions:
                done = wait_status(client, s["id"], ("finished", "failed"), timeout=3600)
                assert done["status"] == "finished", done
        with Repository(data / "erlab.db") as repo:
            out = []
            for s in sessions:
                rec = repo.get_session(s["id"])
                queued = next(e["at"] for e in repo.events(s["id"]) if e["message"] == "queued")
                placed = [e["data"] for e in repo.events(s["id"]) if e["kind"] == "placement"]
                assert rec.started_at is not None and rec.finished_at is not None
                out.append(
                    {
                        "algorithm": rec.algorithm,
                        "seed": rec.seed,
                        "waited": rec.started_at - queued,
                        "wall": rec.finished_at - rec.started_at,
                        "node": placed[-1].get("node") if placed else None,
                        "started": rec.started_at,
                        "finished": rec.finished_at,
                    }
                )
        return out
    finally:
        stop_server(srv)


def commit_rate(steps: int = 600) -> float:
    """Steps per second the lab commits for sessions that run elsewhere: per step, what a Ray session sends
    back (a 300-sample pendulum trajectory in one transaction, then a snapshot with θ), through the same
    Recorder, into a fresh file."""
    import numpy as np

    from backend.recording import Recorder
    from learners.memory import Trajectory
    from storage import Snapshot

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp, Repository(Path(tmp) / "ingest.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={}, seed=0)
        recorder = Recorder(repo, sid)
        x = rng.normal(size=(300, 2))
        t0 = time.perf_counter()
        for l in range(1, steps + 1):
            traj = Trajectory(
                l,
                (l - 1) * 300,
                x,
                rng.normal(size=(300, 1)),
                np.zeros(300, np.int64),
                x,
                rng.normal(size=300),
                np.zeros(300, np.int64),
            )
            recorder(_collected(traj))
            recorder.repo.add_snapshot(
                recorder.session_id,
                Snapshot(
                    l,
                    l * 1.5,
                    rng.normal(size=(3, 121)),
                    {"l": l, "rng": {"s": 1}},
                    l * 3000,
                    {"epsilon": 0.5},
                ),
            )
        return steps / (time.perf_counter() - t0)


def _collected(traj: Any) -> Any:
    from learners.events import TrajectoryCollected

    return TrajectoryCollected(
        traj.l, traj, -100.0, traj.l * 1.5, traj.l * 300, {"epsilon": 0.5}, time.time()
    )


def makespan(rows: list[dict[str, Any]]) -> float:
    return max(r["finished"] for r in rows) - min(r["started"] - r["waited"] for r in rows)


def main() -> None:
    parser = argparse.ArgumentParser(description="Ray executor overhead against local workers")
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--trajectories", type=int, default=200)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cpus = str(os.cpu_count() or 1)
    with tempfile.TemporaryDirectory() as tmp:
        local = experiment({"ERLAB_WORKERS": cpus}, args.runs, args.trajectories, Path(tmp) / "local")
        ray_rows = experiment(
            {"ERLAB_EXECUTOR": "ray", "ERLAB_WORKERS": cpus}, args.runs, args.trajectories, Path(tmp) / "ray"
        )
        from ray.cluster_utils import Cluster

        client_port = free_port()
        cluster = Cluster(
            initialize_head=True,
            head_node_args={
                "num_cpus": 0,
                "include_dashboard": False,
                "node_ip_address": "127.0.0.1",
                "ray_client_server_port": client_port,
            },
        )
        for _ in range(2):
            cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        cluster.wait_for_nodes()
        try:
            env = {"ERLAB_EXECUTOR": "ray", "ERLAB_RAY_ADDRESS": f"ray://127.0.0.1:{client_port}"}
            nodes = experiment(env, 2, min(args.trajectories, 50), Path(tmp) / "nodes")
        finally:
            cluster.shutdown()
    ingest = statistics.median(commit_rate() for _ in range(3))
    session_steps = args.trajectories / statistics.median(r["wall"] for r in ray_rows)
    by_key = {(r["algorithm"], r["seed"]): r for r in local}
    overheads = [
        (r["wall"] - by_key[(r["algorithm"], r["seed"])]["wall"])
        / by_key[(r["algorithm"], r["seed"])]["wall"]
        for r in ray_rows
    ]
    per_node: dict[str, int] = {}
    for r in nodes:
        per_node[r["node"]] = per_node.get(r["node"], 0) + 1
    out = {
        "sessions": len(local),
        "local": {
            "wall_s_median": statistics.median(r["wall"] for r in local),
            "wait_s_median": statistics.median(r["waited"] for r in local),
            "makespan_s": makespan(local),
        },
        "ray": {
            "wall_s_median": statistics.median(r["wall"] for r in ray_rows),
            "wait_s_median": statistics.median(r["waited"] for r in ray_rows),
            "makespan_s": makespan(ray_rows),
        },
        "ray_overhead_per_session_median": statistics.median(overheads),
        "two_nodes": {"sessions_per_node": per_node},
        "ingest_steps_per_s": ingest,
        "session_steps_per_s": session_steps,
        "ingest_ceiling_sessions": ingest / session_steps,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(
        f"{len(local)} sessions (4 ER variants × {args.runs} runs, pendulum, {args.trajectories} trajectories), {cpus} CPUs"
    )
    for name in ("local", "ray"):
        o = out[name]
        print(
            f"  {name:5s} wall per session median {o['wall_s_median']:6.2f} s, wait to run {o['wait_s_median']:5.2f} s, makespan {o['makespan_s']:6.1f} s"
        )
    print(
        f"  Ray overhead per session (median of (ray − local) / local): {100 * out['ray_overhead_per_session_median']:+.1f}%"
    )
    print(f"  two-node harness: sessions per node {list(per_node.values())} ({len(per_node)} nodes used)")
    print(
        f"  lab ingest {ingest:.0f} steps/s (trajectory + snapshot each); a session makes {session_steps:.0f} "
        f"steps/s: ceiling ≈ {ingest / session_steps:.0f} sessions at once"
    )


if __name__ == "__main__":
    main()
