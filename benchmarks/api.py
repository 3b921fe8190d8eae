"""API latency under load: with 2 sessions running, 50 concurrent clients poll
``GET /api/sessions/{id}/curve?since=`` (each every ``--interval`` s) — p50/p99 latency — and a WebSocket subscriber measures the time
from a trajectory's end in the worker to its event on the socket (p50/p99). A real server on loopback.
The baseline is the same poll against an idle server, measured in the same run.

    .venv/bin/python benchmarks/api.py [--seconds 20] [--clients 50] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
from websockets.sync.client import connect

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.conftest import start_server, stop_server


async def poll(url: str, token: str, sid: int, clients: int, seconds: float, interval: float) -> list[float]:
    latencies: list[float] = []
    headers = {"Authorization": f"Bearer {token}"}
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(base_url=url, headers=headers, limits=limits, timeout=30) as client:
        start = time.monotonic()
        deadline = start + seconds

        async def one(i: int) -> None:
            since = -1
            await asyncio.sleep(interval * i / clients)  # clients spread over the interval, as pages are
            while time.monotonic() < deadline:
                t0 = time.perf_counter()
                r = await client.get(f"/api/sessions/{sid}/curve", params={"since": since})
                if time.monotonic() - start > 1.0:  # after the first second: connections are open
                    latencies.append(time.perf_counter() - t0)
                points = r.json()
                if points:
                    since = points[-1]["l"]
                await asyncio.sleep(interval)

        await asyncio.gather(*(one(i) for i in range(clients)))
    return latencies


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.array(values) * 1000, q))


def main() -> None:
    parser = argparse.ArgumentParser(description="API latency")
    parser.add_argument("--seconds", type=float, default=20)
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--interval", type=float, default=0.5, help="seconds each client waits between polls")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        srv = start_server(Path(tmp))
        try:
            client = srv.client()
            body = {
                "plant": "pendulum",
                "algorithm": "er-q-samples",
                "trajectories": 150,
                "params": {"eval_every": 1},
            }
            idle = client.post("/api/sessions", json=body).json()["id"]
            base = asyncio.run(
                poll(srv.url, srv.token, idle, args.clients, min(5.0, args.seconds), args.interval)
            )
            ids = [client.post("/api/sessions", json={**body, "seed": s}).json()["id"] for s in range(2)]
            delays: list[float] = []

            def listen() -> None:
                with connect(f"{srv.ws_url}/api/sessions/{ids[0]}/stream?token={srv.token}") as ws:
                    end = time.monotonic() + args.seconds + 5
                    while time.monotonic() < end:
                        try:
                            msg = json.loads(ws.recv(timeout=1))
                        except TimeoutError:
                            continue
                        if msg["type"] == "trajectory":
                            delays.append(time.time() - msg["ended_at"])

            listener = threading.Thread(target=listen)
            listener.start()
            time.sleep(0.5)
            for sid in ids:
                client.post(f"/api/sessions/{sid}/start")
            loaded = asyncio.run(poll(srv.url, srv.token, ids[0], args.clients, args.seconds, args.interval))
            listener.join()
            for sid in ids:
                client.post(f"/api/sessions/{sid}/stop")
        finally:
            stop_server(srv)
    out = {
        "clients": args.clients,
        "requests": len(loaded),
        "poll_p50_ms": pct(loaded, 50),
        "poll_p99_ms": pct(loaded, 99),
        "idle_poll_p50_ms": pct(base, 50),
        "idle_poll_p99_ms": pct(base, 99),
        "ws_events": len(delays),
        "ws_delay_p50_ms": pct(delays, 50) if delays else None,
        "ws_delay_p99_ms": pct(delays, 99) if delays else None,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(
        f"{args.clients} clients polling curve?since= every {args.interval} s for {args.seconds:.0f} s "
        f"with 2 sessions running ({len(loaded)} requests)"
    )
    print(
        f"  poll latency       p50 {out['poll_p50_ms']:7.2f} ms   p99 {out['poll_p99_ms']:7.2f} ms   (idle server: p50 {out['idle_poll_p50_ms']:.2f}, p99 {out['idle_poll_p99_ms']:.2f})"
    )
    if delays:
        print(
            f"  trajectory → WS    p50 {out['ws_delay_p50_ms']:7.2f} ms   p99 {out['ws_delay_p99_ms']:7.2f} ms   ({len(delays)} events)"
        )
    print(f"  median of all polls {statistics.median(loaded) * 1000:.2f} ms")


if __name__ == "__main__":
    main()
