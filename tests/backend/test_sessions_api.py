"""Sessions and experiments over the real API: uvicorn on a loopback port, workers in spawned processes."""

from __future__ import annotations

import io
import itertools
import json
import math
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from storage import Repository
from tests.conftest import LabServer, start_server, stop_server
from tests.polling import poll_until, wait_status, wait_trajectories

SHORT = {"trajectories": 6, "params": {"eval_every": 2}}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("api"))
    yield srv
    stop_server(srv)


def create(client: httpx.Client, **kwargs: Any) -> dict[str, Any]:
    payload = {"plant": "pendulum", "algorithm": "er-q-samples", **SHORT, **kwargs}
    response = client.post("/api/sessions", json=payload)
    assert response.status_code == 201, response.text
    body: dict[str, Any] = response.json()
    return body


def test_a_session_runs_to_completion_with_curve_policy_and_trajectories(server: LabServer) -> None:
    with server.client() as client:
        created = create(client, seed=3)
        assert (
            created["status"] == "created"
            and created["config"]["alpha"] == 0.1
            and created["config"]["T"] == 300
        )
        sid = created["id"]
        assert client.post(f"/api/sessions/{sid}/start").status_code == 200
        done = wait_status(client, sid, ("finished", "failed"))
        assert done["status"] == "finished", done
        assert done["progress"]["trajectories"] == 6 and done["progress"]["samples"] == 1800
        assert done["progress"]["interaction_seconds"] == pytest.approx(9.0)
        assert done["progress"]["updates"] == 10 * 300 * (1 + 2 + 3 + 4 + 5 + 6)  # N·l·T after each l
        assert done["progress"]["exploration"]["epsilon"] == pytest.approx(0.9886**6)
        curve = client.get(f"/api/sessions/{sid}/curve").json()
        assert [p["l"] for p in curve] == [0, 2, 4, 6]
        assert client.get(f"/api/sessions/{sid}/curve", params={"since": 2}).json() == curve[2:]
        policy = client.get(f"/api/sessions/{sid}/policy", params={"resolution": 20}).json()
        assert policy["l"] == 6 and len(policy["action"]) == 20 and len(policy["action"][0]) == 20
        assert {a for row in policy["action"] for a in row} <= {-3.0, 0.0, 3.0}
        assert len({a for row in policy["action"] for a in row}) > 1
        traj = client.get(f"/api/sessions/{sid}/trajectories/3").json()
        assert len(traj["states"]) == 301 and len(traj["actions"]) == 300 and len(traj["rewards"]) == 300
        listed = client.get(f"/api/sessions/{sid}/trajectories").json()
        assert [t["l"] for t in listed] == [1, 2, 3, 4, 5, 6] and {t["length"] for t in listed} == {300}
        assert [t["first_k"] for t in listed] == [0, 300, 600, 900, 1200, 1500]
        rollout = client.get(
            f"/api/sessions/{sid}/rollout", params={"start": "-3.14159,0", "seconds": 1}
        ).json()
        assert rollout["l"] == 6 and len(rollout["states"]) == 201 and len(rollout["actions"]) == 200
        assert rollout["states"][0] == pytest.approx([-3.14159, 0.0])
        discounted = sum(r * 0.98**k for k, r in enumerate(rollout["rewards"]))
        assert rollout["return"] == pytest.approx(discounted) and rollout["return"] < 0
        for bad in ("1,2,3", "a,b", "nan,0"):
            response = client.get(f"/api/sessions/{sid}/rollout", params={"start": bad})
            assert response.status_code == 422 and "start" in response.text, bad
        assert client.get("/api/sessions/999999/rollout", params={"start": "0,0"}).status_code == 404
        assert client.get("/api/sessions/999999/trajectories").status_code == 404
        samples = client.get(f"/api/sessions/{sid}/samples", params={"offset": 10, "limit": 5}).json()
        assert samples["total"] == 1800 and samples["samples"]["k"] == [10, 11, 12, 13, 14]
        csv = client.get(f"/api/sessions/{sid}/export", params={"format": "csv"}).text.splitlines()
        assert csv[0].startswith("k,l,tau,x0,x1") and len(csv) == 1801
        npz = client.get(f"/api/sessions/{sid}/export", params={"format": "npz"})
        assert npz.status_code == 200 and npz.headers["content-type"] == "application/zip"
        with np.load(io.BytesIO(npz.content)) as arrays:
            assert arrays["x"].shape == (1800, 2)
        conflict = client.post(f"/api/sessions/{sid}/start")
        assert conflict.status_code == 409 and "finished" in conflict.json()["detail"]


