"""The deep-RL baselines through the lab like any algorithm: a real server runs stable-baselines3's DQN and
SAC in its workers, stores every sample, evaluates from X0, serves the policy map and a rollout, pauses and
resumes them; and the algorithm list says whether they are installed."""

from __future__ import annotations

import os
import platform
import subprocess
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.conftest import REPO, LabServer, start_server, stop_server
from tests.polling import wait_status, wait_trajectories

SHORT = {"T": 100, "eval_every": 2, "learning_starts": 50, "net_arch": [16, 16]}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("baselines"))
    yield srv
    stop_server(srv)


def run(client: httpx.Client, algorithm: str, trajectories: int, **params: Any) -> int:
    payload = {"plant": "pendulum", "algorithm": algorithm, "trajectories": trajectories}
    created = client.post("/api/sessions", json={**payload, "params": {**SHORT, **params}})
    assert created.status_code == 201, created.text
    sid = int(created.json()["id"])
    assert client.post(f"/api/sessions/{sid}/start").status_code == 200
    return sid


def test_dqn_and_sac_run_store_and_answer_like_any_algorithm(server: LabServer) -> None:
    with server.client() as client:
        listed = {a["name"]: a for a in client.get("/api/algorithms").json()}
        assert listed["dqn"]["installed"] and listed["sac"]["installed"] and listed["dqn"]["install"] is None
        assert listed["sac"]["hyperparameters"]["pendulum"][0]["name"] == "T"
        ids = {alg: run(client, alg, 4) for alg in ("dqn", "sac")}
        for alg, sid in ids.items():
            done = wait_status(client, sid, ("finished", "failed", "interrupted"), timeout=180)
            assert done["status"] == "finished", done
            assert done["progress"]["samples"] == 400 and done["progress"]["updates"] > 0
            curve = client.get(f"/api/sessions/{sid}/curve").json()
            assert [p["l"] for p in curve] == [0, 2, 4] and all(p["return"] < 0 for p in curve)
            samples = client.get(f"/api/sessions/{sid}/samples", params={"limit": 400}).json()["samples"]
            u = [row[0] for row in samples["u"]]
            policy = client.get(f"/api/sessions/{sid}/policy", params={"resolution": 12}).json()
            shown = {a for row in policy["action"] for a in row}
            rollout = client.get(f"/api/sessions/{sid}/rollout", params={"start": "-3.14,0", "seconds": 1})
            assert rollout.status_code == 200 and len(rollout.json()["actions"]) == 200
            if alg == "dqn":
                assert set(u) <= {-3.0, 0.0, 3.0} and shown <= {-3.0, 0.0, 3.0}
                assert done["progress"]["exploration"]["epsilon"] == pytest.approx(0.05)
            else:  # SAC acts on the continuous range [−3, 3] V, and its map shows its actor's values
                assert all(-3.0 <= v <= 3.0 for v in u) and len(set(u)) > 100
                assert len(shown) > 3 and all(-3.0 <= a <= 3.0 for a in shown)


def test_a_paused_dqn_session_resumes_where_it_stopped(server: LabServer) -> None:
    with server.client() as client:
        sid = run(client, "dqn", 16)
        wait_trajectories(client, sid, 2, timeout=120)
        assert client.post(f"/api/sessions/{sid}/pause").status_code == 200
        paused = wait_status(client, sid, ("paused",))["progress"]["trajectories"]
        assert client.post(f"/api/sessions/{sid}/resume").status_code == 200
        done = wait_status(client, sid, ("finished",), timeout=180)
        assert paused < 16 and done["progress"]["trajectories"] == 16 and done["progress"]["samples"] == 1600


@pytest.mark.parametrize(
    ("params", "text"),
    [
        ({"net_arch": [0]}, "each width is an integer in 1"),
        ({"net_arch": "64"}, "net_arch"),
        ({"learning_rate": float("inf")}, "learning_rate"),
        ({"alpha": 0.1}, "unknown hyperparameter 'alpha'"),  # the paper's step is not DQN's
        ({"train_at": "sometimes"}, "train_at"),
    ],
)
def test_bad_settings_of_a_baseline_are_named(server: LabServer, params: dict[str, Any], text: str) -> None:
    with server.client() as client:
        body = {"plant": "pendulum", "algorithm": "dqn", "params": params}
        content = (
            httpx.Request("POST", "/", json=body).content if params.get("learning_rate") is None else None
        )
        if content is None:  # JSON has no infinity: send the literal a careless client would
            content = b'{"plant": "pendulum", "algorithm": "dqn", "params": {"learning_rate": 1e999}}'
        answer = client.post("/api/sessions", content=content, headers={"content-type": "application/json"})
        assert answer.status_code == 422 and text in answer.text, answer.text


def test_every_session_keeps_the_machine_the_code_and_the_kernels_it_ran_on(server: LabServer) -> None:
    """Provenance: where (executor, host, process), on what (CPU, cores, OS, Python), which code (the lab's
    version, the git commit of this checkout) and which kernels its learning ran — kept after the end."""
    commit = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--short=12", "HEAD"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    with server.client() as client:
        kernels = {}
        for algorithm, params in (("er-q-samples", {"T": 50}), ("q-lambda", {"T": 50}), ("dqn", SHORT)):
            payload = {"plant": "pendulum", "algorithm": algorithm, "trajectories": 2, "params": params}
            sid = client.post("/api/sessions", json=payload).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            done = wait_status(client, sid, ("finished",), timeout=120)
            where = done["placement"]
            assert where["executor"] == "local" and where["pid"] > 0 and where["cores"] == os.cpu_count()
            assert (
                where["cpu"]
                and where["os"].startswith("Linux")
                and where["python"] == platform.python_version()
            )
            assert where["commit"].split("+")[0] == commit and where["lab_version"]
            kernels[algorithm] = where["backend"]
            logged = [
                e for e in client.get(f"/api/sessions/{sid}/events").json() if e["kind"] == "provenance"
            ]
            assert [e["data"]["backend"] for e in logged] == [where["backend"]]
    assert kernels["er-q-samples"].startswith("C replay kernel")  # cc is on this machine
    assert kernels["q-lambda"].startswith("numba") and kernels["dqn"].startswith("torch")
