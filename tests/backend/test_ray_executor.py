"""The Ray executor on a real cluster: Ray's own multi-node harness (``ray.cluster_utils.Cluster``) with a
head that runs nothing and two one-CPU nodes, all on loopback, and a lab server that joins it as a Ray
Client (``ERLAB_EXECUTOR=ray``, ``ray://``: the one way the lab joins a cluster). One cluster for the
module."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from playwright.sync_api import expect, sync_playwright
from websockets.sync.client import connect

# before Ray is imported: the harness's nodes on 127.0.0.1, not this machine's outward address
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

from learners import LearningSession, resolve, simulated
from storage import Repository
from tests.conftest import LabServer, free_port, start_server, stop_server
from tests.frontend.browser_support import CHROMIUM, FLAGS, shot
from tests.polling import poll_until, wait_status, wait_trajectories
from tests.storage.helpers import hold_write_lock

LOOPBACK = {"node_ip_address": "127.0.0.1"}


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    from ray.cluster_utils import Cluster

    port = free_port()
    head = {"num_cpus": 0, "include_dashboard": False, "ray_client_server_port": port, **LOOPBACK}
    c = Cluster(initialize_head=True, head_node_args=head)
    c.client_address = f"ray://127.0.0.1:{port}"  # type: ignore[attr-defined]
    for _ in range(2):
        c.add_node(num_cpus=1, **LOOPBACK)
    c.wait_for_nodes()
    yield c
    c.shutdown()


@pytest.fixture(scope="module")
def server(cluster: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    env = {
        "ERLAB_EXECUTOR": "ray",
        "ERLAB_RAY_ADDRESS": cluster.client_address,
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        # the smallest outbox: every session here also waits for the lab now and then (backpressure), and
        # still stores exactly what a local worker would
        "ERLAB_RAY_OUTBOX_BYTES": str(64 * 1024),
    }
    srv = start_server(tmp_path_factory.mktemp("ray"), extra_env=env, startup_timeout=120)
    yield srv
    stop_server(srv)


def placements(server: LabServer, sid: int) -> list[dict[str, Any]]:
    """Where each run of a session went, from the session's event log in the lab's file."""
    with Repository(server.data_dir / "erlab.db") as repo:
        return [e["data"] for e in repo.events(sid) if e["kind"] == "placement"]


def theta_of(server: LabServer, sid: int) -> np.ndarray:
    with Repository(server.data_dir / "erlab.db") as repo:
        snap = repo.latest_snapshot(sid)
        assert snap is not None
        return snap.theta


def run_locally(algorithm: str, seed: int, overrides: dict[str, Any]) -> LearningSession:
    session = LearningSession(
        simulated("pendulum"), algorithm, resolve(algorithm, "pendulum", overrides), seed=seed
    )
    session.run()
    return session


def ray_nodes(cluster: Any) -> dict[str, Any]:
    return {node.node_id: node for node in cluster.worker_nodes}


def test_an_experiment_spreads_over_both_nodes_and_stores_what_local_workers_would(
    server: LabServer, cluster: Any
) -> None:
    params = {"T": 100, "eval_every": 3}
    with server.client() as client:
        body = {
            "name": "ray",
            "plant": "pendulum",
            "algorithms": ["er-q-samples", "er-sarsa-trajectories"],
            "runs": 3,
            "trajectories": 6,
            "seed": 4,
            "params": params,
        }
        created = client.post("/api/experiments", json=body)
        assert created.status_code == 201, created.text
        sessions = created.json()["sessions"]
        assert len(sessions) == 6
        done = [
            wait_status(client, s["id"], ("finished", "failed", "interrupted"), timeout=240) for s in sessions
        ]
        assert [d["status"] for d in done] == ["finished"] * 6, [d.get("error") for d in done]
        assert client.get("/api/health").json()["status"] == "ok"
    used = {p["node"] for s in sessions for p in placements(server, s["id"])}
    assert used == set(ray_nodes(cluster)), "the six sessions ran on both nodes"
    assert all(p["executor"] == "ray" and p["host"] for s in sessions for p in placements(server, s["id"]))
    # the lab's file holds exactly what local workers would have stored for the same seeds
    for s in sessions:
        local = run_locally(s["algorithm"], s["seed"], {**params, "trajectories": 6})
        np.testing.assert_array_equal(theta_of(server, s["id"]), local.theta)
        with server.client() as client:
            curve = client.get(f"/api/sessions/{s['id']}/curve").json()
        assert curve == local.curve
        assert s["progress"]["total_trajectories"] == 6


def test_a_lost_node_interrupts_the_session_which_resumes_on_another_bit_exact(
    server: LabServer, cluster: Any
) -> None:
    overrides = {"trajectories": 120, "eval_every": 20}
    with server.client() as client:
        body = {"plant": "pendulum", "algorithm": "er-q-samples", "seed": 11, "params": overrides}
        sid = client.post("/api/sessions", json=body).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        running = wait_trajectories(client, sid, 5, timeout=120)
        node_id = running["placement"]["node"]
        assert running["placement"]["executor"] == "ray" and node_id in ray_nodes(cluster)
        cluster.remove_node(ray_nodes(cluster)[node_id], allow_graceful=False)
        interrupted = poll_until(
            lambda: any("interrupted" in e["message"] for e in events(server, sid)),
            60,
            "the session interrupted",
        )
        assert interrupted
        try:
            done = wait_status(client, sid, ("finished", "failed"), timeout=240)
            assert done["status"] == "finished", done
        finally:
            cluster.add_node(num_cpus=1, **LOOPBACK)  # two nodes again for the tests after this one
            cluster.wait_for_nodes()
    runs = placements(server, sid)
    assert len(runs) == 2 and runs[0]["node"] == node_id != runs[1]["node"]
    # committed data kept: the resume went on from the stored samples and last snapshot, to the same θ
    np.testing.assert_array_equal(theta_of(server, sid), run_locally("er-q-samples", 11, overrides).theta)


def events(server: LabServer, sid: int) -> list[dict[str, Any]]:
    with Repository(server.data_dir / "erlab.db") as repo:
        return repo.events(sid)


def test_a_lab_that_falls_behind_makes_its_session_wait_says_so_and_loses_nothing(
    server: LabServer,
) -> None:
    overrides = {"trajectories": 150, "eval_every": 50}
    with server.client() as client:
        body = {"plant": "pendulum", "algorithm": "er-q-samples", "seed": 5, "params": overrides}
        sid = client.post("/api/sessions", json=body).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 3, timeout=120)
        # the dashboard's session page open meanwhile, in headless Chromium
        playwright = sync_playwright().start()
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page()
        page.goto(f"{server.url}/?token={server.token}")  # the login URL sets the cookie
        page.goto(f"{server.url}/#/session/{sid}")
        expect(page.locator("#placement")).to_contain_text("ray node")
        # another process holds the file's write lock: the lab's commits wait, its session's outbox fills
        holder = hold_write_lock(server.data_dir / "erlab.db", 2.5)
        try:
            behind = poll_until(
                lambda: (
                    (s := client.get(f"/api/sessions/{sid}").json())["ingest"]
                    and s["ingest"]["lag_s"] >= 1.0
                    and s
                ),
                30,
                "the session's lag reported",
            )
            assert behind["status"] == "running" and behind["placement"]["executor"] == "ray"
            load = client.get("/api/health").json()["workers"]["ingest"]
            assert load["lag_s"] >= 1.0 and load["sessions"] >= 1
        finally:
            holder.wait()
        try:  # the page says it: the session waited for the lab, and the header shows the lab's ingest
            expect(page.locator("#ingest")).to_contain_text("waited", timeout=30_000)
            expect(page.locator("#status")).to_contain_text("steps/s", timeout=15_000)
            shot(page, "ray-session-backpressure")
        finally:
            browser.close()
            playwright.stop()
        done = wait_status(client, sid, ("finished", "failed"), timeout=240)
        assert done["status"] == "finished", done
        assert done["ingest"] is None  # its run ended: nothing of it waits in the lab
    said = [e for e in events(server, sid) if e["kind"] == "backpressure"]
    assert said and said[0]["data"]["waited_s"] > 0, [(e["kind"], e["message"]) for e in events(server, sid)]
    np.testing.assert_array_equal(theta_of(server, sid), run_locally("er-q-samples", 5, overrides).theta)
    with Repository(server.data_dir / "erlab.db") as repo:
        assert [t["l"] for t in repo.trajectories(sid)] == list(range(1, 151))


def test_pause_resume_and_stop_of_a_session_on_a_ray_node(server: LabServer) -> None:
    with server.client() as client:
        body = {
            "plant": "pendulum",
            "algorithm": "er-sarsa-samples",
            "params": {"trajectories": 400, "eval_every": 50},
        }
        sid = client.post("/api/sessions", json=body).json()["id"]
        with connect(f"{server.ws_url}/api/sessions/{sid}/stream?token={server.token}") as ws:
            assert json.loads(ws.recv(timeout=10))["type"] == "hello"
            client.post(f"/api/sessions/{sid}/start")
            # the live stream of a session on a node is the one of a local session: the dashboard draws it
            seen: set[str] = set()
            while not {"trajectory", "stage", "snapshot", "state"} <= seen:
                seen.add(json.loads(ws.recv(timeout=60))["type"])
        wait_trajectories(client, sid, 2, timeout=120)
        assert client.post(f"/api/sessions/{sid}/pause").status_code == 200
        paused = wait_status(client, sid, ("paused",), timeout=60)
        assert paused["paused_by"] == "user"
        poll_until(
            lambda: sid not in client.get("/api/health").json()["workers"]["running"], 60, "its actor gone"
        )
        n = paused["progress"]["trajectories"]
        assert client.post(f"/api/sessions/{sid}/resume").status_code == 200
        resumed = wait_trajectories(client, sid, n + 2, timeout=120)
        assert resumed["status"] == "running" and resumed["placement"]["executor"] == "ray"
        stop = client.post(f"/api/sessions/{sid}/stop")
        assert stop.status_code == 200 and stop.json()["status"] == "stopped"
        poll_until(
            lambda: sid not in client.get("/api/health").json()["workers"]["running"], 60, "the actor ended"
        )
        final = client.get(f"/api/sessions/{sid}").json()
        assert final["status"] == "stopped" and final["actions"] == ["delete"]
        assert final["placement"]["executor"] == "ray"  # where it ran, kept after it ended (issue 24)
    assert len(placements(server, sid)) == 2  # the first run and the resumed one


def test_a_lab_stopped_with_sessions_on_the_cluster_marks_them_interrupted(
    cluster: Any, tmp_path: Path
) -> None:
    env = {
        "ERLAB_EXECUTOR": "ray",
        "ERLAB_RAY_ADDRESS": cluster.client_address,
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    }
    srv = start_server(tmp_path / "lab", extra_env=env, startup_timeout=120)
    try:
        with srv.client() as client:
            body = {"plant": "pendulum", "algorithm": "er-q-samples", "params": {"trajectories": 200}}
            sid = client.post("/api/sessions", json=body).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            wait_trajectories(client, sid, 2, timeout=120)
    finally:
        stop_server(srv)  # SIGTERM: the server's own shutdown, not Ray's exit-at-once handler
    log = srv.log.read_text()
    assert "Application shutdown complete" in log and not tracebacks_of_the_lab(log), log[-2000:]
    with Repository(srv.data_dir / "erlab.db") as repo:
        rec = repo.get_session(sid)
        assert rec.status == "interrupted" and rec.trajectories >= 2  # resumable, its samples kept


def tracebacks_of_the_lab(log: str) -> list[str]:
    """The log's tracebacks that pass through the lab's own code. Ray's client proxier forwards its own
    (a client server it retries on the next port under load: "Starting Ray client server failed"), which
    say nothing of how the lab shut down."""
    ours = re.compile(r'File "[^"]*/(backend|learners|storage|plants)/')
    blocks = log.split("Traceback (most recent call last):")[1:]
    return [b[:1500] for b in blocks if ours.search(b.split("\n\n", 1)[0])]


def test_a_plant_file_plant_reaches_the_ray_actor_and_learns_bit_exact(server: LabServer) -> None:
    """Issue 39: a plant the lab did not ship (Gymnasium's Pendulum-v1 by the documented plant file, added
    while the lab runs) runs on a Ray actor — the lab's plant path reaches the actor in its runtime_env and
    the plant file's table travels with the job — and learns what the same session learns in-process."""
    import tomllib

    import plants
    from plants._plant_file import register_definition
    from tests.plugin_support import doc_blocks

    text = doc_blocks("toml")[0]
    (server.data_dir / "plants").mkdir(exist_ok=True)
    (server.data_dir / "plants" / "gym-pendulum.toml").write_text(text, encoding="utf-8")
    overrides = {"trajectories": 3, "eval_every": 1, "T": 50}
    with server.client() as client:
        created = client.post(
            "/api/sessions", json={"plant": "gym-pendulum", "algorithm": "er-q-samples", "params": overrides}
        )
        assert created.status_code == 201, created.text
        sid = created.json()["id"]
        assert client.post(f"/api/sessions/{sid}/start").status_code == 200
        done = wait_status(client, sid, ("finished", "failed", "interrupted"), timeout=180)
        assert done["status"] == "finished", done["error"]
    assert placements(server, sid)[-1]["executor"] == "ray"
    if "gym-pendulum" not in plants.names():
        register_definition(tomllib.loads(text))
    local = LearningSession(
        simulated("gym-pendulum"), "er-q-samples", resolve("er-q-samples", "gym-pendulum", overrides), seed=0
    )
    local.run()
    assert np.array_equal(theta_of(server, sid), local.theta)
