"""Issue 26, point 1: no unauthenticated request costs more than a bounded, small amount. Each attack is sent
over a raw socket to a real server, with /api/health asked beside it: a cookie that was quadratic to parse,
oversized and countless headers, clients that send their headers or body slowly or never, and one client
opening connection after connection."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import stat
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import websockets
from websockets.asyncio.client import connect
from websockets.typing import Subprotocol

from backend.api.security import COOKIE, _cookies
from storage._base import READERS
from tests.conftest import LabServer, start_server, stop_server
from tests.polling import poll_until

LIMITS = {
    "ERLAB_HTTP_HEADER_TIMEOUT": "1",
    "ERLAB_HTTP_BODY_TIMEOUT": "1",
    "ERLAB_HTTP_MAX_CONNECTIONS_PER_CLIENT": "40",
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    data_dir = tmp_path_factory.mktemp("http-limits")
    stale = data_dir / "login-url"  # left world-readable by something else: the server makes it private
    stale.write_text("old\n")
    stale.chmod(0o644)
    srv = start_server(data_dir, extra_env=LIMITS, rigs=())
    yield srv
    stop_server(srv)


class HealthWatch:
    """/api/health asked every 20 ms from a thread of its own while an attack runs: its slowest answer."""

    def __init__(self, server: LabServer) -> None:
        self.url = f"{server.url}/api/health"
        self.times: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(timeout=30) as client:
            while not self._stop.wait(0.02):
                t0 = time.perf_counter()
                assert client.get(self.url).status_code == 200
                self.times.append(time.perf_counter() - t0)

    def __enter__(self) -> HealthWatch:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        poll_until(lambda: len(self.times) >= 5, 10, "five health answers")  # a quick attack gets them after
        self._stop.set()
        self._thread.join(30)


def raw(server: LabServer, data: bytes, *, timeout: float = 10) -> tuple[bytes, float]:
    """Send ``data`` on a new connection; the server's whole answer (until it closes) and how long it took."""
    port = int(server.url.rsplit(":", 1)[1])
    t0 = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(data)
        chunks = []
        while chunk := sock.recv(65536):
            chunks.append(chunk)
            if b"\r\n\r\n" in b"".join(chunks) and b"connection: close" not in b"".join(chunks).lower():
                break
    return b"".join(chunks), time.perf_counter() - t0


def status(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1]) if answer.startswith(b"HTTP/1.1 ") else 0


def test_the_token_cookie_is_read_in_linear_time() -> None:
    assert _cookies({"cookie": f'a=1; {COOKIE}="abc"; b=2'}) == {COOKIE: "abc"}
    assert _cookies({"cookie": "a=1"}) == {}
    backslashes = 'a="' + "\\" * 8000 + '"'
    t0 = time.perf_counter()
    assert _cookies({"cookie": backslashes}) == {}
    assert time.perf_counter() - t0 < 0.01  # http.cookies took ~0.25 s for these 8 000


def test_a_cookie_of_backslashes_costs_nothing_and_health_answers_beside_it(server: LabServer) -> None:
    """80 000 backslashes took the old parser 25.2 s with /api/health waiting; within the header bound a
    30 000-character one now answers 401 at once, and a longer one is refused 431 before any parsing."""
    cookie = b'a="' + b"\\" * 30_000 + b'"'
    with HealthWatch(server) as health:
        for _ in range(5):
            answer, took = raw(
                server, b"GET /api/sessions HTTP/1.1\r\nhost: x\r\ncookie: " + cookie + b"\r\n\r\n"
            )
            assert status(answer) == 401 and took < 1.0, (answer[:80], took)
        answer, _ = raw(
            server, b'GET /api/sessions HTTP/1.1\r\nhost: x\r\ncookie: a="' + b"\\" * 120_000 + b'"\r\n\r\n'
        )
        assert status(answer) == 431
    assert health.times and max(health.times) < 0.5, max(health.times)


