"""Network faults between a rig and the lab, made by a real fault proxy: Toxiproxy (v2.11.0, built by
``make test`` with ``go install``) sits between the rig and the lab's Zenoh endpoint, on loopback.

For each fault: no transition is stored with an action other than the one the rig applied (the rig
records what it applied and the test compares), the session pauses when the rig drops out and resumes by
itself when it is back, and no committed trajectory is lost."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from tests.backend.rig_support import end, start_session, teleport_session, wait_online
from tests.conftest import REPO, LabServer, start_server, stop_server
from tests.polling import poll_until, wait_status, wait_trajectories
from tests.toxiproxy import Proxy, toxiproxy


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("rig-network"), extra_env={"ERLAB_RIG_TIMEOUT": "1.0"})
    yield srv
    stop_server(srv)


@pytest.fixture
def proxy(server: LabServer) -> Iterator[Proxy]:
    with toxiproxy("rig", server.zenoh_port) as p:
        yield p


def rig_through(server: LabServer, proxy: Proxy, rig_id: str, record: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        # a client (the default): it keeps to its one endpoint, the proxy
        [
            *_serve(rig_id, f"tcp/127.0.0.1:{proxy.listen}"),
            *("--credentials", str(server.login(rig_id)), "--record", str(record)),
        ],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _serve(rig_id: str, endpoint: str) -> list[str]:
    from backend.rigs.emulated import serve_command

    return serve_command("pendulum", rig_id, endpoint)


def assert_stored_is_applied(client: httpx.Client, sid: int, record: Path) -> int:
    samples = client.get(f"/api/sessions/{sid}/samples", params={"limit": 100_000}).json()["samples"]
    rec = np.load(record)
    applied_for = {tuple(s): u for s, u in zip(rec["state"].tolist(), rec["applied"].tolist(), strict=True)}
    for x_next, u in zip(samples["x_next"], samples["u"], strict=True):
        assert applied_for[tuple(x_next)] == u
    return len(samples["u"])


def run_with_fault(
    server: LabServer, proxy: Proxy, tmp_path: Path, rig_id: str, fault: Any
) -> dict[str, Any]:
    record = tmp_path / f"{rig_id}.npz"
    rig = rig_through(server, proxy, rig_id, record)
    try:
        with server.client() as client:
            wait_online(client, rig_id)
            sid = start_session(client, teleport_session(rig_id, 6, T=200, eval_every=100))
            wait_trajectories(client, sid, 2, 90)
            before = client.get(f"/api/sessions/{sid}").json()["progress"]["trajectories"]
            seen = fault(client, sid)
            done = wait_status(client, sid, ("finished", "failed"), 180)
            assert done["status"] == "finished", done
            trajectories = client.get(f"/api/sessions/{sid}/trajectories").json()
            assert len(trajectories) == 6 and before <= 6  # every committed trial kept, the rest collected
            timing = [t["timing"] for t in trajectories]
        end(rig)
        rig = None  # type: ignore[assignment]
        with server.client() as client:
            stored = assert_stored_is_applied(client, sid, record)
        return {"seen": seen, "timing": timing, "stored": stored}
    finally:
        if rig is not None:
            end(rig)


def test_added_latency_shows_in_the_timing_and_stored_actions_stay_true(
    server: LabServer, proxy: Proxy, tmp_path: Path
) -> None:
    def fault(client: httpx.Client, sid: int) -> None:
        # 1 ms ± 1 each way (toxiproxy's latency is in whole milliseconds): about 2 ms added per round trip
        proxy.toxic("up", "latency", "upstream", latency=1, jitter=1)
        proxy.toxic("down", "latency", "downstream", latency=1, jitter=1)

    out = run_with_fault(server, proxy, tmp_path, "lat1", fault)
    late = out["timing"][-1]
    assert {"rig_late_actions", "applied_differs", "missed_deadlines", "jitter_ms_max"} <= set(late)
    assert late["period_ms_mean"] is not None and out["stored"] == 1200


def test_a_3_s_partition_pauses_the_session_and_it_resumes_by_itself(
    server: LabServer, proxy: Proxy, tmp_path: Path
) -> None:
    def fault(client: httpx.Client, sid: int) -> float:
        t0 = time.monotonic()
        proxy.toxic("cut-up", "timeout", "upstream", timeout=0)
        proxy.toxic("cut-down", "timeout", "downstream", timeout=0)
        paused = wait_status(client, sid, ("paused",), 5)
        took = time.monotonic() - t0
        assert paused["paused_by"] == "rig_offline" and took < 1.5, (
            paused["paused_by"],
            paused["error"],
            took,
        )
        time.sleep(max(0.0, 3.0 - (time.monotonic() - t0)))  # the partition lasts 3 s
        proxy.remove("cut-up")
        proxy.remove("cut-down")
        return took

    out = run_with_fault(server, proxy, tmp_path, "part1", fault)
    assert out["seen"] < 1.5


def test_a_reset_connection_pauses_the_session_and_it_resumes_by_itself(
    server: LabServer, proxy: Proxy, tmp_path: Path
) -> None:
    def fault(client: httpx.Client, sid: int) -> None:
        proxy.toxic("reset", "reset_peer", "upstream", timeout=0)
        paused = wait_status(client, sid, ("paused",), 10)
        proxy.remove("reset")
        if paused["paused_by"] == "rig":
            # the rig reconnected before the lab's timeout and its watchdog had fired meanwhile: the trial
            # was not carried out, so the session waits for a user, who resumes it
            assert "watchdog fired" in paused["error"], paused
            wait_status(client, sid, ("paused",), 5)
            assert client.post(f"/api/sessions/{sid}/resume").status_code == 200
        else:
            assert paused["paused_by"] == "rig_offline", paused

    run_with_fault(server, proxy, tmp_path, "reset1", fault)


def test_a_stop_during_a_partition_is_an_alarm_and_is_delivered_when_the_link_heals(
    server: LabServer, proxy: Proxy, tmp_path: Path
) -> None:
    """Issue 25: the stop of a running rig session while the link is cut (3 s). The stop answers at once
    with stop_acknowledged: false, the rig and the session show the alarm, no session may start on the
    rig; once the link heals the lab's repeated estop reaches the rig, which latches (its own record says
    when), and the alarm clears."""
    record = tmp_path / "stop1.npz"
    rig = rig_through(server, proxy, "stop1", record)
    try:
        with server.client() as client:
            wait_online(client, "stop1")
            sid = start_session(client, teleport_session("stop1", 20, T=200, eval_every=100))
            wait_trajectories(client, sid, 1, 90)
            proxy.toxic("cut-up", "timeout", "upstream", timeout=0)
            proxy.toxic("cut-down", "timeout", "downstream", timeout=0)
            cut_at = time.monotonic()
            t0 = time.perf_counter()
            answer = client.post(f"/api/sessions/{sid}/stop")
            took_ms = (time.perf_counter() - t0) * 1000
            assert answer.status_code == 200, answer.text
            body = answer.json()
            assert body["status"] == "stopped" and body["stop_acknowledged"] is False, body
            assert took_ms < 100, took_ms  # the bound: the answer does not wait for the network
            alarm = poll_until(
                lambda: (client.get("/api/rigs/stop1").json()["stop"] or {}).get("alarm"),
                5,
                "the rig's alarm",
            )
            assert alarm == "rig stop1 did not confirm the emergency stop"
            said = [e["message"] for e in client.get(f"/api/sessions/{sid}/events").json()]
            assert alarm in said
            refused = client.post("/api/sessions", json=teleport_session("stop1", 2))
            assert refused.status_code == 422 and "has not confirmed its emergency stop" in refused.text
            time.sleep(max(0.0, 3.0 - (time.monotonic() - cut_at)))  # the partition lasts 3 s
            proxy.remove("cut-up")
            proxy.remove("cut-down")
            healed_at = time.monotonic()
            stop = poll_until(
                lambda: (s := client.get("/api/rigs/stop1").json()["stop"])["acknowledged"] and s,
                10,
                "the stop confirmed by the rig's states",
            )
            assert stop["alarm"] is None and stop["sends"] > 1
            assert client.get(f"/api/sessions/{sid}").json()["stop_acknowledged"] is True
            assert client.post("/api/sessions", json=teleport_session("stop1", 2)).status_code == 201
    finally:
        end(rig)
    rec = np.load(record)
    latched = [t for t, f in zip(rec["rig_time"], rec["flags"], strict=True) if int(f) & 256 and t >= cut_at]
    assert latched, "the rig never latched"
    print(f"latched {1000 * (latched[0] - healed_at):.1f} ms after the link healed")
    assert latched[0] - healed_at < 0.1  # the bound


def test_twenty_ms_each_way_every_late_action_is_counted_and_the_learned_data_stays_true(
    tmp_path: Path,
) -> None:
    """Issue 27, point 2: with 20 ms of latency each way every action reached the rig late (288 late per 200
    samples), the rig applied the previous one, and the lab reported 0 missed deadlines. The late actions
    are the rig's count now, and they are missed deadlines; the transitions stay true (the rig's applied
    action over one period). A lab of its own whose limit lets the trials be learned from, to check them;
    at the default limit the same record pauses the session."""
    from backend.rigs.timing import TrialTiming
    from tests.backend.rig_support import check_against_the_rigs_record

    srv = start_server(tmp_path / "lab", extra_env={"ERLAB_RIG_MISSED_LIMIT": "1.0"})
    record = tmp_path / "lag20.npz"
    try:
        with toxiproxy("rig20", srv.zenoh_port) as proxy:
            proxy.toxic("up", "latency", "upstream", latency=20)
            proxy.toxic("down", "latency", "downstream", latency=20)
            rig = rig_through(srv, proxy, "lag20", record)
            try:
                with srv.client() as client:
                    wait_online(client, "lag20")
                    sid = start_session(client, teleport_session("lag20", 2, T=200, eval_every=100))
                    done = wait_status(client, sid, ("finished", "paused", "failed"), 120)
                    assert done["status"] == "finished", (done["error"], done["paused_by"])
                    trajectories = client.get(f"/api/sessions/{sid}/trajectories").json()
            finally:
                end(rig)
        with srv.client() as client:
            counts = check_against_the_rigs_record(client, sid, record, 0.005)
    finally:
        stop_server(srv)
    assert counts["learned"] > 300, counts
    for t in trajectories:
        timing = t["timing"]
        assert timing["late_actions_by"] == "rig" and timing["late_actions"] >= 0.9 * timing["samples"], (
            timing
        )
        assert timing["missed_deadlines"] >= timing["late_actions"]
        assert TrialTiming.over_limit(timing, 0.05, "the trial") is not None  # the default limit pauses


def test_late_actions_pause_the_session_naming_the_rig_s_count(
    server: LabServer, proxy: Proxy, tmp_path: Path
) -> None:
    """Issue 27, point 2, at the lab's limit (15% here): the same 20 ms each way pauses the session at its
    first rollout on the rig, with the late actions by the rig's own count in the reason."""
    proxy.toxic("up", "latency", "upstream", latency=20)
    proxy.toxic("down", "latency", "downstream", latency=20)
    rig = rig_through(server, proxy, "lag20", tmp_path / "lag20.npz")
    try:
        with server.client() as client:
            wait_online(client, "lag20")
            sid = start_session(client, teleport_session("lag20", 2, T=200, eval_every=100))
            paused = wait_status(client, sid, ("paused", "finished", "failed"), 60)
            assert paused["status"] == "paused" and paused["paused_by"] == "rig", paused
            assert "actions late by the rig's count" in paused["error"] and "> 15%" in paused["error"], paused
            client.post(f"/api/sessions/{sid}/stop")
    finally:
        end(rig)
