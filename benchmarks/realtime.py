"""Real-time control over Zenoh on loopback: the pendulum rig at Ts = 5 ms against the lab for ``--seconds``
of trials, with a dashboard stream subscribed — state→action latency p50/p99, period jitter and missed
deadlines, from the lab's per-trial timing statistics. The baseline, measured in the same run, is the same
rig driven by a bare loop that answers each state with a constant action (no learner, no service).

    .venv/bin/python benchmarks/realtime.py [--seconds 60] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from websockets.sync.client import connect

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from backend.rigs.emulated import serve_command
from tests.conftest import REPO, start_server, stop_server


def bare_loop(port: int, seconds: float, data_dir: Path) -> dict[str, float]:
    from backend.rigs.remote import RemotePlant
    from backend.zenoh_auth import lab_credential
    from backend.zenoh_peer import ZenohPeer

    lab = lab_credential(data_dir)  # the lab's own login: only it may command a rig
    peer = ZenohPeer(connect=[f"tcp/127.0.0.1:{port}"], mode="client", user=lab.user, password=lab.password)
    peer.open()
    assert peer.session is not None
    plant = RemotePlant(peer.session, "bench", teleport=True)
    rng = np.random.default_rng(0)
    lat, missed, samples = [], 0, 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        plant.reset(rng, np.array([0.0, 0.0]))
        for _ in range(300):
            plant.step(np.array([0.0]))
        t = plant.finish_trial()
        lat.append(t["latency_ms_p99"])
        missed += t["missed_deadlines"]
        samples += t["samples"]
    plant.close()
    peer.close()
    return {"latency_ms_p99_worst_trial": float(max(lat)), "missed_deadlines": missed, "samples": samples}


def main() -> None:
    parser = argparse.ArgumentParser(description="real-time control latency over Zenoh")
    parser.add_argument("--seconds", type=float, default=60)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--stall-ms", type=float, default=2.0, help="the stall probe's threshold [ms]")
    args = parser.parse_args()
    trials = max(1, round(args.seconds / 1.5))
    probe = subprocess.Popen(
        [
            sys.executable,
            str(Path(__file__).with_name("stall_probe.py")),
            "--seconds",
            str(args.seconds + 40),
            "--threshold",
            str(args.stall_ms),
            "--json",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    with tempfile.TemporaryDirectory() as tmp:
        srv = start_server(Path(tmp), rigs=("bench",))
        rig = subprocess.Popen(
            [
                *serve_command("pendulum", "bench", f"tcp/127.0.0.1:{srv.zenoh_port}"),
                *("--credentials", str(srv.login("bench"))),
            ],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            client = srv.client()
            deadline = time.monotonic() + 30
            while not any(p.get("rig") == "bench" for p in client.get("/api/plants").json()):
                assert time.monotonic() < deadline, "rig did not come online"
                time.sleep(0.2)
            base = bare_loop(srv.zenoh_port, min(10.0, args.seconds), srv.data_dir)
            body = {
                "plant": "pendulum",
                "algorithm": "er-q-samples",
                "trajectories": trials,
                "params": {"eval_every": 100_000},
                "source": {"rig": "bench", "teleport": True},
            }
            sid = client.post("/api/sessions", json=body).json()["id"]
            seen = []

            def watch() -> None:
                with connect(f"{srv.ws_url}/api/sessions/{sid}/stream?token={srv.token}") as ws:
                    while True:
                        msg = json.loads(ws.recv(timeout=600))
                        seen.append(msg["type"])
                        if msg["type"] == "status" and msg["status"] in ("finished", "failed", "paused"):
                            return

            watcher = threading.Thread(target=watch)
            watcher.start()
            time.sleep(0.5)
            client.post(f"/api/sessions/{sid}/start")
            watcher.join()
            status = client.get(f"/api/sessions/{sid}").json()
            timings = [
                client.get(f"/api/sessions/{sid}/trajectories/{l}").json()["timing"]
                for l in range(1, status["progress"]["trajectories"] + 1)
            ]
            # the greedy evaluation rollouts (before the first trial and after the last) ran on the rig too
            eval_timings = [
                t
                for e in client.get(f"/api/sessions/{sid}/evaluations").json()
                for t in e.get("timing") or []
            ]
        finally:
            rig.terminate()
            rig.wait(10)
            stop_server(srv)
    probe.terminate()
    stalls = {"stalls": "probe ended early"}
    with contextlib.suppress(Exception):
        stalls = json.loads(probe.communicate(timeout=5)[0])
    p50 = float(np.median([t["latency_ms_p50"] for t in timings]))
    p99 = float(np.median([t["latency_ms_p99"] for t in timings]))
    worst = float(max(t["latency_ms_p99"] for t in timings))
    missed = int(sum(t["missed_deadlines"] for t in timings))
    overruns = int(sum(t.get("rig_overruns") or 0 for t in timings))
    eval_samples = int(sum(t["samples"] for t in eval_timings))
    eval_missed = int(sum(t["missed_deadlines"] for t in eval_timings))
    missed_at = [m for t in timings + eval_timings for m in t.get("missed_at_rig_time") or []]
    # a miss "during a stall" shows its state within 2 Ts of the end of a stall the probe saw
    ends = np.array(stalls.get("stall_ended_at") or [np.inf])
    in_stall = sum(bool(np.any(np.abs(ends - m) <= 0.010)) for m in missed_at)
    samples = int(sum(t["samples"] for t in timings))
    jitter = float(max(t["jitter_ms_max"] for t in timings))
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {platform.system()}",
        "session_status": status["status"],
        "trials": len(timings),
        "samples": samples,
        "latency_ms_p50_median_trial": p50,
        "latency_ms_p99_median_trial": p99,
        "latency_ms_p99_worst_trial": worst,
        "missed_deadlines": missed,
        "miss_events_during_machine_stall": f"{in_stall} of {len(missed_at)}",
        "evaluation_rollouts": {
            "rollouts": len(eval_timings),
            "samples": eval_samples,
            "missed_deadlines": eval_missed,
        },
        "rig_overruns": overruns,
        "jitter_ms_max": jitter,
        "machine_stalls": stalls,
        "stream_messages": len(seen),
        "baseline_bare_loop": base,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(
        f"pendulum rig at 5 ms, {samples} samples in {len(timings)} trials ({status['status']}), stream subscribed ({len(seen)} messages)"
    )
    print(
        f"  state→action latency: p50 {p50:.3f} ms (median trial), p99 {p99:.3f} ms (median trial), worst trial p99 {worst:.3f} ms"
    )
    print(
        f"  missed deadlines {missed} of {samples} ({100 * missed / max(samples, 1):.2f}%), worst period jitter {jitter:.2f} ms"
    )
    print(
        f"  evaluation rollouts on the rig: {len(eval_timings)}, missed deadlines {eval_missed} of {eval_samples}"
    )
    print(f"  rig overruns (the rig itself woke late; emulated time paused): {overruns}")
    shown = {k: v for k, v in stalls.items() if k not in ("stall_ms", "stall_ended_at")}
    print(f"  machine stalls seen by a real-time probe thread meanwhile: {shown}")
    print(
        f"  miss events (a late action, or states skipped at once) within 10 ms of a machine stall:"
        f" {in_stall} of {len(missed_at)}"
    )
    print(
        f"  baseline, bare loop without learner or service: worst trial p99 {base['latency_ms_p99_worst_trial']:.3f} ms, missed {base['missed_deadlines']} of {base['samples']}"
    )


if __name__ == "__main__":
    main()
