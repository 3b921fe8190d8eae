"""Bring your own plant, through a real lab (uvicorn on loopback, spawned workers, its SQLite file):
Gymnasium's Pendulum-v1 by the documented plant file alone, a plug-in package's plant by its entry point,
a plug-in that fails to import, a plant that keeps producing NaN, and a plant that changed or is gone."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import LabServer, start_server, stop_server
from tests.plugin_support import doc_blocks, install_bad_envs, install_documented_plugin
from tests.polling import wait_status

REPO = Path(__file__).resolve().parents[2]
PENDULUM = {
    "plant": "gym-pendulum",
    "algorithm": "er-q-samples",
    "trajectories": 40,
    "params": {"eval_every": 10},
}


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return install_bad_envs(install_documented_plugin(tmp_path_factory.mktemp("site")))


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, site: Path) -> Iterator[LabServer]:
    srv = start_server(
        tmp_path_factory.mktemp("plugins"),
        extra_env={"PYTHONPATH": str(site), "ERLAB_PLUGINS": "bad_envs,erlab_no_such_plugin"},
    )
    yield srv
    stop_server(srv)


def erlab(server: LabServer, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "backend.cli", *args],
        cwd=REPO,
        env={**os.environ, "ERLAB_DATA_DIR": str(server.data_dir)},
        capture_output=True,
        text=True,
        timeout=120,
    )


def plant_file(tmp_path: Path, text: str | None = None) -> Path:
    path = tmp_path / "gym-pendulum.toml"
    path.write_text(text if text is not None else doc_blocks("toml")[0], encoding="utf-8")
    return path


def random_policy_return(spec: Any, factory: Any) -> float:
    """A uniformly random policy's mean discounted return from the plant's evaluation starts, over the
    horizon the lab's evaluations use."""
    from learners.evaluation import horizon

    env, rng = factory(), np.random.default_rng(0)
    steps = max(horizon(spec.gamma), spec.trial_steps)
    returns = []
    for x0 in spec.x0_eval:
        env.reset(seed=0, options={"state": x0})
        total, discount = 0.0, 1.0
        for _ in range(steps):
            _, r, _, _, _ = env.step(spec.actions[rng.integers(spec.n_actions)])
            total += discount * r
            discount *= spec.gamma
        returns.append(total)
    return float(np.mean(returns))


def test_gymnasiums_pendulum_by_the_documented_plant_file_learns_through_the_api(
    server: LabServer, tmp_path: Path
) -> None:
    """Added while the lab runs (no restart), listed with its origin and fingerprint, learned by er-q-samples
    through the REST API far above a random policy, and bit-identical to the same session in-process."""
    added = erlab(server, "plants", "add", str(plant_file(tmp_path)))
    assert added.returncode == 0, added.stderr
    with server.client() as client:
        listed = {p["name"]: p for p in client.get("/api/plants").json()}
        plant = listed["gym-pendulum"]
        assert plant["origin"]["kind"] == "plant file" and plant["origin"]["version"]
        assert len(plant["fingerprint"]) == 64 and plant["reward_source"] == "env"
        created = client.post("/api/sessions", json=PENDULUM)
        assert created.status_code == 201, created.text
        sid = created.json()["id"]
        assert created.json()["plant_fingerprint"] == plant["fingerprint"]
        assert created.json()["plant_origin"]["kind"] == "plant file"
        assert client.post(f"/api/sessions/{sid}/start").status_code == 200
        done = wait_status(client, sid, ("finished", "failed"), timeout=300)
        assert done["status"] == "finished", done["error"]
        curve = client.get(f"/api/sessions/{sid}/curve").json()
        trajectory = client.get(f"/api/sessions/{sid}/trajectories/40")
        assert trajectory.status_code == 200
        assert client.get(f"/api/sessions/{sid}/policy?dims=0,2").status_code == 200
    import plants
    from learners import LearningSession, resolve, simulated
    from plants._plant_file import register_definition
    from plants.registry import PlantRegistry
    from storage import Repository

    entry = register_definition(json.loads(json.dumps(_table())), registry=PlantRegistry(load=False))
    assert entry.fingerprint == plant["fingerprint"]  # the same plant here as in the lab
    learned, random = curve[-1]["return"], random_policy_return(entry.spec, entry.factory)
    # measured: −333 at the start, −100 after 40 trajectories; a random policy −301 on the same seeds
    assert learned > 0.5 * random, (learned, random)
    if "gym-pendulum" not in plants.names():
        register_definition(_table())
    cfg = resolve("er-q-samples", "gym-pendulum", {"trajectories": 40, "eval_every": 10})
    local = LearningSession(simulated("gym-pendulum"), "er-q-samples", cfg, seed=0)
    while not local.done:
        local.step()
    with Repository(server.data_dir / "erlab.db") as repo:
        snapshot = repo.latest_snapshot(sid)
    assert snapshot is not None and snapshot.l == 40
    assert np.array_equal(snapshot.theta, local.theta)  # bit-identical
    assert [p["return"] for p in curve] == [p["return"] for p in local.curve]


