"""A stop that is final in every phase, and what a rig really did stored as the truth — against emulated
rigs (and deliberately misbehaving ones) in their own processes over the lab's real Zenoh router."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from websockets.sync.client import connect

from backend.rigs.emulated import serve_command
from tests.backend.rig_support import (
    Probe,
    create_session,
    end,
    rig_listed,
    start_fake,
    start_rig,
    start_session,
    teleport_session,
    wait_online,
)
from tests.conftest import REPO, TOKEN, LabServer, start_server, stop_server
from tests.polling import poll_until, wait_status, wait_trajectories


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("rig-safety"), extra_env={"ERLAB_RIG_TIMEOUT": "1.0"})
    yield srv
    stop_server(srv)


@pytest.fixture(scope="module")
def open_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    """A lab whose router admits anyone (ERLAB_ZENOH_AUTH off, a closed bench network): with logins on, no
    one can publish under an id other than its own (tests/backend/test_rig_auth.py), so the directory's
    own bounds are tried here."""
    srv = start_server(tmp_path_factory.mktemp("rig-open"), extra_env={"ERLAB_ZENOH_AUTH": "false"}, rigs=())
    yield srv
    stop_server(srv)


@pytest.fixture(scope="module")
def probe(server: LabServer) -> Iterator[Probe]:
    pr = Probe(server)
    yield pr
    pr.close()


def slow_stage_session(
    rig_id: str, trajectories: int, *, teleport: bool = True, **params: int
) -> dict[str, Any]:
    body = teleport_session(rig_id, trajectories, **params)
    body["source"]["teleport"] = teleport
    return body


def worker_pid(client: httpx.Client, sid: int) -> int:
    pids = client.get("/api/health").json()["workers"]["pids"]
    return int(pids[str(sid)])


PHASES = {
    # phase: (session parameters, teleport, what shows the phase)
    "trial": ({"T": 400, "eval_every": 100}, True, lambda st, s: st["phase"] == "trial"),
    "drive": ({"T": 100, "eval_every": 100}, False, lambda st, s: st["phase"] == "drive"),
    "evaluation": ({"T": 50, "eval_every": 1}, True, lambda st, s: st["phase"] == "evaluation"),
    # the learning stage: a long replay (N per sample), the rig idle while the session runs
    "stage": (
        {"T": 100, "eval_every": 100, "N": 400},
        True,
        lambda st, s: (
            st["phase"] == "idle" and s["status"] == "running" and s["progress"]["trajectories"] >= 1
        ),
    ),
}


@pytest.mark.parametrize("phase", list(PHASES))
def test_a_stop_is_final_in_every_phase(server: LabServer, probe: Probe, phase: str) -> None:
    """After the stop: the rig latched safe at once, the session 'stopped' in the stop's own answer, and the
    lab sends that rig no start, prepare or action for it again (the rig counts what it refused)."""
    params, teleport, in_phase = PHASES[phase]
    rig_id = f"stop-{phase}"
    rig = start_rig(server, "pendulum", rig_id)
    try:
        with server.client() as client:
            wait_online(client, rig_id)
            sid = start_session(client, slow_stage_session(rig_id, 50, teleport=teleport, **params))
            poll_until(
                lambda: in_phase(probe.status(rig_id), client.get(f"/api/sessions/{sid}").json()),
                90,
                f"session {sid} in its {phase} phase",
            )
            t0 = time.monotonic()
            stopped = client.post(f"/api/sessions/{sid}/stop")
            answered = time.monotonic() - t0
            assert stopped.status_code == 200 and stopped.json()["status"] == "stopped", stopped.text
            status = probe.status(rig_id)
            assert status["latched"] and status["mode"] == "safe"
            safe_after = status["latched_at"] - t0
            assert 0 <= safe_after < 0.2, safe_after  # ≤ 20 ms measured; loose here on a shared 2-core VM
            assert answered < 1.0
            # the worker winds down (a learning stage ends first); then nothing it sent may have reached the rig
            poll_until(lambda: rig_listed(client, rig_id)["session"] is None, 60, "the worker to end")  # type: ignore[index]
            assert wait_status(client, sid, ("stopped",), timeout=1)["status"] == "stopped"
            after = probe.status(rig_id)
            assert after["refused"] == 0, after  # no start or prepare was even tried
            assert after["actions_while_latched"] <= 1, after  # at most the one in flight at the stop
            assert after["latched"] and after["mode"] == "safe"
            print(f"{phase}: rig safe {1000 * safe_after:.1f} ms after the stop request")
            if phase == "trial":
                # only a new user action arms the rig again: a new session runs on it
                body = teleport_session(rig_id, 1, T=20, eval_every=100)
                new = start_session(client, body)
                assert wait_status(client, new, ("finished", "failed", "paused"), 90)["status"] == "finished"
    finally:
        end(rig)


def test_a_stop_while_queued_leaves_the_session_on_the_rig_alone(server: LabServer, probe: Probe) -> None:
    rig = start_rig(server, "pendulum", "busy1")
    try:
        with server.client() as client:
            wait_online(client, "busy1")
            first = create_session(client, teleport_session("busy1", 6, T=200, eval_every=100))
            second = create_session(client, teleport_session("busy1", 2, T=50, eval_every=100))
            client.post(f"/api/sessions/{first}/start")
            wait_status(client, first, ("running",), 60)
            client.post(f"/api/sessions/{second}/start")
            assert client.get(f"/api/sessions/{second}").json()["status"] == "queued"
            assert client.post(f"/api/sessions/{second}/stop").json()["status"] == "stopped"
            assert not probe.status("busy1")["latched"]  # the running session's rig was not touched
            assert wait_status(client, first, ("finished", "failed", "paused"), 120)["status"] == "finished"
            assert client.get(f"/api/sessions/{second}").json()["progress"]["samples"] == 0
    finally:
        end(rig)


def test_the_rig_stop_route_stops_its_session_and_pauses_those_waiting(
    server: LabServer, probe: Probe
) -> None:
    rig = start_rig(server, "pendulum", "estop1")
    try:
        with server.client() as client:
            wait_online(client, "estop1")
            first = create_session(client, teleport_session("estop1", 20, T=200, eval_every=100))
            waiting = create_session(client, teleport_session("estop1", 2, T=50))
            client.post(f"/api/sessions/{first}/start")
            wait_status(client, first, ("running",), 60)
            client.post(f"/api/sessions/{waiting}/start")
            listed = poll_until(lambda: rig_listed(client, "estop1"), 5, "rig listed")
            assert listed["session"] == first and listed["online"] and listed["protocol"] == 3
            r = client.post("/api/rigs/estop1/safe")
            assert r.status_code == 200 and r.json()["acknowledged"] and r.json()["stopped_session"] == first
            assert client.get(f"/api/sessions/{first}").json()["status"] == "stopped"
            held = client.get(f"/api/sessions/{waiting}").json()
            assert (
                held["status"] == "paused"
                and held["paused_by"] == "estop"
                and "emergency stop" in held["error"]
            )
            assert probe.status("estop1")["latched"]
            assert client.post("/api/rigs/nosuch/safe").status_code == 404
    finally:
        end(rig)


def in_trial(server: LabServer, sid: int, *, trajectory: int, timeout: float = 60) -> None:
    """Return once the session's live feed shows learning trial ``trajectory`` past its first samples."""
    url = f"{server.ws_url}/api/sessions/{sid}/stream"
    deadline = time.monotonic() + timeout
    with connect(url, additional_headers={"Authorization": f"Bearer {TOKEN}"}) as ws:
        while time.monotonic() < deadline:
            message = json.loads(ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if message.get("type") == "state" and message["l"] >= trajectory and message["tau"] >= 5:
                return
    raise AssertionError(f"session {sid}: no state of learning trial {trajectory} within {timeout} s")


def test_a_frozen_worker_fires_the_watchdog_the_trial_is_kept_but_not_learned_from(
    server: LabServer, probe: Probe
) -> None:
    rig = start_rig(server, "pendulum", "wd2", "--watchdog", "10")
    try:
        with server.client() as client:
            wait_online(client, "wd2")
            sid = start_session(client, teleport_session("wd2", 3, T=1000, eval_every=100))
            # the second learning trial under way, as the session's own state feed says (the rig's phase,
            # from its latest action's flags, still read "trial" through the learning stage and the start
            # of the evaluation after trajectory 1: a freeze there was an evaluation's hold, not a trial's)
            in_trial(server, sid, trajectory=2)
            pid = worker_pid(client, sid)
            os.kill(pid, signal.SIGSTOP)  # the worker freezes for 0.5 s: 100 samples without an action
            time.sleep(0.5)
            os.kill(pid, signal.SIGCONT)
            paused = wait_status(client, sid, ("paused", "failed", "finished"), 30)
            assert paused["status"] == "paused" and paused["paused_by"] == "rig", paused
            assert "rig wd2 watchdog fired: no action for 10 samples" in paused["error"]
            trajectories = client.get(f"/api/sessions/{sid}/trajectories").json()
            faulted = [t for t in trajectories if not t["learned_from"]]
            assert len(faulted) == 1 and "watchdog" in faulted[0]["fault"]
            detail = client.get(f"/api/sessions/{sid}/trajectories/{faulted[0]['l']}").json()
            # the last transition is the rig's: it applied zero (safe), not what the lab had sent
            assert detail["actions"][-1] == [0.0] and len(detail["applied_differs"]) == len(detail["actions"])
            resumed = client.post(f"/api/sessions/{sid}/resume")
            assert resumed.status_code == 200
            done = wait_status(client, sid, ("finished", "failed", "paused"), 120)
            assert done["status"] == "finished", done
            assert len(client.get(f"/api/sessions/{sid}/trajectories").json()) == 3
    finally:
        end(rig)


def test_two_rigs_with_one_id_are_a_conflict(server: LabServer) -> None:
    one = start_rig(server, "pendulum", "dup1")
    two = None
    try:
        with server.client() as client:
            wait_online(client, "dup1")
            sid = start_session(client, teleport_session("dup1", 6, T=300, eval_every=100))
            wait_status(client, sid, ("running",), 60)
            two = start_rig(server, "pendulum", "dup1", "--seed", "1")
            paused = wait_status(client, sid, ("paused", "failed", "finished"), 60)
            assert paused["status"] == "paused" and paused["paused_by"] == "rig_conflict", paused
            assert "conflict" in paused["error"]
            listed = poll_until(
                lambda: (rig_listed(client, "dup1") or {}).get("conflict") and rig_listed(client, "dup1"),
                10,
                "a conflict",
            )
            assert listed["instances"] == 2
            refused = client.post("/api/sessions", json=teleport_session("dup1", 1))
            assert refused.status_code == 422 and "conflict" in refused.text
            end(two)
            two = None
            # one went away: the session goes on by itself
            done = wait_status(client, sid, ("finished", "failed"), 180)
            assert done["status"] == "finished", done
            assert all(t["learned_from"] for t in client.get(f"/api/sessions/{sid}/trajectories").json())
    finally:
        end(one)
        if two is not None:
            end(two)


@pytest.mark.parametrize("bad", ["bad.id", "bad id", "bäd"])
def test_bad_rig_ids_are_listed_invalid_and_never_run(open_server: LabServer, bad: str) -> None:
    server = open_server
    cli = subprocess.run(
        serve_command("pendulum", bad, "tcp/127.0.0.1:1"),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert cli.returncode == 2 and "rig id" in cli.stderr
    token = start_fake(server, "token", bad, login=None)
    try:
        with server.client() as client:
            listed = poll_until(
                lambda: next(
                    (r for r in client.get("/api/rigs", params={"limit": 1000}).json() if r["rig"] == bad),
                    None,
                ),
                10,
                "the bad id listed",
            )
            assert listed["valid"] is False and "not a valid rig id" in listed["problem"]
            assert all(r.get("rig") != bad for r in client.get("/api/plants").json())
            r = client.post(
                "/api/sessions",
                json={"plant": "pendulum", "algorithm": "er-q-samples", "source": {"rig": bad}},
            )
            assert r.status_code == 422 and "invalid" in r.text
    finally:
        end(token)


@pytest.mark.parametrize(
    ("kind", "reason"),
    [
        ("lying-ts", "ts 0.01 s, the pendulum's is 0.005 s"),
        ("lying-watchdog", "a rig without a working watchdog"),
        ("lying-spec", "its spec is not the plant's spec object"),
        ("lying-name", "its info names it 'somebody-else', not its id"),
    ],
)
def test_a_rig_whose_info_lies_is_listed_invalid_with_the_reason_and_refused(
    server: LabServer, kind: str, reason: str
) -> None:
    """Issue 25, point 4: an info that does not match the plant (Ts, watchdog, spec, name) makes the rig
    invalid — listed with the reason, no session created on it — but it can still be stopped."""
    rig_id = kind.replace("lying-", "liar-")
    rig = start_fake(server, kind, rig_id)
    try:
        with server.client() as client:
            listed = poll_until(
                lambda: (
                    (r := client.get(f"/api/rigs/{rig_id}")).status_code == 200
                    and r.json()["problem"]
                    and r.json()
                ),
                15,
                "the rig listed with its problem",
            )
            assert listed["valid"] is False and listed["id_valid"] is True and reason in listed["problem"], (
                listed
            )
            refused = client.post("/api/sessions", json=teleport_session(rig_id, 2))
            assert refused.status_code == 422 and reason in refused.text, refused.text
            assert client.post(f"/api/rigs/{rig_id}/safe").json()["stop_acknowledged"] is True
    finally:
        end(rig)


def test_a_flood_of_rig_ids_and_silent_rigs_keeps_the_lab_bounded_and_fast(open_server: LabServer) -> None:
    """Issue 25, point 5: states on 10 000 made-up ids, a 20 MB state and 20 rigs that never answer their
    info query. The directory keeps at most MAX_RIGS ids, the 20 MB state is not kept, and the rigs list,
    the plants and health answer at once."""
    from backend.rigs.directory import MAX_RIGS

    server = open_server
    flood = start_fake(server, "flood", "flood", login=None)
    try:
        with server.client() as client:
            poll_until(
                lambda: all(client.get(f"/api/rigs/flood-silent-{i}").status_code == 200 for i in range(20)),
                30,
                "the silent rigs listed",
            )
            took = {}
            for route in ("/api/rigs", "/api/plants", "/api/health"):
                times = []
                for _ in range(5):
                    t0 = time.perf_counter()
                    assert client.get(route).status_code == 200
                    times.append(time.perf_counter() - t0)
                took[route] = sorted(times)[2]
            assert took["/api/rigs"] < 0.1 and took["/api/plants"] < 0.1 and took["/api/health"] < 0.1, took
            listed = client.get("/api/rigs", params={"limit": 1000}).json()
            later = client.get("/api/rigs", params={"offset": 1000, "limit": 1000}).json()
            assert len(listed) + len(later) <= MAX_RIGS
            big = client.get("/api/rigs/flood-big")
            assert big.status_code == 404 or big.json()["last_state"] is None  # not kept: 20 MB > the bound
            assert client.get("/api/rigs", params={"limit": 0}).status_code == 422
    finally:
        end(flood)


def test_a_rig_that_comes_back_resumes_its_session_by_itself(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "back1")
    try:
        with server.client() as client:
            wait_online(client, "back1")
            sid = create_session(client, teleport_session("back1", 5, T=200, eval_every=100))
            user = create_session(client, teleport_session("back1", 5, T=200, eval_every=100))
            client.post(f"/api/sessions/{sid}/start")
            wait_trajectories(client, sid, 2, 60)
            rig.send_signal(signal.SIGKILL)
            rig.wait()
            paused = wait_status(client, sid, ("paused", "failed"), 10)
            assert paused["paused_by"] == "rig_offline" and "rig back1 offline" in paused["error"]
            rig = start_rig(server, "pendulum", "back1")
            poll_until(
                lambda: (
                    (rig_listed(client, "back1") or {}).get("last_state")
                    and rig_listed(client, "back1")["online"]
                ),
                30,
                "back1 publishing",
            )  # type: ignore[index]
            back_at = time.monotonic()
            wait_status(client, sid, ("queued", "running", "finished"), 10)
            assert time.monotonic() - back_at < 2.0
            assert wait_status(client, sid, ("finished", "failed", "paused"), 120)["status"] == "finished"
            # a session the user paused stays paused when its rig comes back
            client.post(f"/api/sessions/{user}/start")
            wait_status(client, user, ("running",), 60)
            assert client.post(f"/api/sessions/{user}/pause").status_code == 200
            wait_status(client, user, ("paused",), 60)
            end(rig)
            rig = start_rig(server, "pendulum", "back1")
            poll_until(lambda: (rig_listed(client, "back1") or {}).get("online"), 30, "back1 online again")
            time.sleep(1.0)  # four supervisor rounds: long enough to resume it, were it allowed to
            body = client.get(f"/api/sessions/{user}").json()
            assert body["status"] == "paused" and body["paused_by"] == "user"
    finally:
        end(rig)


def test_a_rig_that_cannot_teleport_is_driven_and_its_refusal_pauses(server: LabServer, probe: Probe) -> None:
    rig = start_rig(server, "pendulum", "phys1", "--no-teleport")
    refusing = start_fake(server, "refusing", "refuse1")
    try:
        with server.client() as client:
            wait_online(client, "phys1")
            r = client.post("/api/sessions", json=teleport_session("phys1", 2))
            assert r.status_code == 422 and "cannot teleport" in r.text
            body = teleport_session("phys1", 20, T=100, eval_every=100)
            body["source"] = {"rig": "phys1"}
            sid = start_session(client, body)
            # the first evaluation drives the rig to each of the four real-system starts, then a trial
            wait_trajectories(client, sid, 1, 120)
            evaluation = client.get(f"/api/sessions/{sid}/evaluations").json()[0]
            assert len(evaluation["timing"]) == 4 and all(t["samples"] > 0 for t in evaluation["timing"])
            assert client.get(f"/api/sessions/{sid}").json()["status"] == "running"  # never refused
            client.post(f"/api/sessions/{sid}/stop")
            wait_online(client, "refuse1")
            body = teleport_session("refuse1", 5, T=100, eval_every=100)
            sid = start_session(client, body)
            paused = wait_status(client, sid, ("finished", "failed", "paused"), 120)
            assert paused["status"] == "paused" and paused["paused_by"] == "rig", paused
            assert "refused start: motor driver fault: over-temperature" in paused["error"]
    finally:
        end(rig)
        end(refusing)


def test_a_protocol_1_rig_still_works_with_its_actions_marked_unverified(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "old1", "--protocol", "1")
    try:
        with server.client() as client:
            wait_online(client, "old1")
            sid = client.post("/api/sessions", json=teleport_session("old1", 2, T=50, eval_every=100)).json()[
                "id"
            ]
            client.post(f"/api/sessions/{sid}/start")
            assert wait_status(client, sid, ("finished", "failed", "paused"), 120)["status"] == "finished"
            meta = client.get(f"/api/sessions/{sid}/trajectories").json()
            assert {t["action_source"] for t in meta} == {"sent"}
            assert meta[0]["timing"]["actions"].startswith("sent (protocol 1")
    finally:
        end(rig)


def test_stored_transitions_are_what_the_rig_applied(server: LabServer, tmp_path: Path) -> None:
    """The rig records every state it published and the action it applied before it; each stored sample's
    action must be the rig's applied one for the state it led to."""
    record = tmp_path / "applied.npz"
    rig = start_rig(server, "pendulum", "truth1", "--record", str(record))
    try:
        with server.client() as client:
            wait_online(client, "truth1")
            sid = start_session(client, teleport_session("truth1", 3, T=200, eval_every=100))
            assert wait_status(client, sid, ("finished", "failed", "paused"), 120)["status"] == "finished"
            samples = client.get(f"/api/sessions/{sid}/samples", params={"limit": 1000}).json()["samples"]
    finally:
        end(rig)
    rec = np.load(record)
    applied_for = {tuple(s): u for s, u in zip(rec["state"].tolist(), rec["applied"].tolist(), strict=True)}
    assert len(samples["x_next"]) == 600
    for x_next, u in zip(samples["x_next"], samples["u"], strict=True):
        assert applied_for[tuple(x_next)] == u


def test_too_many_missed_deadlines_pause_the_session_with_the_reason(server: LabServer) -> None:
    """A rig whose states skip every 4th sample number during a trial: 25% missed deadlines (> 15%). The
    rig's applied actions make the data true, so the trial is learned from, but the session pauses."""
    rig = start_fake(server, "skipping", "late1")
    try:
        with server.client() as client:
            wait_online(client, "late1")
            sid = start_session(client, teleport_session("late1", 3, T=300, eval_every=100))
            paused = wait_status(client, sid, ("paused", "failed", "finished"), 90)
            timings = [t["timing"] for t in client.get(f"/api/sessions/{sid}/trajectories").json()]
            assert paused["status"] == "paused" and paused["paused_by"] == "rig", (paused, timings)
            assert "deadlines missed in" in paused["error"] and "> 15%" in paused["error"]
            trajectories = client.get(f"/api/sessions/{sid}/trajectories").json()
            if trajectories:  # the first evaluation's rollouts may already have shown it
                assert trajectories[-1]["learned_from"]
    finally:
        end(rig)


def test_lifecycle_lines_are_logged_and_no_line_carries_the_token(server: LabServer) -> None:
    """Runs last in this module: the sessions and stops above wrote the lines it reads."""
    with server.client() as client:
        httpx.get(f"{server.url}/?token={TOKEN}", follow_redirects=False)
        httpx.get(f"{server.url}/api/health?token={TOKEN}")
        # issue 26: a percent-encoded key logs in just as well, and is redacted just as well
        encoded = httpx.get(f"{server.url}/?tok%65n={TOKEN}", follow_redirects=False)
        assert encoded.status_code == 303
        client.get("/api/rigs")
    log = poll_until(
        lambda: (t := server.log.read_text()) and "GET /?tok%65n=***" in t and t, 10, "the access lines"
    )
    assert "GET /?token=***" in log
    assert TOKEN not in log
    for event in (
        "event=session.created",
        "event=session.started",
        "event=session.paused",
        "event=rig.online",
        "event=rig.offline",
        "event=rig.estop",
        "event=session.stopped",
    ):
        assert event in log, event
    assert "safe_ms=" in log and 'reason="rig' in log
