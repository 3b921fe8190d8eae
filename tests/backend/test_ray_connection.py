"""The lab losing its connection to the Ray cluster, by a real fault proxy: the lab joins as a Ray Client
(``ray://``) through Toxiproxy on loopback; the proxy is cut while a session runs on the cluster and
restored. The session must be marked interrupted, the lab join the cluster again by itself, and the session
resume there and end with the θ of a run never interrupted. A cluster of its own (Ray's harness)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # before Ray is imported: loopback nodes
from learners import LearningSession, resolve, simulated
from storage import Repository
from tests.conftest import LabServer, free_port, start_server, stop_server
from tests.polling import poll_until, wait_status, wait_trajectories
from tests.toxiproxy import toxiproxy

GRACE = "3"
"""Seconds a Ray Client connection may be down before either side gives up on it (default 30): the lab
then marks its sessions interrupted, the cluster ends the lost client's actors."""


@pytest.fixture(scope="module")
def cluster() -> Iterator[tuple[Any, int]]:
    from ray.cluster_utils import Cluster

    port = free_port()
    previous = os.environ.get("RAY_CLIENT_RECONNECT_GRACE_PERIOD")
    os.environ["RAY_CLIENT_RECONNECT_GRACE_PERIOD"] = GRACE  # the nodes' processes inherit it
    head = {
        "num_cpus": 0,
        "include_dashboard": False,
        "node_ip_address": "127.0.0.1",
        "ray_client_server_port": port,
    }
    c = Cluster(initialize_head=True, head_node_args=head)
    c.add_node(num_cpus=2, node_ip_address="127.0.0.1")
    c.wait_for_nodes()
    try:
        yield c, port
    finally:
        c.shutdown()
        if previous is None:
            os.environ.pop("RAY_CLIENT_RECONNECT_GRACE_PERIOD", None)
        else:
            os.environ["RAY_CLIENT_RECONNECT_GRACE_PERIOD"] = previous


