"""Issue 25, point 3: rigs told apart by who they are (protocol 3's instance), not by their counters. A twin
whose counter runs ahead of the rig's, and one that publishes no state, each pause the session as
``rig_conflict`` — never as something else —, neither acts on the session's commands or actions, and the
session resumes by itself once the twin is gone."""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest

from tests.backend.rig_support import (
    end,
    rig_listed,
    start_fake,
    start_rig,
    start_session,
    teleport_session,
    wait_online,
)
from tests.conftest import LabServer, start_server, stop_server
from tests.polling import poll_until, wait_status, wait_trajectories


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("rig-twins"), rigs=("twin1", "twin2", "twin3"))
    yield srv
    stop_server(srv)


@pytest.mark.parametrize(
    ("kind", "rig_id"),
    # the silent twin (~30 s) in make test-long: the one ahead is its short version in make test
    [("ahead", "twin1"), pytest.param("silent", "twin2", marks=pytest.mark.long)],
)
def test_a_twin_pauses_the_session_as_a_conflict_and_never_acts(
    server: LabServer, kind: str, rig_id: str
) -> None:
    rig = start_rig(server, "pendulum", rig_id)
    twin = None
    try:
        with server.client() as client:
            wait_online(client, rig_id)
            sid = start_session(client, teleport_session(rig_id, 5, T=200, eval_every=100))
            wait_trajectories(client, sid, 1, 60)
            twin = start_fake(server, kind, rig_id)  # the same login: a copy of the rig's credentials
            paused = wait_status(client, sid, ("paused", "failed", "finished"), 30)
            assert paused["status"] == "paused" and paused["paused_by"] == "rig_conflict", paused
            error = paused["error"]
            assert "conflict" in error and ("second rig" in error or "2 rigs answer" in error), error
            listed = poll_until(
                lambda: (rig_listed(client, rig_id) or {}).get("conflict") and rig_listed(client, rig_id),
                10,
                "the conflict listed",
            )
            assert listed["conflict"] is True
            refused = client.post("/api/sessions", json=teleport_session(rig_id, 1))
            assert refused.status_code == 422 and "conflict" in refused.text
            end(twin)
            assert twin.stdout is not None
            report = json.loads(twin.stdout.read().decode().strip().splitlines()[-1])
            twin = None
            assert report["started"] == 0, report  # the session's start named the bound instance
            # the twin gone, the session goes on by itself and finishes with every trial learned from
            done = wait_status(client, sid, ("finished", "failed"), 120)
            assert done["status"] == "finished", done
            assert all(t["learned_from"] for t in client.get(f"/api/sessions/{sid}/trajectories").json())
    finally:
        end(rig)
        if twin is not None:
            end(twin)


def test_a_protocol_2_rig_still_works_and_is_listed_as_such(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "twin3", "--protocol", "2")
    try:
        with server.client() as client:
            listed = wait_online(client, "twin3")
            assert listed is not None and listed["protocol"] == 2
            sid = start_session(client, teleport_session("twin3", 2, T=50, eval_every=100))
            done = wait_status(client, sid, ("finished", "failed", "paused"), 120)
            assert done["status"] == "finished", done
            meta = client.get(f"/api/sessions/{sid}/trajectories").json()
            assert {t["action_source"] for t in meta} == {"applied"}  # its word on what it applied, as before
    finally:
        end(rig)
