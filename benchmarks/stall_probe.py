"""How often this machine stops running us: one process per CPU, pinned to it at the highest real-time
priority it can get, sleeps 1 ms at a time and records every wake-up more than ``--threshold`` ms after the
previous one. On a virtual machine whose host deschedules a vCPU, whatever runs on that vCPU (a rig, the
lab's control loop) freezes with it; nothing a program inside can do prevents it. benchmarks/realtime.py
runs it beside the rig and matches its stalls against the missed deadlines.

    .venv/bin/python benchmarks/stall_probe.py [--seconds 20] [--threshold 5] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import os
import signal
import time
from multiprocessing.queues import Queue
from multiprocessing.synchronize import Event as EventType
from typing import Any


def _watch_cpu(cpu: int, seconds: float, threshold_ms: float, stop: EventType, out: Queue) -> None:
    """One process per CPU, pinned: a stall of one vCPU freezes only what runs on it."""
    os.sched_setaffinity(0, {cpu})
    with contextlib.suppress(PermissionError, OSError):  # unprivileged: measure at normal priority
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(os.sched_get_priority_max(os.SCHED_FIFO)))
    policy = "SCHED_FIFO" if os.sched_getscheduler(0) == os.SCHED_FIFO else "SCHED_OTHER"
    stalls: list[tuple[float, float]] = []  # (CLOCK_MONOTONIC at its end, as the rig stamps states; ms)
    start = prev = time.monotonic()
    while prev < start + seconds and not stop.is_set():
        time.sleep(0.001)
        now = time.monotonic()
        if (now - prev) * 1000 > threshold_ms:
            stalls.append((round(now, 4), round((now - prev) * 1000, 2)))
        prev = now
    out.put((policy, round(prev - start, 1), stalls))


def probe(seconds: float, threshold_ms: float, stop: EventType | None = None) -> dict[str, Any]:
    """Watch every CPU for ``seconds`` (or until ``stop``); the stalls of all CPUs, in time order."""
    ctx = mp.get_context("spawn")
    stop = stop or ctx.Event()
    out: Queue = ctx.Queue()
    cpus = sorted(os.sched_getaffinity(0))
    procs = [ctx.Process(target=_watch_cpu, args=(c, seconds, threshold_ms, stop, out)) for c in cpus]
    for proc in procs:
        proc.start()
    results = [out.get() for _ in procs]
    for proc in procs:
        proc.join()
    stalls = sorted(s for _, _, found in results for s in found)
    gaps = [ms for _, ms in stalls]
    return {
        "seconds": max(r[1] for r in results),
        "cpus": len(cpus),
        "threshold_ms": threshold_ms,
        "policy": results[0][0],
        "stalls": len(stalls),
        "stall_ms_max": max(gaps, default=0.0),
        "stall_ms_total": round(sum(gaps), 1),
        "stall_ms": gaps,
        "stall_ended_at": [t for t, _ in stalls],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description="stalls of this machine seen by a real-time thread")
    parser.add_argument("--seconds", type=float, default=20)
    parser.add_argument("--threshold", type=float, default=5, help="a gap longer than this is a stall [ms]")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    stop = mp.get_context("spawn").Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())  # report what was seen so far
    result = probe(args.seconds, args.threshold, stop)
    if args.json:
        print(json.dumps(result))
        return
    print(
        f"{result['stalls']} stalls > {args.threshold} ms in {result['seconds']:.0f} s on {result['cpus']} CPUs"
        f" ({result['policy']}),"
        f" longest {result['stall_ms_max']} ms, {result['stall_ms_total']} ms in all"
    )


if __name__ == "__main__":
    main()