def no_constant(constant: str) -> None:
    raise AssertionError(f"{constant} in a JSON answer")


def _table() -> dict[str, Any]:
    import tomllib

    return tomllib.loads(doc_blocks("toml")[0])


def test_a_changed_plant_is_refused_and_a_gone_plant_stays_readable(
    server: LabServer, tmp_path: Path
) -> None:
    with server.client() as client:
        if "gym-pendulum" not in {p["name"] for p in client.get("/api/plants").json()}:
            assert erlab(server, "plants", "add", str(plant_file(tmp_path))).returncode == 0
        short = {**PENDULUM, "trajectories": 2, "params": {"eval_every": 1, "T": 20}}
        ran = client.post("/api/sessions", json=short).json()
        assert client.post(f"/api/sessions/{ran['id']}/start").status_code == 200
        assert wait_status(client, ran["id"], ("finished", "failed"))["status"] == "finished"
        waiting = client.post("/api/sessions", json=short).json()
        before = waiting["plant_fingerprint"]
        changed = doc_blocks("toml")[0].replace("gamma = 0.98", "gamma = 0.97")
        assert erlab(server, "plants", "add", str(plant_file(tmp_path, changed))).returncode == 0
        refused = client.post(f"/api/sessions/{waiting['id']}/start")
        assert refused.status_code == 409
        after = {p["name"]: p for p in client.get("/api/plants").json()}["gym-pendulum"]["fingerprint"]
        assert before[:12] in refused.json()["detail"] and after[:12] in refused.json()["detail"]
        (server.data_dir / "plants" / "gym-pendulum.toml").unlink()  # the plug-in is gone
        assert "gym-pendulum" not in {p["name"] for p in client.get("/api/plants").json()}
        gone = client.get(f"/api/sessions/{ran['id']}")
        assert gone.status_code == 200 and gone.json()["progress"]["interaction_seconds"] > 0
        assert client.get(f"/api/sessions/{ran['id']}/curve").status_code == 200
        assert client.get(f"/api/sessions/{ran['id']}/trajectories/1").status_code == 200
        assert client.get(f"/api/sessions/{ran['id']}/export?format=csv").status_code == 200
        for path in (f"/api/sessions/{ran['id']}/policy", f"/api/sessions/{ran['id']}/rollout?start=1,0,0"):
            answer = client.get(path)
            assert answer.status_code == 409 and "not registered" in answer.json()["detail"], answer.text
        started = client.post(f"/api/sessions/{waiting['id']}/start")
        assert started.status_code == 409 and "not registered" in started.json()["detail"]


def test_a_plug_in_that_fails_to_import_is_listed_and_the_lab_works(server: LabServer) -> None:
    with server.client() as client:
        health = client.get("/api/health").json()
        assert health["status"] == "degraded"
        assert any("erlab_no_such_plugin" in p for p in health["problems"])
        (failure,) = client.get("/api/plant-failures").json()
        assert "erlab_no_such_plugin" in failure["source"] and "ModuleNotFoundError" in failure["error"]
        assert (
            client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).status_code
            == 201
        )
        unknown = client.post("/api/sessions", json={"plant": "Pendulum-v9", "algorithm": "er-q-samples"})
        assert unknown.status_code == 422 and "unknown plant" in unknown.text


