"""One call acts on a whole experiment, a whole sweep or a selection of runs: start, pause, resume, stop — each
session the status machine allows it for, the others listed with why; a stranger gets nothing."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.conftest import LabServer, start_server, stop_server
from tests.polling import poll_until


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("bulk"))
    yield srv
    stop_server(srv)


def statuses(client: httpx.Client, experiment: int) -> list[str]:
    return [s["status"] for s in client.get(f"/api/experiments/{experiment}").json()["sessions"]]


def test_an_experiment_is_started_paused_resumed_and_stopped_in_one_call_each(server: LabServer) -> None:
    with server.client() as client:
        body = {
            "name": "bulk",
            "plant": "pendulum",
            "algorithms": ["er-q-samples"],
            "runs": 4,
            "trajectories": 400,
        }
        exp = client.post("/api/experiments", json={**body, "start": False}).json()["id"]
        assert set(statuses(client, exp)) == {"created"}
        started = client.post(f"/api/experiments/{exp}/start").json()
        assert len(started["changed"]) == 4 and started["skipped"] == []
        poll_until(lambda: "running" in statuses(client, exp) or None, 60, "a run running")
        paused = client.post(f"/api/experiments/{exp}/pause").json()
        assert len(paused["changed"]) == 4  # the running ones and the queued ones alike
        poll_until(lambda: set(statuses(client, exp)) == {"paused"} or None, 60, "all paused")
        again = client.post(f"/api/experiments/{exp}/pause").json()
        assert again["changed"] == [] and all("paused" in s["reason"] for s in again["skipped"])
        assert len(client.post(f"/api/experiments/{exp}/resume").json()["changed"]) == 4
        stopped = client.post(f"/api/experiments/{exp}/stop").json()
        assert len(stopped["changed"]) == 4 and set(statuses(client, exp)) == {"stopped"}
        assert client.post(f"/api/experiments/{exp}/jump").status_code == 404  # no such action: no such route
        assert client.post("/api/experiments/999999/stop").status_code == 404
        assert client.get("/api/health").json()["status"] == "ok"


def test_a_whole_sweep_stops_in_one_call(server: LabServer) -> None:
    with server.client() as client:
        body: dict[str, Any] = {
            "name": "bulk sweep",
            "plant": "pendulum",
            "algorithm": "er-q-samples",
            "space": {"alpha": [0.1, 0.2, 0.3]},
            "runs": 2,
            "trajectories": 400,
        }
        created = client.post("/api/sweeps", json=body)
        assert created.status_code == 201, created.text
        sweep = created.json()["id"]
        stopped = client.post(f"/api/sweeps/{sweep}/stop").json()
        assert len(stopped["changed"]) == 6 and stopped["skipped"] == []
        points = client.get(f"/api/sweeps/{sweep}").json()["points"]
        for point in points:
            assert set(statuses(client, point["experiment"])) == {"stopped"}
        assert client.post(f"/api/sweeps/{sweep}/stop").json()["changed"] == []


def test_a_selection_is_acted_on_and_bad_selections_are_named(server: LabServer) -> None:
    with server.client() as client:
        payload = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 2}
        ids = [client.post("/api/sessions", json=payload).json()["id"] for _ in range(3)]
        answer = client.post("/api/session-actions", json={"ids": [*ids, 999999], "action": "stop"}).json()
        assert answer["changed"] == ids
        assert answer["skipped"] == [{"session": 999999, "reason": "session 999999 does not exist"}]
        for bad, text in (
            ({"ids": [ids[0], ids[0]], "action": "stop"}, "each session once"),
            ({"ids": [], "action": "stop"}, "ids"),
            ({"ids": ids, "action": "explode"}, "action"),
            ({"ids": list(range(10_001)), "action": "stop"}, "ids"),
        ):
            response = client.post("/api/session-actions", json=bad)
            assert response.status_code == 422 and text in response.text, response.text
    stranger = httpx.post(
        f"{server.url}/api/session-actions", json={"ids": ids, "action": "start"}, timeout=10
    )
    assert stranger.status_code == 401


def test_an_experiments_csv_of_one_algorithm_holds_all_its_runs(server: LabServer) -> None:
    with server.client() as client:
        body = {"name": "csv", "plant": "pendulum", "algorithms": ["er-q-samples", "q-lambda"], "runs": 2}
        exp = client.post("/api/experiments", json={**body, "trajectories": 2}).json()["id"]
        poll_until(lambda: set(statuses(client, exp)) == {"finished"} or None, 120, "all finished")
        rows = client.get(
            f"/api/experiments/{exp}/export", params={"algorithm": "q-lambda"}
        ).text.splitlines()
        header, data = rows[0].split(","), [r.split(",") for r in rows[1:]]
        assert {r[header.index("algorithm")] for r in data} == {"q-lambda"}
        assert len({r[header.index("session")] for r in data}) == 2  # every run, not the first
        answer = client.get(f"/api/experiments/{exp}/export", params={"algorithm": "dqn"})
        assert answer.status_code == 422 and "one of the experiment's" in answer.text


def test_a_stop_after_a_resume_that_waits_for_its_worker_is_final(server: LabServer) -> None:
    """Found by the suite's own timing: an experiment paused, resumed at once (its workers still finishing
    their learning stage: the resume waits for them) and stopped came back — two of its stopped sessions
    were queued again when their old workers ended, and ran their 400 trajectories to the end. A stop is
    final, whatever was asked before it."""
    with server.client() as client:
        body = {"name": "final", "plant": "pendulum", "algorithms": ["er-q-samples"], "runs": 2}
        exp = client.post("/api/experiments", json={**body, "trajectories": 400}).json()["id"]
        poll_until(lambda: set(statuses(client, exp)) == {"running"} or None, 60, "both running")
        client.post(f"/api/experiments/{exp}/pause")
        # the resume as soon as they say paused: their workers are still ending (they report, then exit)
        poll_until(lambda: set(statuses(client, exp)) == {"paused"} or None, 60, "both paused", 0.002)
        resumed = client.post(f"/api/experiments/{exp}/resume").json()
        pool = client.get("/api/health").json()["workers"]
        stopped = client.post(f"/api/experiments/{exp}/stop").json()
        assert len(resumed["changed"]) == 2 and len(stopped["changed"]) == 2, (resumed, stopped)
        assert pool["running"] or pool["queued"], "nothing ran when resumed: nothing was tested"
        ids = [s["id"] for s in client.get(f"/api/experiments/{exp}").json()["sessions"]]
        poll_until(
            lambda: not set(ids) & {*client.get("/api/health").json()["workers"]["running"]} or None,
            60,
            "their workers ended",
            0.1,
        )
        pool = client.get("/api/health").json()["workers"]
        assert not set(ids) & {*pool["queued"], *pool["running"]}, pool  # none queued again
        assert set(statuses(client, exp)) == {"stopped"}
        for sid in ids:
            kinds = [
                e["message"]
                for e in client.get(f"/api/sessions/{sid}/events").json()
                if e["kind"] == "status"
            ]
            assert kinds[-1] == "stopped", kinds