def test_oversized_and_countless_headers_are_refused(server: LabServer) -> None:
    big, _ = raw(server, b"GET /api/health HTTP/1.1\r\nhost: x\r\nx-big: " + b"a" * 1_000_000 + b"\r\n\r\n")
    assert status(big) == 431 and b"over 32768 bytes" in big
    many = b"".join(b"x%d: 1\r\n" % i for i in range(10_000))
    countless, _ = raw(server, b"GET /api/health HTTP/1.1\r\nhost: x\r\n" + many + b"\r\n")
    assert status(countless) == 431 and b"more than 100 request headers" in countless
    with httpx.Client() as client:  # the server is still itself
        assert client.get(f"{server.url}/api/health").status_code == 200


def test_slow_or_silent_clients_are_cut_off_and_one_client_cannot_take_every_connection(
    server: LabServer,
) -> None:
    port = int(server.url.rsplit(":", 1)[1])
    with HealthWatch(server) as health:
        # 30 connections that send half a request line, and never the rest: each answered 408 and closed
        slow = [socket.create_connection(("127.0.0.1", port), timeout=10) for _ in range(30)]
        for sock in slow:
            sock.sendall(b"GET /api/health HTTP/1.1\r\nhost: x\r\nx-slow: ")
        t0 = time.perf_counter()
        answers = [sock.recv(4096) for sock in slow]
        cut_after = time.perf_counter() - t0
        assert all(status(a) == 408 for a in answers), answers[:2]
        assert all(sock.recv(10) == b"" for sock in slow)  # and closed
        assert cut_after < 5.0
        for sock in slow:
            sock.close()
        # one client at its cap of 40 open connections (the health watch holds one): the next is refused at
        # once, 503 with Retry-After
        idle = [socket.create_connection(("127.0.0.1", port), timeout=10) for _ in range(39)]  # + the watch
        try:
            extra = socket.create_connection(("127.0.0.1", port), timeout=10)
            refused = extra.recv(4096)
            extra.close()
            assert status(refused) == 503 and b"retry-after: 1" in refused.lower()
        finally:
            for sock in idle:
                sock.close()

        # given back once the server has seen them close
        def served() -> bool:
            try:
                return status(raw(server, b"GET /api/health HTTP/1.1\r\nhost: x\r\n\r\n")[0]) == 200
            except ConnectionResetError:  # still refused: the 503 came before the request was read
                return False

        poll_until(served, 10, "a connection served again")
        # a body that never completes: 408
        answer, took = raw(
            server, b"POST /api/sessions HTTP/1.1\r\nhost: x\r\ncontent-length: 100\r\n\r\n" + b"{" * 10
        )
        assert status(answer) == 408 and took < 5.0
    assert health.times and max(health.times) < 0.5, max(health.times)


def test_the_login_url_file_is_private_even_if_it_was_not(server: LabServer) -> None:
    login = server.data_dir / "login-url"
    assert stat.S_IMODE(login.stat().st_mode) == 0o600 and server.token in login.read_text()


def test_every_answer_carries_the_security_headers(server: LabServer) -> None:
    with httpx.Client() as client:
        for url in (f"{server.url}/api/health", f"{server.url}/api/sessions", f"{server.url}/"):
            headers = client.get(url).headers
            assert (
                headers["x-content-type-options"] == "nosniff" and headers["x-frame-options"] == "SAMEORIGIN"
            )
            assert headers["referrer-policy"] == "no-referrer"
            assert "frame-ancestors 'self'" in headers["content-security-policy"]
            assert "script-src 'self'" in headers["content-security-policy"]


