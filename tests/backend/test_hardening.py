"""Hostile input against a real server: what an API fuzzer and a hand probe found (issue 16), each
reproduced here first. Never a 500; stored data intact."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from backend import __version__
from tests.conftest import LabServer, start_server, stop_server
from tests.polling import wait_status

BIG = 2**63  # one past SQLite's (and a C int64's) largest integer


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("hardening"))
    yield srv
    stop_server(srv)


def session(client: httpx.Client, **params: Any) -> dict[str, Any]:
    r = client.post(
        "/api/sessions",
        json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 2, "params": params},
    )
    assert r.status_code == 201, r.text
    body: dict[str, Any] = r.json()
    return body


@pytest.mark.parametrize(
    "path",
    [
        f"/api/sessions/{BIG}",
        f"/api/sessions/{BIG}/curve",
        f"/api/sessions/1/curve?since={BIG}",
        f"/api/sessions?offset={BIG}",
        f"/api/sessions?experiment={BIG}",
        f"/api/sessions/1/trajectories/{BIG}",
        f"/api/sessions/1/samples?offset={BIG}",
        f"/api/experiments/{BIG}",
        f"/api/sessions/-{BIG + 1}",
    ],
)
def test_integers_past_64_bits_are_refused_not_a_500(server: LabServer, path: str) -> None:
    with server.client() as client:
        r = client.get(path)
    assert r.status_code in (404, 422), (path, r.status_code, r.text)


def test_a_stream_for_an_id_past_64_bits_closes_cleanly(server: LabServer) -> None:
    with (
        connect(f"{server.ws_url}/api/sessions/{BIG}/stream?token={server.token}") as ws,
        pytest.raises(ConnectionClosed) as closed,
    ):
        ws.recv(timeout=5)
    assert closed.value.rcvd is not None and closed.value.rcvd.code in (4404, 4422)


@pytest.mark.parametrize(
    ("params", "field", "text"),
    [
        ({"N": int("9" * 4000)}, "N", ""),
        ({"T": 5.5}, "T", "integer"),
        ({"T": "5"}, "T", "integer"),
        ({"alpha": "0.1"}, "alpha", "number"),
        ({"alpha": True}, "alpha", "number"),
        ({"rbf_points": [0, 0]}, "rbf_points", ""),
        ({"rbf_points": [2.5, 3.7]}, "rbf_points", "integer"),
        ({"rbf_points": [10**30, 2]}, "rbf_points", ""),
        ({"rbf_points": [400, 400]}, "rbf_points", "2 to 100"),
        ({"rbf_points": [11, 11, 11]}, "rbf_points", "2 values"),
    ],
)
def test_hyperparameters_are_validated_at_creation(
    server: LabServer, params: dict[str, Any], field: str, text: str
) -> None:
    with server.client() as client:
        r = client.post(
            "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples", "params": params}
        )
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"][-1] == field and text in d["msg"] for d in detail), detail


def test_an_approximator_past_the_size_limit_is_refused(server: LabServer) -> None:
    with server.client() as client:
        r = client.post(
            "/api/sessions",
            json={
                "plant": "manipulator",
                "algorithm": "er-q-samples",
                "params": {"rbf_points": [20, 20, 20, 20]},
            },
        )
    assert r.status_code == 422 and "160000 state features; at most 20000" in r.text, r.text


def test_a_chunked_body_is_counted_as_it_streams(server: LabServer) -> None:
    def chunks() -> Iterator[bytes]:
        yield b'{"plant": "pendulum", "algorithm": "er-q-samples", "params": {"x": "'
        for _ in range(200):
            yield b"x" * 100_000  # 20 MB in all, never announced
        yield b'"}}'

    with server.client() as client:
        r = client.post("/api/sessions", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413, r.text


def test_ids_are_never_reused(server: LabServer) -> None:
    with server.client() as client:
        first = session(client)["id"]
        assert client.delete(f"/api/sessions/{first}").status_code == 204
        second = session(client)["id"]
    assert second > first


def test_delete_right_after_stop(server: LabServer) -> None:
    with server.client() as client:
        sid = session(client, T=300)["id"]
        client.post(f"/api/sessions/{sid}/start")
        client.post(f"/api/sessions/{sid}/stop")
        r = client.delete(f"/api/sessions/{sid}")
        assert r.status_code == 204, r.text
        assert client.get(f"/api/sessions/{sid}").status_code == 404


def test_the_login_redirect_stays_on_this_server(server: LabServer) -> None:
    for path in ("//evil.example/", "/\\evil.example/", "//evil.example/%2F.."):
        r = httpx.get(f"{server.url}{path}?token={server.token}", follow_redirects=False)
        assert r.status_code in (303, 400), r.status_code
        location = r.headers.get("location", "/")
        assert location.startswith("/") and not location.startswith("//") and "\\" not in location, location


def _raw(server: LabServer, request_line: bytes) -> bytes:
    host, port = server.url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=5) as sock:
        sock.sendall(request_line + b"\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        out = b""
        while chunk := sock.recv(65536):
            out += chunk
    return out


def test_a_header_injection_attempt_is_a_400(server: LabServer) -> None:
    answer = _raw(server, f"GET /x%0d%0aSet-Cookie:%20evil=1?token={server.token} HTTP/1.1".encode())
    assert answer.startswith(b"HTTP/1.1 400"), answer[:200]
    assert b"evil=1" not in answer.split(b"\r\n\r\n")[0]


def test_a_websocket_from_another_origin_is_refused(server: LabServer) -> None:
    login = httpx.get(f"{server.url}/?token={server.token}", follow_redirects=False)
    cookie = login.headers["set-cookie"].split(";")[0]
    with session_client(server) as client:
        sid = session(client)["id"]
    url = f"{server.ws_url}/api/sessions/{sid}/stream"
    with (
        pytest.raises((InvalidStatus, ConnectionClosed)),
        connect(url, additional_headers={"Cookie": cookie, "Origin": "http://evil.example"}) as ws,
    ):
        ws.recv(timeout=5)
    with connect(url, additional_headers={"Cookie": cookie, "Origin": server.url}) as ws:
        assert '"hello"' in str(ws.recv(timeout=5))


def session_client(server: LabServer) -> httpx.Client:
    return server.client()


def test_health_without_a_token_says_only_status_and_version(server: LabServer) -> None:
    body = httpx.get(f"{server.url}/api/health").json()
    assert body == {"status": "ok", "version": __version__}
    with server.client() as client:
        full = client.get("/api/health").json()
    assert full["database"].endswith("erlab.db") and "pids" in full["workers"]


def test_the_viewer_url_does_not_come_from_the_host_header(server: LabServer) -> None:
    answer = httpx.get(
        f"{server.url}/api/viewer",
        headers={"Authorization": f"Bearer {server.token}", "Host": "attacker.example:1"},
    )
    url = answer.json()["url"]
    assert "attacker.example" not in url


def test_samples_pages_match_the_full_read(server: LabServer) -> None:
    with server.client() as client:
        sid = session(client, T=100)["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_status(client, sid, ("finished",), timeout=60)
        whole = client.get(f"/api/sessions/{sid}/samples", params={"limit": 1000}).json()
        assert whole["total"] == 200
        for offset, limit in ((0, 1), (99, 2), (150, 100), (199, 5), (200, 3)):
            page = client.get(
                f"/api/sessions/{sid}/samples", params={"offset": offset, "limit": limit}
            ).json()
            assert page["total"] == 200
            for column, values in page["samples"].items():
                assert values == whole["samples"][column][offset : offset + limit], (offset, limit, column)


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def test_a_disconnected_stream_ends_its_task(server: LabServer) -> None:
    with server.client() as client:
        sid = session(client)["id"]
    url = f"{server.ws_url}/api/sessions/{sid}/stream?token={server.token}"
    for _ in range(50):  # warm up: allocator pools, first-use imports
        with connect(url) as ws:
            ws.recv(timeout=5)
    before = rss_mb(server.process.pid)
    for _ in range(600):
        with connect(url) as ws:
            ws.recv(timeout=5)  # hello, then the client goes
    time.sleep(0.5)
    grown = rss_mb(server.process.pid) - before
    assert grown < 15, f"RSS grew {grown:.1f} MB over 600 streams"


def test_sigterm_with_streams_open_stops_the_server(tmp_path_factory: pytest.TempPathFactory) -> None:
    srv = start_server(tmp_path_factory.mktemp("sigterm"))
    try:
        with srv.client() as client:
            sid = session(client)["id"]
        streams = [connect(f"{srv.ws_url}/api/sessions/{sid}/stream?token={srv.token}") for _ in range(3)]
        for ws in streams:
            ws.recv(timeout=5)
        t0 = time.monotonic()
        srv.process.terminate()
        srv.process.wait(timeout=10)
        assert time.monotonic() - t0 < 5.0
        for ws in streams:
            ws.close()
    finally:
        if srv.process.poll() is None:
            stop_server(srv)


def test_a_wrong_method_is_405_with_every_method_the_path_takes(server: LabServer) -> None:
    with server.client() as client:
        for method, path, allowed in (
            ("PUT", "/api/sessions", "GET, HEAD, POST"),
            ("PUT", "/api/sessions/1", "DELETE, GET, HEAD, PATCH"),
            ("GET", "/api/sessions/1/start", "POST"),
        ):
            r = client.request(method, path)
            assert (r.status_code, r.headers.get("allow")) == (405, allowed), (method, path, r.text)
        assert client.get("/api/no-such-thing").status_code == 404


def test_the_openapi_document_tells_the_truth(server: LabServer) -> None:
    with server.client() as client:
        doc = client.get("/openapi.json").json()
    # plants are an open registry (plug-ins, plant files added while the lab runs): no enum to go stale
    plant = doc["components"]["schemas"]["SessionCreate"]["properties"]["plant"]
    assert "enum" not in plant and "GET /api/plants" in plant["description"]
    algorithm = doc["components"]["schemas"]["SessionCreate"]["properties"]["algorithm"]
    assert "enum" not in algorithm and "GET /api/algorithms" in algorithm["description"]
    export = doc["paths"]["/api/sessions/{session_id}/export"]["get"]["responses"]["200"]["content"]
    assert list(export) == ["text/csv", "application/zip"]  # format=npz is served too (issue 26)
    responses = doc["paths"]["/api/sessions/{session_id}"]["delete"]["responses"]
    assert {"401", "404", "409", "422"} <= set(responses)


def test_the_reference_is_answered_from_the_shipped_file(server: LabServer) -> None:
    import json

    from backend.services.reference import shipped_path

    with server.client() as client:
        answer = client.get("/api/plants/pendulum/reference").json()
    assert answer == json.loads(shipped_path("pendulum", 3201).read_text())  # the finest shipped


def test_the_3d_view_is_behind_the_token(server: LabServer) -> None:
    """viser has no authentication of its own: it listens on loopback and the lab relays it."""
    import viser

    assert httpx.get(f"{server.url}/api/viewer/ui/").status_code == 401
    with (
        connect(f"{server.ws_url}/api/viewer/ui", subprotocols=[f"viser-v{viser.__version__}"]) as ws,  # type: ignore[list-item]
        pytest.raises(ConnectionClosed) as closed,
    ):
        ws.recv(timeout=10)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4401
    with server.client() as client:
        page = client.get("/api/viewer/ui/")
        assert page.status_code == 200 and "<html" in page.text.lower()
        assert client.get("/api/viewer").json()["url"] == "/api/viewer/ui/"
    url = f"{server.ws_url}/api/viewer/ui?token={server.token}"
    with connect(url, subprotocols=[f"viser-v{viser.__version__}"]) as ws:  # type: ignore[list-item]
        assert ws.subprotocol == f"viser-v{viser.__version__}"
        assert ws.recv(timeout=10)  # viser's first scene message, relayed


def test_a_viewers_key_is_checked_everywhere_it_is_taken(server: LabServer) -> None:
    """A tab's own 3D view (issue 29, point 8) is named by a key the tab makes up: it reaches a JSON path,
    a URL and a header, so anything but 8–64 letters, digits, - and _ is refused, and a stranger with a
    good key still has no token."""
    import viser

    key = "a1b2c3d4e5f6a7b8"
    with server.client() as client:
        sid = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()[
            "id"
        ]
        for bad in ("../../etc", "short", "x" * 65, "a b c d e f", "key\u00e9key1"):
            answer = client.post(f"/api/sessions/{sid}/view", json={"what": "scene", "viewer": bad})
            assert answer.status_code == 422 and "viewer" in answer.text, answer.text
            assert client.get("/api/viewer", params={"viewer": bad}).status_code == 422
        held = client.post(f"/api/sessions/{sid}/view", json={"what": "scene", "viewer": key})
        assert held.status_code == 200 and held.json()["what"] == "scene"
        info = client.get("/api/viewer", params={"viewer": key}).json()
        assert info["plant"] == "pendulum" and info["url"] == f"/api/viewer/ui/v/{key}/"
        assert "<html" in client.get(info["url"]).text.lower()  # the same page, under the view's path
        assert client.get("/api/health").json()["status"] in ("ok", "degraded")
    assert httpx.get(f"{server.url}/api/viewer/ui/v/{key}/").status_code == 401
    protocol = [f"viser-v{viser.__version__}"]
    with (
        connect(f"{server.ws_url}/api/viewer/ui/v/{key}", subprotocols=protocol) as ws,  # type: ignore[arg-type]
        pytest.raises(ConnectionClosed) as closed,
    ):
        ws.recv(timeout=10)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4401
    with (
        connect(f"{server.ws_url}/api/viewer/ui/v/bad!key?token={server.token}", subprotocols=protocol) as ws,  # type: ignore[arg-type]
        pytest.raises(ConnectionClosed) as closed,
    ):
        ws.recv(timeout=10)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4404
    with connect(f"{server.ws_url}/api/viewer/ui/v/{key}?token={server.token}", subprotocols=protocol) as ws:  # type: ignore[arg-type]
        assert ws.recv(timeout=10)  # viser's first message, relayed as this view