def test_pause_and_resume(server: LabServer) -> None:
    with server.client() as client:
        sid = create(client, trajectories=60, params={"eval_every": 5})["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 3, timeout=120)
        assert client.post(f"/api/sessions/{sid}/pause").status_code == 200
        paused = wait_status(client, sid, ("paused",))
        n = paused["progress"]["trajectories"]
        assert 3 <= n < 60
        time.sleep(0.5)
        assert (
            client.get(f"/api/sessions/{sid}").json()["progress"]["trajectories"] == n
        )  # nothing runs while paused
        assert client.post(f"/api/sessions/{sid}/resume").status_code == 200
        assert wait_status(client, sid, ("finished",))["progress"]["trajectories"] == 60
        curve = client.get(f"/api/sessions/{sid}/curve").json()
        assert [p["l"] for p in curve] == list(range(0, 61, 5))


def test_an_experiment_aggregates_runs(server: LabServer) -> None:
    with server.client() as client:
        response = client.post(
            "/api/experiments",
            json={
                "name": "two by three",
                "plant": "pendulum",
                "algorithms": ["er-q-samples", "er-sarsa-samples"],
                "runs": 3,
                "trajectories": 4,
                "params": {"eval_every": 2},
                "seed": 10,
            },
        )
        assert response.status_code == 201, response.text
        exp = response.json()
        assert len(exp["sessions"]) == 6
        assert sorted(s["seed"] for s in exp["sessions"] if s["algorithm"] == "er-q-samples") == [10, 11, 12]
        for s in exp["sessions"]:
            wait_status(client, s["id"], ("finished",), timeout=240)
        curves = client.get(f"/api/experiments/{exp['id']}/curves", params={"per_run": True}).json()
        for alg in ("er-q-samples", "er-sarsa-samples"):
            entry = curves["algorithms"][alg]
            runs = np.array([[p["return"] for p in r["curve"]] for r in entry["per_run"]])
            assert runs.shape == (3, 3) and entry["time"] == [0.0, 3.0, 6.0]
            np.testing.assert_allclose(entry["mean"], runs.mean(axis=0))
            np.testing.assert_allclose(entry["min"], runs.min(axis=0))
            np.testing.assert_allclose(entry["max"], runs.max(axis=0))
            half = 4.303 * runs.std(axis=0, ddof=1) / math.sqrt(3)  # t(0.975, 2 dof)
            np.testing.assert_allclose(entry["ci_high"], runs.mean(axis=0) + half)
            np.testing.assert_allclose(entry["ci_low"], runs.mean(axis=0) - half)


def test_four_sessions_on_a_smaller_pool_queue_visibly(server: LabServer) -> None:
    with server.client() as client:
        size = client.get("/api/health").json()["workers"]["size"]
        ids = [create(client, seed=s, trajectories=8)["id"] for s in range(size + 2)]
        statuses = [client.post(f"/api/sessions/{i}/start").json()["status"] for i in ids]
        assert set(statuses) == {"queued"}
        seen_queued_while_others_run = False
        deadline = time.monotonic() + 240
        while True:
            states = [client.get(f"/api/sessions/{i}").json()["status"] for i in ids]
            if "running" in states and "queued" in states:
                seen_queued_while_others_run = True
            assert states.count("running") <= size
            if all(s == "finished" for s in states):
                break
            assert time.monotonic() < deadline, states
            time.sleep(0.05)
        assert seen_queued_while_others_run


def test_the_stream_delivers_every_evaluation_once_and_in_order(server: LabServer) -> None:
    with server.client() as client:
        sid = create(client, trajectories=12, params={"eval_every": 1})["id"]
        url = f"{server.ws_url}/api/sessions/{sid}/stream"
        with connect(url, additional_headers={"Authorization": f"Bearer {server.token}"}) as ws:
            hello = json.loads(ws.recv(timeout=10))
            assert hello["type"] == "hello" and hello["status"] == "created"
            client.post(f"/api/sessions/{sid}/start")
            points, statuses, trajectories, epsilons = [], [], [], []
            while True:
                msg = json.loads(ws.recv(timeout=120))
                if msg["type"] == "evaluation":
                    points.append(msg["l"])
                elif msg["type"] == "trajectory":
                    trajectories.append(msg["l"])
                    epsilons.append(msg["exploration"]["epsilon"])
                elif msg["type"] == "status":
                    statuses.append(msg["status"])
                    if msg["status"] in ("finished", "failed"):
                        break
        assert points == list(range(0, 13))
        assert trajectories == list(range(1, 13))
        # the live ε of each trajectory (the dashboard shows it as it runs): decaying, one factor a trajectory
        assert epsilons[0] == 1.0 and all(
            b == pytest.approx(a * 0.9886) for a, b in itertools.pairwise(epsilons)
        )
        assert statuses[-1] == "finished" and "running" in statuses
        # a client that reconnects with what it has gets only the rest
        with connect(f"{url}?since=9&token={server.token}") as ws:
            assert json.loads(ws.recv(timeout=10))["type"] == "hello"
            assert [json.loads(ws.recv(timeout=10))["l"] for _ in range(3)] == [10, 11, 12]


def test_a_killed_worker_interrupts_its_session_which_resumes_bit_exact_once_by_itself_then_by_the_user(
    server: LabServer,
) -> None:
    """An OOM kill or a stray SIGKILL is a cause outside the session: it becomes interrupted with the
    reason and the lab resumes it once by itself, under a new run epoch; killed again, it waits for the
    user's resume. Either way it ends with the θ and curve of a run never interrupted, its event log tells
    what happened and its placement stays after it ended."""
    params = {"trajectories": 300, "params": {"eval_every": 50}}
    with server.client() as client:
        sid = create(client, seed=21, **params)["id"]
        reference = create(client, seed=21, **params)["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 5, timeout=120)
        first_pid = worker_pid(client, sid)
        first_epoch = client.get(f"/api/sessions/{sid}").json()["epoch"]
        os.kill(first_pid, signal.SIGKILL)
        # resumed by the lab: a new worker (a new pid) under a later epoch (awaited together: CI once read
        # the new epoch and status beside the old pid, not reproduced since; a stale pid for good still fails)
        resumed = poll_until(
            lambda: (
                (b := client.get(f"/api/sessions/{sid}").json())["epoch"] > first_epoch
                and b["status"] == "running"
                and b["placement"]["pid"] != first_pid
                and b
            ),
            60,
            "the lab's own resume",
        )
        wait_trajectories(client, sid, resumed["progress"]["trajectories"] + 2, timeout=120)
        os.kill(worker_pid(client, sid), signal.SIGKILL)
        interrupted = wait_status(client, sid, ("interrupted",), timeout=30)
        assert interrupted["error"] == "worker process ended with signal 9"
        assert interrupted["actions"] == ["resume", "stop", "delete"]
        assert client.post(f"/api/sessions/{sid}/resume").status_code == 200
        client.post(f"/api/sessions/{reference}/start")
        done = wait_status(client, sid, ("finished", "failed"), timeout=240)
        assert done["status"] == "finished" and done["epoch"] > resumed["epoch"]
        wait_status(client, reference, ("finished",), timeout=240)
        assert done["placement"]["executor"] == "local" and done["placement"]["pid"] > 0  # kept after the end
        curve = client.get(f"/api/sessions/{sid}/curve").json()
        assert curve == client.get(f"/api/sessions/{reference}/curve").json()
        events = client.get(f"/api/sessions/{sid}/events").json()
        said = [(e["kind"], e["message"]) for e in events]
        assert said.count(("status", "interrupted: worker process ended with signal 9")) == 2
        assert ("resume", "resumed by the lab after its worker died") in said
        begun = [e["data"]["epoch"] for e in events if e["kind"] == "epoch" and "begins" in e["message"]]
        assert len(begun) == 3 and begun == sorted(set(begun)) and begun[-1] == done["epoch"]
        assert sum(1 for e in events if e["kind"] == "placement") == 3
        later = client.get(f"/api/sessions/{sid}/events", params={"since": events[-2]["id"]}).json()
        assert later == events[-1:]
        assert client.get(f"/api/sessions/{sid}/events", params={"since": -1}).status_code == 422
        assert client.get("/api/sessions/999999/events").status_code == 404
    with Repository(server.data_dir / "erlab.db") as repo:
        a, b = repo.latest_snapshot(sid), repo.latest_snapshot(reference)
        assert a is not None and b is not None and a.l == b.l == 300
        np.testing.assert_array_equal(a.theta, b.theta)
        assert repo.load_samples(sid)["k"].tolist() == list(range(300 * 300))  # one run's record, no gap


def test_a_stop_ends_the_worker_even_in_the_middle_of_a_long_learning_stage(server: LabServer) -> None:
    """A stop is checked between steps; a worker deep in a stage (here fitted Q-iteration: 1 000 forests
    of 500 trees after the first trajectory, minutes of work) is terminated by the lab 5 s after the stop,
    and its session's log says so. The session is stopped from the first answer on."""
    with server.client() as client:
        params = {"fqi_every": 1, "fqi_iterations": 1000, "fqi_plateau": 0.0, "trees": 500, "eval_every": 100}
        sid = create(client, algorithm="fqi-trees", trajectories=2, params=params)["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 1, timeout=60)
        pid = worker_pid(client, sid)
        answer = client.post(f"/api/sessions/{sid}/stop")
        assert answer.status_code == 200 and answer.json()["status"] == "stopped"
        # the bound of issue 26: any stop ends the worker within 10 s
        poll_until(
            lambda: str(sid) not in client.get("/api/health").json()["workers"]["pids"], 10, "worker ended"
        )
        assert not Path(f"/proc/{pid}").exists()  # reaped: gone, not a zombie
        said = [e["message"] for e in client.get(f"/api/sessions/{sid}/events").json()]
        assert "worker terminated by the lab: it was asked to stop and had not ended" in said, said
        final = client.get(f"/api/sessions/{sid}").json()
        assert final["status"] == "stopped" and final["progress"]["trajectories"] == 1


def worker_pid(client: httpx.Client, session_id: int) -> int:
    """The worker's process id, as the health route reports it."""
    pids = client.get("/api/health").json()["workers"]["pids"]
    return int(pids[str(session_id)])


@pytest.mark.parametrize(
    ("payload", "status", "where", "text"),
    [
        (
            {"plant": "cartpole", "algorithm": "er-q-samples"},
            422,
            ["body", "plant"],
            "unknown plant 'cartpole'",
        ),
        ({"plant": "pendulum", "algorithm": "ppo"}, 422, ["body", "algorithm"], "unknown algorithm 'ppo'"),
        (
            {"plant": "pendulum", "algorithm": "er-q-samples", "params": {"alpha": 5}},
            422,
            ["body", "params", "alpha"],
            "alpha = 5",
        ),
        (
            {"plant": "pendulum", "algorithm": "er-q-samples", "params": {"N": 0}},
            422,
            ["body", "params", "N"],
            "N = 0",
        ),
        (
            {"plant": "pendulum", "algorithm": "sarsa-lambda", "params": {"lam": 1}},
            422,
            ["body", "params", "lam"],
            "lam = 1",
        ),
        (
            {"plant": "pendulum", "algorithm": "er-q-samples", "seed": "zero"},
            422,
            ["body", "seed"],
            "integer",
        ),
        (
            {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 0},
            422,
            ["body", "trajectories"],
            "greater than or equal to 1",
        ),
        ({"plant": "pendulum"}, 422, ["body", "algorithm"], "required"),
    ],
)
def test_bad_session_requests(
    server: LabServer, payload: dict[str, Any], status: int, where: list[str], text: str
) -> None:
    with server.client() as client:
        response = client.post("/api/sessions", json=payload)
    assert response.status_code == status, response.text
    detail = response.json()["detail"]
    assert any(d["loc"] == where and text in d["msg"] for d in detail), detail


def test_bad_requests_of_other_kinds(server: LabServer) -> None:
    with server.client() as client:
        assert client.get("/api/sessions", params={"offset": -1}).status_code == 422
        assert client.get("/api/sessions", params={"limit": 0}).status_code == 422
        assert client.get("/api/sessions/999999").status_code == 404
        assert client.post("/api/sessions/999999/start").status_code == 404
        assert client.get("/api/experiments/999999").status_code == 404
        base = {"name": "x", "plant": "pendulum", "algorithms": ["er-q-samples"], "runs": 2}
        count = len(client.get("/api/sessions", params={"limit": 1000}).json()["items"])
        for source, text in (
            ({"rig": []}, "non-empty list"),
            ({"rig": ["a", "a"]}, "different rig ids"),
            ({"rig": ["nowhere"]}, "not online"),
            ({"rigs": "x"}, "source"),
        ):
            response = client.post("/api/experiments", json={**base, "source": source})
            assert response.status_code == 422 and text in response.text, (source, response.text)
        assert len(client.get("/api/sessions", params={"limit": 1000}).json()["items"]) == count  # none made
        huge = client.post(
            "/api/sessions",
            content=b"{" + b" " * 2_000_000 + b"}",
            headers={"Content-Type": "application/json"},
        )
        assert huge.status_code == 413
        assert (
            client.post(
                "/api/sessions", content=b"{not json", headers={"Content-Type": "application/json"}
            ).status_code
            == 422
        )
    assert httpx.get(f"{server.url}/api/sessions").status_code == 401
    assert (
        httpx.get(f"{server.url}/api/sessions", headers={"Authorization": "Bearer wrong"}).status_code == 401
    )
    with connect(f"{server.ws_url}/api/sessions/1/stream") as ws, pytest.raises(ConnectionClosed) as closed:
        ws.recv(timeout=5)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4401
    with (
        connect(f"{server.ws_url}/api/sessions/999999/stream?token={server.token}") as ws,
        pytest.raises(ConnectionClosed) as closed,
    ):
        ws.recv(timeout=5)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4404


def test_algorithms_describe_their_hyperparameters(server: LabServer) -> None:
    with server.client() as client:
        algorithms = client.get("/api/algorithms").json()
    names = [a["name"] for a in algorithms]
    assert names[:2] == ["er-q-samples", "er-q-trajectories"] and "lspi-online" in names
    er = algorithms[0]["hyperparameters"]
    alpha = {h["name"]: h for h in er["manipulator"]}["alpha"]
    assert alpha["default"] == 0.3 and alpha["range"] == [0.0, 1.0] and "Learning rate" in alpha["doc"]


def test_the_stream_carries_a_throttled_state_feed_and_goalkeeper_camera(server: LabServer) -> None:
    import base64

    with server.client() as client:
        sid = create(
            client,
            plant="goalkeeper",
            algorithm="er-sarsa-samples",
            trajectories=30,
            params={"eval_every": 10},
        )["id"]
        with connect(f"{server.ws_url}/api/sessions/{sid}/stream?token={server.token}") as ws:
            json.loads(ws.recv(timeout=10))
            client.post(f"/api/sessions/{sid}/start")
            states = []
            while True:
                msg = json.loads(ws.recv(timeout=120))
                if msg["type"] == "state":
                    states.append(msg)
                if msg["type"] == "status" and msg["status"] in ("finished", "failed"):
                    assert msg["status"] == "finished"
                    break
    assert len(states) >= 2
    gaps = np.diff([s["t"] for s in states])
    assert gaps.min() >= 1 / 30 - 0.005  # ≤ 30 Hz
    jpeg = base64.b64decode(states[-1]["frame_jpeg"])
    assert jpeg[:2] == b"\xff\xd8"  # a JPEG frame from the goalkeeper's camera
    assert len(states[-1]["x"]) == 2


def test_the_session_list_pages_newest_first_with_its_total(server: LabServer) -> None:
    """Issue 29: a table that asked for 500 oldest-first never showed run 501 on. A page now says how many
    match and can start from the newest."""
    with server.client() as client:
        made = [create(client, seed=700 + i, plant="manipulator")["id"] for i in range(5)]
        mine = {"plant": "manipulator", "limit": 2}
        first = client.get("/api/sessions", params={**mine, "order": "newest"}).json()
        total = first["total"]
        assert total >= 5 and first["order"] == "newest"
        assert [s["id"] for s in first["items"]] == sorted(made, reverse=True)[:2]
        last = client.get("/api/sessions", params={**mine, "order": "newest", "offset": total - 1}).json()
        oldest = client.get("/api/sessions", params={**mine, "order": "oldest"}).json()
        assert [s["id"] for s in last["items"]] == [oldest["items"][0]["id"]] and last["total"] == total
        assert client.get("/api/sessions", params={**mine, "order": "sideways"}).status_code == 422
        for sid in made:
            assert client.delete(f"/api/sessions/{sid}").status_code == 204
        assert client.get("/api/sessions", params=mine).json()["total"] == total - 5


def test_a_view_takes_only_the_samples_and_columns_it_draws(server: LabServer) -> None:
    """The visited-states dots ask for every k-th state's x, not every sample with every column."""
    with server.client() as client:
        sid = create(client, trajectories=2)["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_status(client, sid, ("finished",))
        full = client.get(f"/api/sessions/{sid}/samples", params={"limit": 600})
        thin = client.get(f"/api/sessions/{sid}/samples", params={"limit": 6, "every": 100, "fields": "x"})
        assert thin.status_code == 200 and thin.json()["total"] == 600 and thin.json()["every"] == 100
        assert set(thin.json()["samples"]) == {"x"}
        assert thin.json()["samples"]["x"] == full.json()["samples"]["x"][::100]
        assert len(thin.content) * 100 < len(full.content)  # 1/100 of the states, one column of eight
        for params, text in (
            ({"fields": "x,password"}, "fields"),
            ({"fields": ","}, "fields"),
            ({"limit": 100_000, "every": 1000}, "limit × every"),
            ({"every": 0}, "every"),
        ):
            answer = client.get(f"/api/sessions/{sid}/samples", params=params)
            assert answer.status_code == 422 and text in answer.text, answer.text