def test_heavy_reads_beyond_their_slots_are_503_and_health_stays_fast(tmp_path: Path) -> None:
    """Issue 26, point 2: forty concurrent policy maps put /api/health at p50 1.3 s; now at most
    ERLAB_HEAVY_READS (2 here) run, in processes of their own, the rest are 503 with Retry-After at once. A
    compute process killed costs one 503; the lab killed leaves none behind."""
    srv = start_server(tmp_path / "heavy", extra_env={"ERLAB_HEAVY_READS": "2"}, rigs=())
    try:
        with srv.client() as client:
            body = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 2}
            sid = client.post("/api/sessions", json=body).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            poll_until(lambda: client.get(f"/api/sessions/{sid}").json()["status"] == "finished", 60, "done")
        codes: list[int] = []

        def policy() -> None:
            with srv.client() as c:
                codes.append(c.get(f"/api/sessions/{sid}/policy", params={"resolution": 400}).status_code)

        with HealthWatch(srv) as health:
            threads = [threading.Thread(target=policy) for _ in range(20)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(120)
        assert codes.count(200) >= 2 and codes.count(503) >= 10 and set(codes) <= {200, 503}, codes
        assert sorted(health.times)[len(health.times) // 2] < 0.2, sorted(health.times)
        # the maps were computed in processes of their own, bound to the lab's life
        computing = spawned_children(srv.process.pid)
        assert computing, "no compute process"
        os.kill(computing[0], signal.SIGKILL)
        with srv.client() as client:
            answers = [client.get(f"/api/sessions/{sid}/policy").status_code for _ in range(3)]
        assert answers[-1] == 200 and set(answers) <= {200, 503}, answers  # 503 for the one that met it
        os.kill(srv.process.pid, signal.SIGKILL)
        left = spawned_children(srv.process.pid) + computing[1:]
        poll_until(
            lambda: not any(Path(f"/proc/{pid}").exists() for pid in left), 10, "compute processes gone"
        )
    finally:
        stop_server(srv)


def spawned_children(pid: int) -> list[int]:
    """The processes ``pid`` started with multiprocessing's spawn (before any session: its compute pool)."""
    found = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat_file.parent / "cmdline").read_bytes()
            if int(fields[1]) == pid and b"spawn_main" in cmdline:
                found.append(int(stat_file.parent.name))
    return found


def database_descriptors(pid: int) -> int:
    count = 0
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            count += "erlab.db" in os.readlink(fd)
    return count


def test_a_burst_of_reads_leaves_a_bounded_number_of_database_descriptors(server: LabServer) -> None:
    """Issue 26, point 4: 400-request bursts took the server's database descriptors from 89 to 409 (a read
    connection per thread, freed by the garbage collector). Reads borrow from a bounded pool now."""
    with server.client() as client:
        sid = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()[
            "id"
        ]

    def reads() -> None:
        with server.client() as c:
            for _ in range(10):
                assert c.get(f"/api/sessions/{sid}").status_code == 200
                assert c.get("/api/sessions").status_code == 200

    most = 0
    for _ in range(2):  # two bursts: the second must not add to the first
        threads = [threading.Thread(target=reads) for _ in range(40)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        most = max(most, database_descriptors(server.process.pid))
    # the writer and at most READERS readers, each with the database, its -wal and -shm; the lock file
    assert most <= 3 * (1 + READERS) + 2, most


def test_visers_own_port_answers_only_the_lab_s_relay(server: LabServer) -> None:
    """Issue 26, point 4: viser's loopback port served the scene (and took its commands) from any process of
    the host. Now it refuses what does not carry the relay's secret; through the lab, the page loads."""
    with server.client() as client:
        assert client.get("/api/viewer").status_code == 200  # viser starts on first use
        page = client.get("/api/viewer/ui/")
        assert page.status_code == 200 and "<html" in page.text.lower()
    direct = httpx.get(f"http://127.0.0.1:{server.viewer_port}/", timeout=10)
    assert direct.status_code == 403, direct.status_code
    with pytest.raises(websockets.InvalidStatus) as refused:
        asyncio.run(open_socket(f"ws://127.0.0.1:{server.viewer_port}"))
    assert refused.value.response.status_code == 403


async def open_socket(url: str) -> None:
    async with connect(url, subprotocols=[Subprotocol("viser-v1")]) as ws:
        await ws.recv()