def test_a_plant_that_keeps_producing_nan_fails_its_session_alone(server: LabServer) -> None:
    """Each trial of nan-point turns NaN at step 5: those trials are faults (stored, not learned from);
    the third in a row fails the session naming the plant, the trajectory and the step; nothing
    non-finite reaches a JSON answer; a session beside it finishes."""
    with server.client() as client:
        bad = client.post(
            "/api/sessions", json={"plant": "nan-point", "algorithm": "er-q-samples", "trajectories": 10}
        )
        assert bad.status_code == 201, bad.text
        good = client.post(
            "/api/sessions",
            json={
                "plant": "cart",
                "algorithm": "er-q-samples",
                "trajectories": 3,
                "params": {"T": 40, "eval_every": 1},
            },
        )
        assert good.status_code == 201, good.text
        assert good.json()["plant_origin"] == {"kind": "plugin", "name": "my-plant", "version": "0.1.0"}
        for sid in (bad.json()["id"], good.json()["id"]):
            assert client.post(f"/api/sessions/{sid}/start").status_code == 200
        failed = wait_status(client, bad.json()["id"], ("finished", "failed"))
        assert failed["status"] == "failed"
        assert "plant nan-point: trajectory 3" in failed["error"] and "step 5" in failed["error"], failed[
            "error"
        ]
        trajectories = client.get(f"/api/sessions/{bad.json()['id']}/trajectories").json()
        assert [t["l"] for t in trajectories] == [1, 2, 3] and all(t["fault"] for t in trajectories)
        for path in ("curve", "trajectories/1", "samples"):
            answer = client.get(f"/api/sessions/{bad.json()['id']}/{path}")
            assert answer.status_code == 200
            json.loads(answer.text, parse_constant=no_constant)  # no NaN or Infinity in any answer
        finished = wait_status(client, good.json()["id"], ("finished", "failed"))
        assert finished["status"] == "finished", finished["error"]
        assert client.get(f"/api/sessions/{good.json()['id']}/policy").status_code == 200
        assert math.isfinite(client.get(f"/api/sessions/{good.json()['id']}/curve").json()[-1]["return"])


def test_a_plug_in_learner_on_a_plug_in_plant_runs_and_its_own_scalars_are_series(server: LabServer) -> None:
    """The documented package's td-zero on its cart, both found by entry points in the lab and its worker:
    listed with its origin, run to its end through the API, its TD error stored per trajectory (GET
    …/metrics, and exported) beside the return."""
    with server.client() as client:
        algorithms = {a["name"]: a for a in client.get("/api/algorithms").json()}
        assert algorithms["td-zero"]["origin"] == {"kind": "plugin", "name": "my-plant", "version": "0.1.0"}
        assert "cart" in algorithms["td-zero"]["hyperparameters"]
        body = {
            "plant": "cart",
            "algorithm": "td-zero",
            "trajectories": 6,
            "params": {"T": 60, "eval_every": 2},
        }
        sid = client.post("/api/sessions", json=body).json()["id"]
        assert client.post(f"/api/sessions/{sid}/start").status_code == 200
        done = wait_status(client, sid, ("finished", "failed"))
        assert done["status"] == "finished", done["error"]
        metrics = client.get(f"/api/sessions/{sid}/metrics").json()
        assert {"td_error", "td_error_max", "updates", "epsilon", "replay_size"} <= set(metrics["names"])
        td = metrics["series"]["td_error"]
        assert td["l"] == [1, 2, 3, 4, 5, 6] and all(v > 0 for v in td["value"])
        assert td["interaction_time"] == [pytest.approx(l * 60 * 0.05) for l in td["l"]]
        assert metrics["series"]["updates"]["value"] == [60.0] * 6
        exported = client.get(f"/api/sessions/{sid}/export?format=csv&what=metrics")
        assert exported.status_code == 200 and exported.text.splitlines()[0] == "name,l,k,value"
        assert sum(line.startswith("td_error,") for line in exported.text.splitlines()) == 6
        assert client.get(f"/api/sessions/{sid}/policy").status_code == 200
        assert client.get(f"/api/sessions/{sid}/trajectories/6").status_code == 200


