"""Issue 27: rig data that is true in time. Each rig here records every state it sampled, the action it
applied over the period before it and its clock; every stored transition the lab learns from must be one
period of that record, and every other one marked (``broken``) and kept out of replay.

- a rig that loses every 4th state on the way (as a stalled lab or a lossy link would): the transitions
  over two periods were stored and replayed as one (5 of 5 reproduced on purpose, 1–9 per 1 200 samples
  by themselves);
- a rig whose counter jumps by 1 000: the session paused with "1000 of 200 deadlines missed (500.0%)" and
  the trial was still learned from;
- (tests/backend/test_rig_network.py) 20 ms of latency each way: every action late, 0 missed deadlines
  reported."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.backend.rig_support import (
    check_against_the_rigs_record,
    end,
    start_fake,
    start_session,
    teleport_session,
    wait_online,
)
from tests.conftest import LabServer, start_server, stop_server
from tests.polling import wait_status

TS = 0.005  # the pendulum's


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    # a missed-deadline limit above the 25% the dropping rig makes: its trials run on, so that there are some
    srv = start_server(tmp_path_factory.mktemp("rig-timing"), extra_env={"ERLAB_RIG_MISSED_LIMIT": "0.4"})
    yield srv
    stop_server(srv)


def test_transitions_over_two_periods_are_stored_as_such_and_never_replayed(
    server: LabServer, tmp_path: Path
) -> None:
    record = tmp_path / "drop1.npz"
    rig = start_fake(server, "dropping", "drop1", record=record)
    try:
        with server.client() as client:
            wait_online(client, "drop1")
            sid = start_session(client, teleport_session("drop1", 3, T=200, eval_every=100))
            done = wait_status(client, sid, ("finished", "paused", "failed"), 120)
            assert done["status"] == "finished", done
            trajectories = client.get(f"/api/sessions/{sid}/trajectories").json()
            detail = client.get(f"/api/sessions/{sid}/trajectories/1").json()
    finally:
        end(rig)
    timing = trajectories[0]["timing"]
    # one of every 4 states the rig sampled never reached the lab: 200 transitions cover ~267 samples, ~67 of
    # them span two periods (and the rig's own late wake-ups on this loaded machine may add a few by its clock)
    assert 55 <= timing["missed_states"] <= 75 and timing["broken_transitions"] >= timing["missed_states"], (
        timing
    )
    for b in timing["broken"]:
        assert (b["periods"], "never reached the lab" in b["why"]) in ((2, True), (1, False)), b
    assert sum(detail["broken"]) == timing["broken_transitions"]  # the trajectory lists each one
    assert all(t["learned_from"] for t in trajectories)
    with server.client() as client:  # the rig's record is written at its exit
        counts = check_against_the_rigs_record(client, sid, record, TS)
        session = client.get(f"/api/sessions/{sid}").json()
    assert counts["learned"] > 300
    assert counts["broken"] == sum(t["timing"]["broken_transitions"] for t in trajectories)
    # the replay set is what was learned: after trajectory l, N·|D| updates over the samples so far but the
    # broken ones
    learned = [200 - t["timing"]["broken_transitions"] for t in trajectories]
    in_replay = [sum(learned[: l + 1]) for l in range(3)]
    assert session["progress"]["updates"] == session["config"]["N"] * sum(in_replay), (session, learned)


def test_a_counter_jump_is_a_fault_its_trial_not_learned_from(server: LabServer, tmp_path: Path) -> None:
    record = tmp_path / "jump1.npz"
    rig = start_fake(server, "jumping", "jump1", record=record)
    try:
        with server.client() as client:
            wait_online(client, "jump1")
            sid = start_session(client, teleport_session("jump1", 3, T=200, eval_every=100))
            paused = wait_status(client, sid, ("paused", "finished", "failed"), 120)
            assert paused["status"] == "paused" and paused["paused_by"] == "rig", paused
            assert "sample counter jumped" in paused["error"] and "1001 periods" in paused["error"], paused
            trajectories = client.get(f"/api/sessions/{sid}/trajectories").json()
    finally:
        end(rig)
    faulted = [t for t in trajectories if not t["learned_from"]]
    assert len(faulted) == 1 and "jumped" in faulted[0]["fault"], trajectories
    for t in trajectories:
        assert t["timing"]["missed_deadlines"] <= t["timing"]["deadlines"]  # never above 100%
    with server.client() as client:
        check_against_the_rigs_record(client, sid, record, TS)