def test_a_lost_link_to_the_cluster_interrupts_and_the_session_resumes_when_it_is_back(
    cluster: tuple[Any, int], tmp_path: Path
) -> None:
    _, client_port = cluster
    overrides = {"trajectories": 150, "eval_every": 25}
    with toxiproxy("ray-client", client_port) as proxy:
        env = {
            "ERLAB_EXECUTOR": "ray",
            "ERLAB_RAY_ADDRESS": f"ray://127.0.0.1:{proxy.listen}",
            "RAY_CLIENT_RECONNECT_GRACE_PERIOD": GRACE,
            "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        }
        proxy.enabled(False)  # the cluster is out of reach when the lab starts: it starts all the same
        srv: LabServer = start_server(tmp_path / "lab", extra_env=env, startup_timeout=30)
        try:
            with srv.client() as client:
                body = {"plant": "pendulum", "algorithm": "er-q-samples", "seed": 5, "params": overrides}
                sid = client.post("/api/sessions", json=body).json()["id"]
                assert client.post(f"/api/sessions/{sid}/start").json()["status"] == "queued"
                health = poll_until(
                    lambda: (h := client.get("/api/health").json())["status"] == "degraded" and h,
                    30,
                    "health degraded while the cluster does not answer",
                )
                assert "Ray cluster" in health["problems"][0] and "has not answered" in health["problems"][0]
                assert client.get(f"/api/sessions/{sid}").json()["status"] == "queued"
                proxy.enabled(True)  # the cluster appears: the lab joins it and the session runs there
                assert wait_trajectories(client, sid, 3, timeout=180)["placement"]["executor"] == "ray"
                assert client.get("/api/health").json()["status"] == "ok"
                proxy.enabled(False)  # the lab's link to the cluster goes

                def interrupted() -> str | None:
                    # from the session's log: it is queued again at once, a poll of the status can miss it
                    with Repository(srv.data_dir / "erlab.db") as repo:
                        said = [e["message"] for e in repo.events(sid) if e["kind"] == "status"]
                    return next((m for m in said if m.startswith("interrupted")), None)

                assert "lost the Ray cluster" in poll_until(interrupted, 60, "the session interrupted")
                kept = client.get(f"/api/sessions/{sid}").json()["progress"]["trajectories"]
                proxy.enabled(True)
                done = wait_status(client, sid, ("finished", "failed"), timeout=300)
                assert done["status"] == "finished", done
                assert client.get("/api/health").json()["status"] == "ok"
        finally:
            stop_server(srv)
    assert kept >= 3  # what was committed before the cut stayed
    with Repository(srv.data_dir / "erlab.db") as repo:
        placed = [e for e in repo.events(sid) if e["kind"] == "placement"]
        snap = repo.latest_snapshot(sid)
    assert len(placed) >= 2 and snap is not None  # ran again after the lab joined the cluster again
    session = LearningSession(
        simulated("pendulum"), "er-q-samples", resolve("er-q-samples", "pendulum", overrides), seed=5
    )
    session.run()
    np.testing.assert_array_equal(snap.theta, session.theta)


@pytest.mark.long  # ~75 s: two heads started in turn; make test keeps the lost link above as its short version
def test_a_head_killed_under_a_client_lab_leaves_it_serving_and_the_session_resumes_when_the_head_is_back(
    tmp_path: Path,
) -> None:
    """Issue 24, point 4: the head of the lab's cluster SIGKILLed (every process of it: raylet, GCS, the
    Ray Client server) while a session runs on it. The lab keeps serving, says degraded with the reason,
    marks the session interrupted; a head started again on the same address is joined by itself, and the
    session resumes there and ends with the θ of a run never interrupted."""
    from ray.cluster_utils import Cluster

    client_port = free_port()
    head = {
        "num_cpus": 1,
        "include_dashboard": False,
        "node_ip_address": "127.0.0.1",
        "ray_client_server_port": client_port,
    }
    overrides = {"trajectories": 120, "eval_every": 40}
    previous = os.environ.get("RAY_CLIENT_RECONNECT_GRACE_PERIOD")
    os.environ["RAY_CLIENT_RECONNECT_GRACE_PERIOD"] = GRACE
    first = Cluster(initialize_head=True, head_node_args=head)
    second = None
    env = {
        "ERLAB_EXECUTOR": "ray",
        "ERLAB_RAY_ADDRESS": f"ray://127.0.0.1:{client_port}",
        "RAY_CLIENT_RECONNECT_GRACE_PERIOD": GRACE,
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    }
    srv = start_server(tmp_path / "lab", extra_env=env)
    try:
        with srv.client() as client:
            body = {"plant": "pendulum", "algorithm": "er-q-samples", "seed": 6, "params": overrides}
            sid = client.post("/api/sessions", json=body).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            assert wait_trajectories(client, sid, 3, timeout=180)["placement"]["executor"] == "ray"
            assert first.head_node is not None
            first.head_node.kill_all_processes(check_alive=False, allow_graceful=False)
            health = poll_until(
                lambda: (h := client.get("/api/health").json())["status"] == "degraded" and h,
                90,
                "health degraded without the head",
            )
            assert "Ray cluster" in health["problems"][-1]
            poll_until(
                lambda: any(
                    e["message"].startswith("interrupted")
                    for e in client.get(f"/api/sessions/{sid}/events").json()
                ),
                90,
                "the session interrupted",
            )
            second = Cluster(initialize_head=True, head_node_args=head)  # the head is back
            done = wait_status(client, sid, ("finished", "failed"), timeout=300)
            assert done["status"] == "finished", done
            assert srv.process.poll() is None  # the lab lived through it
    finally:
        stop_server(srv)
        for cluster in (second, first):
            with contextlib.suppress(Exception):
                if cluster is not None:
                    cluster.shutdown()
        if previous is None:
            os.environ.pop("RAY_CLIENT_RECONNECT_GRACE_PERIOD", None)
        else:
            os.environ["RAY_CLIENT_RECONNECT_GRACE_PERIOD"] = previous
    with Repository(srv.data_dir / "erlab.db") as repo:
        snap = repo.latest_snapshot(sid)
    assert snap is not None and snap.l == 120
    session = LearningSession(
        simulated("pendulum"), "er-q-samples", resolve("er-q-samples", "pendulum", overrides), seed=6
    )
    session.run()
    np.testing.assert_array_equal(snap.theta, session.theta)
