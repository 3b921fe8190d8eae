"""/api/health beside the unauthenticated attacks of issue 26 (and beside heavy authenticated reads): its
p50 and p99 with nothing else running (the baseline, in the same run), then beside each load.

- cookie: 8 threads sending `Cookie: a="\\\\…"` (30 000 backslashes, within the header bound; 80 000 took the
  old parser 25 s) as fast as they are answered;
- headers: 8 threads sending 1 MB of headers, and 10 000 headers;
- slow clients: 120 connections (under the per-client cap of 128) holding half a request (the server cuts them after its header deadline; the
  benchmark reopens them), with the default limits;
- heavy reads: 40 concurrent clients asking policy maps at resolution 200 on a learned session (authenticated),
  each waiting as Retry-After says when refused.

    .venv/bin/python benchmarks/http_attacks.py [--seconds 10] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import socket
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.conftest import LabServer, start_server, stop_server


def health_times(srv: LabServer, seconds: float) -> list[float]:
    times = []
    with httpx.Client(timeout=60) as client:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            t0 = time.perf_counter()
            client.get(f"{srv.url}/api/health")
            times.append(time.perf_counter() - t0)
            time.sleep(0.01)
    return times


def summary(times: list[float]) -> dict[str, float]:
    ordered = sorted(times)
    return {
        "n": len(ordered),
        "p50_ms": round(1000 * statistics.median(ordered), 2),
        "p99_ms": round(1000 * ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))], 2),
        "max_ms": round(1000 * ordered[-1], 2),
    }


def port_of(srv: LabServer) -> int:
    return int(srv.url.rsplit(":", 1)[1])


def send(srv: LabServer, data: bytes) -> None:
    with (
        contextlib.suppress(OSError),
        socket.create_connection(("127.0.0.1", port_of(srv)), timeout=30) as sock,
    ):
        sock.sendall(data)
        sock.recv(4096)


@contextlib.contextmanager
def load(threads: int, job: Callable[[], None]) -> Iterator[None]:
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            job()

    workers = [threading.Thread(target=loop, daemon=True) for _ in range(threads)]
    for w in workers:
        w.start()
    try:
        yield
    finally:
        stop.set()
        for w in workers:
            w.join(60)


def slow_client(srv: LabServer) -> None:
    """One connection holding half a request until the server cuts it off."""
    with (
        contextlib.suppress(OSError),
        socket.create_connection(("127.0.0.1", port_of(srv)), timeout=30) as sock,
    ):
        sock.sendall(b"GET /api/health HTTP/1.1\r\nhost: x\r\nx-slow: ")
        sock.recv(4096)


def learned_session(srv: LabServer) -> int:
    with srv.client() as client:
        body = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 5}
        sid = int(client.post("/api/sessions", json=body).json()["id"])
        client.post(f"/api/sessions/{sid}/start")
        while client.get(f"/api/sessions/{sid}").json()["status"] != "finished":
            time.sleep(0.2)
    return sid


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    srv = start_server(Path(tempfile.mkdtemp()) / "lab", rigs=())
    results: dict[str, Any] = {}
    try:
        results["baseline"] = summary(health_times(srv, args.seconds))
        cookie = b'GET /api/sessions HTTP/1.1\r\nhost: x\r\ncookie: a="' + b"\\" * 30_000 + b'"\r\n\r\n'
        with load(8, lambda: send(srv, cookie)):
            results["cookie"] = summary(health_times(srv, args.seconds))
        big = b"GET /api/health HTTP/1.1\r\nhost: x\r\nx-big: " + b"a" * 1_000_000 + b"\r\n\r\n"
        many = (
            b"GET /api/health HTTP/1.1\r\nhost: x\r\n"
            + b"".join(b"x%d: 1\r\n" % i for i in range(10_000))
            + b"\r\n"
        )
        with load(4, lambda: send(srv, big)), load(4, lambda: send(srv, many)):
            results["headers"] = summary(health_times(srv, args.seconds))
        with load(
            120, lambda: slow_client(srv)
        ):  # under the per-client cap: the health client must still get in
            results["slow_clients"] = summary(health_times(srv, args.seconds))
        sid = learned_session(srv)
        with httpx.Client(
            base_url=srv.url, headers={"Authorization": f"Bearer {srv.token}"}, timeout=120
        ) as heavy:

            def policy_map() -> None:
                r = heavy.get(f"/api/sessions/{sid}/policy", params={"resolution": 200})
                if r.status_code == 503:  # as a client should: come back when it says
                    time.sleep(float(r.headers.get("retry-after", "1")))

            with load(40, policy_map):
                results["heavy_reads"] = summary(health_times(srv, args.seconds))
    finally:
        stop_server(srv)
    base = results["baseline"]["p99_ms"]
    for row in results.values():
        row["p99_ratio"] = round(row["p99_ms"] / base, 2) if base else None
    if args.json:
        print(json.dumps(results))
    else:
        for name, row in results.items():
            print(
                f"{name:13s} p50 {row['p50_ms']:8.2f} ms  p99 {row['p99_ms']:8.2f} ms  max {row['max_ms']:8.2f} ms  ×{row['p99_ratio']}"
            )


if __name__ == "__main__":
    main()
