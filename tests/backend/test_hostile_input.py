"""Issue 26, point 3: input schemathesis cannot send — NaN and Infinity literals, lone surrogates, integers
past 64 bits, a NUL in a path — gets a clear 4xx that never repeats the input, and the server stays
itself. Each against the real server, over raw JSON bytes."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import httpx
import pytest

from tests.conftest import LabServer, start_server, stop_server
from tests.polling import poll_until, wait_trajectories

SESSION = b'{"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 2, %s}'
NUMERIC = [
    b'"seed": NaN',
    b'"seed": Infinity',
    b'"trajectories": -Infinity, "seed": 1',
    b'"params": {"alpha": NaN}',
    b'"params": {"N": 9223372036854775808}',
    b'"seed": -9223372036854775809',
]


def post(client: httpx.Client, path: str, body: bytes) -> httpx.Response:
    return client.post(path, content=body, headers={"content-type": "application/json"})


@pytest.mark.parametrize("field", NUMERIC, ids=[f.decode() for f in NUMERIC])
def test_non_json_numbers_and_64_bit_edges_are_422(lab_server: LabServer, field: bytes) -> None:
    with lab_server.client() as client:
        r = post(client, "/api/sessions", SESSION % field)
        assert r.status_code == 422, r.text
        message = r.json()["detail"][0]["msg"]
        assert "JSON number" in message or "64 bits" in message, message
        assert client.get("/api/health").status_code == 200


EDGES = ["NaN", "Infinity", "-Infinity", "9223372036854775808", "-9223372036854775809", "1e400"]
"""Literals Python's JSON reader takes and no JSON number is, and the first integers past 64 bits."""
MINIMAL = {
    "/api/sessions": {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 1},
    "/api/experiments": {"name": "x", "plant": "pendulum", "algorithms": ["er-q-samples"], "runs": 1,
                         "start": False},
    "/api/sweeps": {"name": "x", "plant": "pendulum", "algorithm": "er-q-samples", "space": {"alpha": [0.1]}},
    "/api/sessions/{session_id}/view": {"what": "rollout"},
}  # fmt: skip


def numeric_fields(client: httpx.Client) -> list[tuple[str, list[str]]]:
    """(route, path to the field) for every number of every JSON body in the live OpenAPI, and every numeric
    hyperparameter an algorithm takes in ``params``."""
    spec = client.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]

    def resolved(schema: dict[str, object]) -> dict[str, object]:
        while "$ref" in schema:
            schema = schemas[str(schema["$ref"]).rsplit("/", 1)[1]]
        return schema

    found = []
    for route, operations in spec["paths"].items():
        body = operations.get("post", {}).get("requestBody")
        if body is None:
            continue
        schema = resolved(body["content"]["application/json"]["schema"])
        for name, prop in schema.get("properties", {}).items():
            kinds = [resolved(prop), *(resolved(p) for p in resolved(prop).get("anyOf", []))]
            if any(k.get("type") in ("integer", "number") for k in kinds):
                found.append((route, [name]))
    assert {route for route, _ in found} == set(MINIMAL), found  # a new body joins MINIMAL
    for algorithm in client.get("/api/algorithms").json():
        for hp in algorithm["hyperparameters"]["pendulum"]:
            if hp["type"] in ("int", "float"):
                found.append(("/api/sessions", ["params", hp["name"]]))
    return found


def test_every_number_of_every_body_refuses_non_json_numbers_and_64_bit_edges(lab_server: LabServer) -> None:
    """Issue 26, point 3, over every field (not a sample of them): each numeric field of each JSON body, and
    each numeric hyperparameter, with each of EDGES: a 4xx whose answer is JSON, never a 500."""
    with lab_server.client() as client:
        sid = client.post("/api/sessions", json=MINIMAL["/api/sessions"]).json()["id"]
        fields = numeric_fields(client)
        assert len(fields) > 30, fields
        for route, where in fields:
            body = json.loads(json.dumps(MINIMAL[route]))
            target = body
            for key in where[:-1]:
                target = target.setdefault(key, {})
            target[where[-1]] = "@EDGE@"
            text = json.dumps(body)
            for edge in EDGES:
                r = post(client, route.format(session_id=sid), text.replace('"@EDGE@"', edge).encode())
                assert 400 <= r.status_code < 500, (route, where, edge, r.status_code, r.text)
                assert r.json()["detail"], r.text  # an answer JSON can carry, saying why
        assert client.get("/api/health").status_code == 200
        client.delete(f"/api/sessions/{sid}")


