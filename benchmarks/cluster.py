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
        cpu0 = lab_cpu_seconds(srv.process.pid)
        with srv.client() as client:
            body = {"name": "bench", "plant": "pendulum", "algorithms": VARIANTS, "runs": runs}
            sessions = client.post("/api/experiments", json={**body, "trajectories": trajectories}).json()[
                "sessions"
            ]
            for s in sessions:
                done = wait_status(client, s["id"], ("finished", "failed"), timeout=3600)
                assert done["status"] == "finished", done
        lab_cpu = lab_cpu_seconds(srv.process.pid) - cpu0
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
                        "steps": rec.trajectories,
                        "lab_cpu_s": lab_cpu / len(sessions),
                    }
                )
        return out
    finally:
        stop_server(srv)


def lab_cpu_seconds(pid: int) -> float:
    """The CPU time (user + system) a process has used, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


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
        "session_steps_per_s": session_steps,
        # the lab's CPU per committed step through the real Ray path (polling by this script included)
        "lab_cpu_ms_per_step": {
            name: 1e3 * sum(r["lab_cpu_s"] for r in rows) / sum(r["steps"] for r in rows)
            for name, rows in (("local", local), ("ray", ray_rows))
        },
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
    cpu = out["lab_cpu_ms_per_step"]
    print(
        f"  lab CPU per committed step: Ray {cpu['ray']:.3f} ms (the lab commits the nodes' steps), local "
        f"{cpu['local']:.3f} ms (workers commit their own); a session makes {session_steps:.0f} steps/s "
        "(the lab's ingest ceiling: benchmarks/ingest.py)"
    )


if __name__ == "__main__":
    main()
