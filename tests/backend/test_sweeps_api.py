"""Sweeps over the real API (uvicorn on loopback, workers in spawned processes): a grid becomes one
experiment per point, the points are ranked with 95% CIs from the stored curves, bad sweeps are refused
before anything is stored; and the new algorithms (fqi-trees, the replay orders) run end to end."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest

from tests.conftest import LabServer, start_server, stop_server
from tests.polling import poll_until, wait_status


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("sweeps"))
    yield srv
    stop_server(srv)


def wait_sweep(client: httpx.Client, sweep_id: int, **params: str) -> dict[str, Any]:
    def done() -> dict[str, Any] | None:
        body: dict[str, Any] = client.get(f"/api/sweeps/{sweep_id}", params=params).json()
        return body if body["finished"] == body["sessions"] else None

    return poll_until(done, 240, f"sweep {sweep_id} finished", 0.2)


def test_a_grid_sweep_runs_every_point_and_ranks_them(server: LabServer) -> None:
    with server.client() as client:
        response = client.post(
            "/api/sweeps",
            json={
                "name": "alpha and N",
                "plant": "pendulum",
                "algorithm": "er-sarsa-samples",
                "space": {"alpha": [0.05, 0.3], "N": [1, 4]},
                "runs": 2,
                "trajectories": 4,
                "params": {"eval_every": 2, "T": 100},
                "metric": "final",
            },
        )
        assert response.status_code == 201, response.text
        sweep = response.json()
        assert [p["params"] for p in sweep["points"]] == [
            {"alpha": 0.05, "N": 1},
            {"alpha": 0.05, "N": 4},
            {"alpha": 0.3, "N": 1},
            {"alpha": 0.3, "N": 4},
        ]
        assert sweep["sessions"] == 8
        done = wait_sweep(client, sweep["id"])
        # each point is an ordinary experiment, with the point's settings in every run's configuration
        first = client.get(f"/api/experiments/{done['points'][1]['experiment']}").json()
        assert len(first["sessions"]) == 2 and all(s["config"]["N"] == 4 for s in first["sessions"])
        assert {s["seed"] for s in first["sessions"]} == {0, 1}
        # the score is the mean of the runs' final returns, with the t-interval of that mean
        for point in done["points"]:
            finals = []
            experiment = client.get(
                f"/api/experiments/{point['experiment']}/curves", params={"per_run": True}
            )
            for run in experiment.json()["algorithms"]["er-sarsa-samples"]["per_run"]:
                finals.append(run["curve"][-1]["return"])
            score = point["score"]
            assert score["runs"] == 2 and score["value"] == pytest.approx(np.mean(finals))
            half = 12.706 * np.std(finals, ddof=1) / math.sqrt(2)
            assert score["ci_low"] == pytest.approx(np.mean(finals) - half)
        values = [done["points"][i]["score"]["value"] for i in done["ranking"]]
        assert values == sorted(values, reverse=True)  # best (highest return) first
        # ranked by another metric on request: the area under the curve per second
        auc = client.get(f"/api/sweeps/{sweep['id']}", params={"metric": "auc"}).json()
        assert auc["metric"] == "auc" and sorted(auc["ranking"]) == [0, 1, 2, 3]
        near = client.get(f"/api/sweeps/{sweep['id']}", params={"metric": "time_to_5"}).json()
        assert near["reference"] is not None and near["reference"] < 0
        assert client.get("/api/sweeps").json()[0]["id"] == sweep["id"]


def test_a_random_sweep_draws_reproducible_points_in_its_ranges(server: LabServer) -> None:
    body = {
        "name": "random",
        "plant": "pendulum",
        "algorithm": "er-q-samples",
        "method": "random",
        "samples": 3,
        "space": {
            "alpha": {"low": 0.01, "high": 0.5, "log": True},
            "N": {"low": 1, "high": 3, "integer": True},
        },
        "runs": 1,
        "trajectories": 2,
        "params": {"T": 50},
        "seed": 7,
    }
    with server.client() as client:
        first = client.post("/api/sweeps", json=body).json()
        again = client.post("/api/sweeps", json=body).json()
        assert [p["params"] for p in first["points"]] == [p["params"] for p in again["points"]]
        for point in first["points"]:
            assert 0.01 <= point["params"]["alpha"] <= 0.5 and point["params"]["N"] in (1, 2, 3)
        wait_sweep(client, first["id"])
        wait_sweep(client, again["id"])


@pytest.mark.parametrize(
    ("change", "where"),
    [
        ({"space": {"alpha": [0.1, 5.0]}}, "alpha"),  # 5 is outside (0, 1]
        ({"space": {"no_such": [1]}}, "no_such"),
        ({"space": {}}, "space"),
        ({"space": {"alpha": []}}, "alpha"),
        ({"method": "random", "space": {"alpha": {"low": 0.5, "high": 0.1}}}, "alpha"),
        ({"method": "random", "space": {"alpha": {"low": 0.0, "high": 0.1, "log": True}}}, "alpha"),
        ({"params": {"alpha": 0.2}}, "params"),  # swept and fixed at once
        ({"plant": "manipulator", "metric": "time_to_5"}, "metric"),  # no reference for the manipulator
        ({"space": {"alpha": [0.1 * i + 0.01 for i in range(10)], "N": list(range(1, 22))}}, "space"),
        ({"runs": 100, "space": {"alpha": [0.1, 0.2, 0.3, 0.4, 0.5], "N": [1, 2, 3, 4, 5]}}, "runs"),
    ],
)
def test_a_bad_sweep_is_refused_before_anything_is_stored(
    server: LabServer, change: dict[str, Any], where: str
) -> None:
    body = {
        "name": "bad",
        "plant": "pendulum",
        "algorithm": "er-q-samples",
        "space": {"alpha": [0.1]},
        "runs": 1,
        "trajectories": 1,
        **change,
    }
    with server.client() as client:
        before = len(client.get("/api/sessions", params={"limit": 1000}).json()["items"])
        response = client.post("/api/sweeps", json=body)
        assert response.status_code == 422, response.text
        assert where in str(response.json()["detail"])
        assert len(client.get("/api/sessions", params={"limit": 1000}).json()["items"]) == before
        assert client.get("/api/sweeps/999999").status_code == 404
        assert client.get("/api/sweeps/1", params={"metric": "nope"}).status_code == 422


def test_fqi_and_the_new_orders_run_through_the_api(server: LabServer) -> None:
    runs = [
        ("fqi-trees", {"trees": 3, "fqi_every": 3, "fqi_iterations": 2}),  # a refit at the end
        ("q-batch-end", {}),
        ("er-q-trajectories", {"order": "backward"}),
        ("er-sarsa-samples", {"order": "prioritized", "priority_sweep": True}),
        ("er-q-samples", {"circular_features": True}),
    ]
    with server.client() as client:
        ids = []
        for algorithm, params in runs:
            response = client.post(
                "/api/sessions",
                json={
                    "plant": "pendulum",
                    "algorithm": algorithm,
                    "trajectories": 3,
                    "params": {"T": 100, "eval_every": 3, **params},
                },
            )
            assert response.status_code == 201, response.text
            ids.append(response.json()["id"])
            assert client.post(f"/api/sessions/{ids[-1]}/start").status_code == 200
        for sid, (algorithm, params) in zip(ids, runs, strict=True):
            body = wait_status(client, sid, ("finished", "failed"), timeout=180)
            assert body["status"] == "finished", body["error"]
            assert all(body["config"][k] == v for k, v in params.items())
            # the policy views read θ as the algorithm's representation (for fqi-trees, the fit its
            # compute process grows the forests of again)
            policy = client.get(f"/api/sessions/{sid}/policy", params={"resolution": 12})
            assert policy.status_code == 200, (algorithm, policy.text)
            assert np.array(policy.json()["action_index"]).shape == (12, 12)
            rollout = client.get(f"/api/sessions/{sid}/rollout", params={"start": "-3.14,0", "seconds": 0.5})
            assert rollout.status_code == 200 and len(rollout.json()["states"]) == 101
        refused = client.post(
            "/api/sessions",
            json={"plant": "pendulum", "algorithm": "er-q-samples", "params": {"order": "backward"}},
        )
        assert refused.status_code == 422 and "er-q-trajectories" in refused.text