def test_a_plug_in_learner_that_raises_fails_its_session_with_its_exception_and_the_pool_runs_on(
    server: LabServer,
) -> None:
    with server.client() as client:
        algorithms = {a["name"]: a for a in client.get("/api/algorithms").json()}
        assert algorithms["fails-at-two"]["origin"]["name"] == "bad_envs"  # ERLAB_PLUGINS' register_learners
        body = {"plant": "pendulum", "algorithm": "fails-at-two", "trajectories": 5, "params": {"T": 30}}
        sid = client.post("/api/sessions", json=body).json()["id"]
        assert client.post(f"/api/sessions/{sid}/start").status_code == 200
        failed = wait_status(client, sid, ("finished", "failed", "interrupted"))
        assert failed["status"] == "failed", failed  # not 'interrupted': a resume would raise again
        assert "learner fails-at-two (bad_envs): end_trajectory raised ZeroDivisionError" in failed["error"]
        assert "the plug-in divided by zero" in failed["error"]
        after = client.post(
            "/api/sessions",
            json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 2, "params": {"T": 30}},
        )
        assert client.post(f"/api/sessions/{after.json()['id']}/start").status_code == 200
        assert wait_status(client, after.json()["id"], ("finished", "failed"))["status"] == "finished"
        problems = client.get("/api/health").json()["problems"]
        assert all("erlab_no_such_plugin" in p for p in problems), (
            problems
        )  # the pool: nothing wrong of its own


@pytest.mark.long  # ~35 s of real time: two evaluations of 2 starts × 135 samples at 50 ms
def test_a_rig_of_a_plug_in_plant_runs_a_real_time_session(server: LabServer, site: Path) -> None:
    """The emulated rig serves the documented plug-in's cart (found by its entry point in the rig's own
    process); the lab checks its info against its own registered spec and runs a real-time session on it,
    storing the rig's word on what it applied."""
    from backend.rigs.emulated import serve_command
    from tests.backend.rig_support import end, wait_online

    rig = subprocess.Popen(
        serve_command(
            "cart",
            "cartrig1",
            f"tcp/127.0.0.1:{server.zenoh_port}",
            "--credentials",
            str(server.login("cartrig1")),
        ),
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(site)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with server.client() as client:
            wait_online(client, "cartrig1")
            body = {
                "plant": "cart",
                "algorithm": "er-q-samples",
                "trajectories": 2,
                "params": {"T": 40, "eval_every": 2},
                "source": {"rig": "cartrig1", "teleport": True},
            }
            created = client.post("/api/sessions", json=body)
            assert created.status_code == 201, created.text
            sid = created.json()["id"]
            assert client.post(f"/api/sessions/{sid}/start").status_code == 200
            done = wait_status(client, sid, ("finished", "failed", "paused"), timeout=180)
            assert done["status"] == "finished", done
            trials = client.get(f"/api/sessions/{sid}/trajectories").json()
            assert [t["action_source"] for t in trials] == ["applied", "applied"]
    finally:
        end(rig)


def test_an_outside_prober_learns_nothing_of_the_plug_ins_and_bad_queries_are_refused(
    server: LabServer,
) -> None:
    """The new surfaces without the token (401, no source path or error text), with malformed numbers and
    conditions (422, never a 500), and the health route answering beside them."""
    import httpx

    for path in ("/api/plant-failures", "/api/plants", "/api/algorithms", "/api/sessions/1/metrics"):
        answer = httpx.get(f"{server.url}{path}", timeout=10)
        assert answer.status_code == 401, (path, answer.status_code)
        assert "erlab_no_such_plugin" not in answer.text and "bad_envs" not in answer.text
    with server.client() as client:
        sid = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()[
            "id"
        ]
        for query in ("since=nan", "since=1e400", "since=-5", f"since={2**70}"):
            answer = client.get(f"/api/sessions/{sid}/metrics?{query}")
            assert answer.status_code == 422, (query, answer.status_code, answer.text)
        for q in ("alpha>nan", "alpha>1e999", "final_return<=abc", "x" * 300):
            answer = client.get("/api/sessions", params={"q": q})
            assert answer.status_code == 422, (q, answer.status_code)
        assert client.get(f"/api/sessions/{sid}/metrics").json() == {"names": [], "series": {}}
        assert client.get("/api/health").status_code == 200
    assert httpx.get(f"{server.url}/api/health", timeout=10).json()["status"] == "degraded"  # status only