def test_a_lone_surrogate_is_refused_and_not_echoed(lab_server: LabServer) -> None:
    with lab_server.client() as client:
        r = post(client, "/api/sessions", SESSION % b'"name": "run \\ud800"')
        assert r.status_code == 422 and "surrogate" in r.json()["detail"][0]["msg"]
        assert "\\ud800" not in r.text
        experiments = post(client, "/api/experiments", b'{"name": "\\udfff", "runs": NaN}')
        assert experiments.status_code == 422


def test_a_view_with_an_out_of_range_trajectory_and_a_nul_path_are_not_500(lab_server: LabServer) -> None:
    with lab_server.client() as client:
        sid = client.post(
            "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 1}
        ).json()["id"]
        big = post(client, f"/api/sessions/{sid}/view", b'{"what": "trajectory", "l": 9223372036854775808}')
        assert big.status_code == 422, big.text
        seconds = post(client, f"/api/sessions/{sid}/view", b'{"what": "rollout", "seconds": Infinity}')
        assert seconds.status_code == 422, seconds.text
        assert client.get("/api/viewer/ui/%00").status_code == 404
        client.delete(f"/api/sessions/{sid}")


def test_a_session_that_would_take_the_host_is_refused_at_creation_naming_the_limit(
    lab_server: LabServer,
) -> None:
    """Issue 26, point 2: this body reached 15.9 GB of worker memory and kept growing (10¹⁰ samples)."""
    huge = {
        "plant": "manipulator",
        "algorithm": "er-q-samples",
        "trajectories": 100_000,
        "params": {"rbf_points": [50, 50, 2, 4], "N": 10_000, "T": 100_000},
    }
    with lab_server.client() as client:
        r = client.post("/api/sessions", json=huge)
        assert r.status_code == 422, r.text
        message = r.json()["detail"][0]["msg"]
        assert "ERLAB_SESSION_MEMORY_BUDGET" in message and "10,000,000,000 samples" in message, message
        as_experiment = {k: v for k, v in huge.items() if k != "algorithm"}
        experiment = client.post(
            "/api/experiments", json={**as_experiment, "algorithms": ["er-q-samples"], "name": "x", "runs": 1}
        )
        assert experiment.status_code == 422 and "budget" in experiment.text
        fine = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"})
        assert fine.status_code == 201
        client.delete(f"/api/sessions/{fine.json()['id']}")


def test_the_lab_s_queue_and_a_sweep_s_size_have_budgets_named_in_their_refusals(tmp_path: Path) -> None:
    """Issue 26, point 2: one sweep could queue 2 000 sessions and nothing bounded the queue. Now an
    experiment or sweep that would pass ERLAB_MAX_QUEUED_SESSIONS is 422 at creation (nothing stored), a
    start beyond it 503 with Retry-After; a sweep's size has its own ERLAB_MAX_SWEEP_SESSIONS."""
    env = {"ERLAB_WORKERS": "1", "ERLAB_MAX_QUEUED_SESSIONS": "3", "ERLAB_MAX_SWEEP_SESSIONS": "4"}
    srv = start_server(tmp_path / "lab", extra_env=env, rigs=())
    long = {"plant": "pendulum", "trajectories": 200, "algorithms": ["er-q-samples"], "name": "q"}
    try:
        with srv.client() as client:
            held = client.post("/api/experiments", json={**long, "runs": 3}).json()  # 1 runs, 2 wait
            assert len(held["sessions"]) == 3
            poll_until(lambda: client.get(f"/api/sessions/{held['sessions'][0]['id']}").json()["status"]
                       == "running", 60, "the first running")  # fmt: skip
            before = len(client.get("/api/sessions").json()["items"])
            over = client.post("/api/experiments", json={**long, "runs": 2})
            assert over.status_code == 422, over.text
            assert "ERLAB_MAX_QUEUED_SESSIONS" in over.json()["detail"][0]["msg"]
            assert len(client.get("/api/sessions").json()["items"]) == before  # nothing stored
            fills = client.post("/api/experiments", json={**long, "runs": 1}).json()  # the queue is full now
            unstarted = client.post("/api/experiments", json={**long, "runs": 1, "start": False}).json()
            start = client.post(f"/api/sessions/{unstarted['sessions'][0]['id']}/start")
            assert start.status_code == 503 and start.headers["retry-after"], start.text
            sweep = {"name": "s", "plant": "pendulum", "algorithm": "er-q-samples", "runs": 5,
                     "space": {"alpha": [0.1, 0.2]}}  # fmt: skip
            too_big = client.post("/api/sweeps", json=sweep)
            assert too_big.status_code == 422 and "ERLAB_MAX_SWEEP_SESSIONS" in too_big.text, too_big.text
            for s in held["sessions"] + fills["sessions"]:
                client.post(f"/api/sessions/{s['id']}/stop")
    finally:
        stop_server(srv)


