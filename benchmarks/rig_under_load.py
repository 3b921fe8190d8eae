"""A rig session beside a CPU-bound load on every core (issue 27): what the load costs the rig's timing
truth, with and without real-time priority for the lab's loop and the rig's.

For each case a fresh lab and an emulated pendulum rig (Ts = 5 ms) run one ER-Q session of ``--trials``
trials of 300 samples (teleported starts, evaluations off); the load is one busy process per core at normal
priority. Reported per case: the states the lab never saw, late actions (the rig's own count), broken
transitions stored (not one period: kept out of replay), and the lab's state→action latency p50 / p99 /
max over all the trials' samples (medians and the worst of the per-trial figures). The baseline is the
same session without load, in the same run.

    .venv/bin/python benchmarks/rig_under_load.py [--trials 20] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from backend.rigs.emulated import serve_command
from tests.conftest import REPO, start_server, stop_server


def _spin(stop: Any) -> None:
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1


@contextlib.contextmanager
def cpu_load(on: bool) -> Iterator[None]:
    """One busy process per core, at normal priority."""
    if not on:
        yield
        return
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    procs = [ctx.Process(target=_spin, args=(stop,), daemon=True) for _ in range(os.cpu_count() or 1)]
    for proc in procs:
        proc.start()
    try:
        yield
    finally:
        stop.set()
        for proc in procs:
            proc.join(5)


def run_case(*, load: bool, priority: int, trials: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        srv = start_server(Path(tmp) / "lab", rigs=("bench",), extra_env={"ERLAB_RIG_PRIORITY": str(priority),
                                                         "ERLAB_RIG_MISSED_LIMIT": "1.0"})  # fmt: skip
        rig = subprocess.Popen(
            [*serve_command("pendulum", "bench", f"tcp/127.0.0.1:{srv.zenoh_port}"),
             "--credentials", str(srv.login("bench")), "--priority", str(priority)],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            with srv.client() as client:
                deadline = time.monotonic() + 30
                while not any(p.get("rig") == "bench" for p in client.get("/api/plants").json()):
                    assert time.monotonic() < deadline, "the rig did not come online"
                    time.sleep(0.2)
                body = {
                    "plant": "pendulum",
                    "algorithm": "er-q-samples",
                    "trajectories": trials,
                    "params": {"T": 300, "eval_every": 100_000},
                    "source": {"rig": "bench", "teleport": True},
                }
                sid = client.post("/api/sessions", json=body).json()["id"]
                with cpu_load(load):
                    client.post(f"/api/sessions/{sid}/start")
                    while client.get(f"/api/sessions/{sid}").json()["status"] in ("queued", "running"):
                        time.sleep(0.5)
                status = client.get(f"/api/sessions/{sid}").json()
                timings = [t["timing"] for t in client.get(f"/api/sessions/{sid}/trajectories").json()]
        finally:
            rig.terminate()
            rig.wait(10)
            stop_server(srv)
    total = sum(t["samples"] for t in timings)
    return {
        "status": status["status"],
        "error": status["error"],
        "trials": len(timings),
        "samples": total,
        "missed_states": sum(t["missed_states"] for t in timings),
        "late_actions": sum(t["late_actions"] for t in timings),
        "broken_transitions": sum(t["broken_transitions"] for t in timings),
        "rig_overruns": sum(t["rig_overruns"] for t in timings),
        "latency_ms_p50": float(np.median([t["latency_ms_p50"] for t in timings])),
        "latency_ms_p99": float(np.median([t["latency_ms_p99"] for t in timings])),
        "latency_ms_max": float(max(t["latency_ms_max"] for t in timings)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cases = {
        "baseline (no load, real-time priority)": {"load": False, "priority": 50},
        "load, real-time priority": {"load": True, "priority": 50},
        "load, normal priority": {"load": True, "priority": 0},
    }
    results = {name: run_case(trials=args.trials, **case) for name, case in cases.items()}
    if args.json:
        print(json.dumps(results))
        return
    for name, r in results.items():
        print(
            f"{name:40s} {r['samples']:5d} samples: missed states {r['missed_states']}, late actions "
            f"{r['late_actions']}, broken transitions {r['broken_transitions']}, rig overruns {r['rig_overruns']}; "
            f"latency p50 {r['latency_ms_p50']:.3f} / p99 {r['latency_ms_p99']:.3f} / max {r['latency_ms_max']:.2f} ms"
            f" — {r['status']}{': ' + r['error'] if r['error'] else ''}"
        )


if __name__ == "__main__":
    main()