def test_deletes_waiting_for_a_stopped_worker_hold_no_thread(lab_server: LabServer) -> None:
    """Issue 26, point 2: a DELETE after a stop held a request thread while the worker ran on (30 s, then
    409). A worker deep in a long stage (fitted Q-iteration, minutes of work) is ended by the lab within
    seconds of its stop; sixty DELETEs waiting for it meanwhile leave the thread pool free: a route that
    needs a thread answers while they all still wait, and one of them deletes the session."""
    with lab_server.client() as client:
        params = {"fqi_every": 1, "fqi_iterations": 1000, "fqi_plateau": 0.0, "trees": 500, "eval_every": 100}
        body = {"plant": "pendulum", "algorithm": "fqi-trees", "trajectories": 2, "params": params}
        sid = client.post("/api/sessions", json=body).json()["id"]
        other = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 1, timeout=60)
        assert client.post(f"/api/sessions/{sid}/stop").json()["status"] == "stopped"
        codes: list[int] = []
        sent = threading.Semaphore(0)

        def delete() -> None:
            with lab_server.client(event_hooks={"request": [lambda _: sent.release()]}) as c:
                codes.append(c.delete(f"/api/sessions/{sid}").status_code)

        deletes = [threading.Thread(target=delete) for _ in range(60)]  # more than anyio's 40 threads
        for t in deletes:
            t.start()
        for _ in deletes:
            assert sent.acquire(timeout=30)
        assert client.get(f"/api/sessions/{other['id']}").status_code == 200  # a sync route: a thread
        waiting = sum(t.is_alive() for t in deletes)
        for t in deletes:
            t.join(60)
        assert waiting == len(deletes), (
            f"the route waited for a thread a DELETE held ({waiting} still waited)"
        )
        assert codes.count(204) >= 1 and set(codes) <= {204, 404}, codes
        assert client.get(f"/api/sessions/{sid}").status_code == 404
        client.delete(f"/api/sessions/{other['id']}")


def test_racing_lifecycle_calls_and_deletes_never_answer_500(lab_server: LabServer) -> None:
    """Issue 26, point 3: start, stop, pause, resume and delete racing on the same sessions (a session
    deleted between a route's existence check and its action gave 18 × 500 in 2 200 calls): 404 or 409."""
    import random
    from concurrent.futures import ThreadPoolExecutor

    with lab_server.client() as client:
        body = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 1, "params": {"T": 20}}
        sids = [client.post("/api/sessions", json=body).json()["id"] for _ in range(12)]
    calls = [(sid, action) for sid in sids for action in ("start", "pause", "resume", "stop", "delete") * 8]
    random.Random(7).shuffle(calls)

    def call(item: tuple[int, str]) -> int:
        sid, action = item
        with lab_server.client() as c:
            if action == "delete":
                return c.delete(f"/api/sessions/{sid}").status_code
            return c.post(f"/api/sessions/{sid}/{action}").status_code

    with ThreadPoolExecutor(16) as pool:
        codes = list(pool.map(call, calls))
    assert 500 not in codes and set(codes) <= {200, 204, 404, 409}, sorted(set(codes))
    with lab_server.client() as client:
        assert client.get("/api/health").status_code == 200
        for sid in sids:  # clean up what survived
            client.post(f"/api/sessions/{sid}/stop")
            poll_until(
                lambda sid=sid: client.delete(f"/api/sessions/{sid}").status_code in (204, 404), 30, "deleted"
            )
