"""Real plants over Zenoh: rig processes and the lab in separate processes, on loopback only."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from backend.rigs import protocol as p
from backend.zenoh_auth import LAB_USER
from tests.backend.rig_support import end, login_env, start_fake, start_rig, teleport_session, wait_online
from tests.conftest import REPO, LabServer, start_server, stop_server
from tests.polling import poll_until, wait_status, wait_trajectories


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("rigs"), extra_env={"ERLAB_RIG_TIMEOUT": "1.0"})
    yield srv
    stop_server(srv)


def test_protocol_round_trips_and_refuses_malformed_messages() -> None:
    data = p.encode_state(7, 1.5, np.array([0.1, -2.0]), p.FLAG_TRIAL_ENDED, "caught")
    msg = p.decode_state(data, 2)
    assert (msg.k, msg.rig_time, msg.state.tolist(), msg.outcome) == (7, 1.5, [0.1, -2.0], "caught")
    assert len(data) == p.STATE_HEADER.size + p.INSTANCE_FIELD.size + 16 + 2 == 49  # v3; no applied action
    with pytest.raises(p.ProtocolError, match="version 9"):
        p.decode_state(data[:0] + (9).to_bytes(2, "little") + data[2:], 2)
    with pytest.raises(p.ProtocolError, match="expected 4"):
        p.decode_state(data, 4)
    with pytest.raises(p.ProtocolError, match="shorter"):
        p.decode_state(data[:10])
    with pytest.raises(p.ProtocolError, match="NaN"):
        p.decode_state(p.encode_state(1, 0.0, np.array([np.nan, 0.0])), 2)
    k, u, flags = p.decode_action(p.encode_action(5, np.array([3.0]), p.ACTION_DRIVE), 1)
    assert (k, u.tolist(), flags) == (5, [3.0], p.ACTION_DRIVE)
    k, u, flags = p.decode_action(p.encode_action(6, np.array([1.0]), version=1), 1)  # a v1 rig's layout
    assert (k, u.tolist(), flags) == (6, [1.0], 0)
    # version 3 states and actions carry the rig's instance; version 2 and 3 states the applied action;
    # version 1 states none
    v3 = p.decode_state(
        p.encode_state(3, 0.1, np.zeros(2), applied=np.array([-3.0]), instance=2**64 - 1), 2, 1
    )
    assert (
        v3.applied is not None
        and v3.applied.tolist() == [-3.0]
        and (v3.version, v3.instance) == (3, 2**64 - 1)
    )
    assert p.state_instance(p.encode_state(3, 0.1, np.zeros(2), instance=42)) == 42
    action = p.encode_action(8, np.array([-1.0]), p.ACTION_EVALUATION, instance=7)
    assert p.decode_action(action, 1)[0] == 8 and p.action_instance(action) == 7 and len(action) == 30
    with pytest.raises(p.ProtocolError, match="shorter"):
        p.decode_action(action[:15], 1)
    v2 = p.decode_state(p.encode_state(3, 0.1, np.zeros(2), applied=np.array([-3.0]), version=2), 2, 1)
    assert v2.applied is not None and v2.applied.tolist() == [-3.0] and (v2.version, v2.instance) == (2, None)
    assert p.state_instance(p.encode_state(3, 0.1, np.zeros(2), version=2)) is None
    assert p.action_instance(p.encode_action(8, np.array([-1.0]), version=2)) is None
    assert p.parse_instance("00000000000000ff") == 255 and p.parse_instance("FF") is None
    v1 = p.decode_state(p.encode_state(3, 0.1, np.zeros(2), version=1), 2, 1)
    assert v1.applied is None and v1.version == 1
    with pytest.raises(p.ProtocolError, match="NaN"):
        p.decode_state(p.encode_state(1, 0.0, np.zeros(2), applied=np.array([np.inf])), 2, 1)
    with pytest.raises(ValueError, match="rig id"):
        p.keys("a/b")


def test_oversized_states_and_frames_that_are_not_jpegs_are_refused_unread() -> None:
    """Issue 25, point 5: what a stranger can push at the lab is bounded before it is read."""
    from backend.frames import jpeg_bytes

    big = p.encode_state(1, 0.0, np.zeros(600))
    assert len(big) > p.MAX_STATE_BYTES
    with pytest.raises(p.ProtocolError, match="more than 4096"):
        p.decode_state(big)
    jpeg = jpeg_bytes(np.zeros((12, 16, 3), np.uint8))
    assert p.decode_camera(p.encode_camera(3, 0.5, jpeg))[2] == jpeg
    with pytest.raises(p.ProtocolError, match="not a JPEG"):
        p.decode_camera(p.encode_camera(3, 0.5, bytes(range(256)) * 8))
    with pytest.raises(p.ProtocolError, match="more than"):
        p.decode_camera(p.encode_camera(3, 0.5, jpeg[:3] + bytes(2 * 1024 * 1024) + jpeg[-2:]))


def test_a_realtime_pendulum_session_runs_with_timing_statistics(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "pend1", "--friction", "0.0005", "--noise", "0.001")
    try:
        with server.client() as client:
            listed = wait_online(client, "pend1")
            assert listed is not None and listed["name"] == "pendulum" and listed["protocol"] == 3
            body = teleport_session("pend1", 3, T=100, eval_every=3)
            created = client.post("/api/sessions", json=body)
            assert created.status_code == 201, created.text
            sid = created.json()["id"]
            assert created.json()["source"] == "rig:pend1"
            client.post(f"/api/sessions/{sid}/start")
            done = wait_status(client, sid, ("finished", "failed", "paused"), timeout=180)
            assert done["status"] == "finished", done
            traj = client.get(f"/api/sessions/{sid}/trajectories/2").json()
            timing = traj["timing"]
            assert timing["samples"] == 100
            # loose bounds: this is a shared 2-core VM; benchmarks/realtime.py measures the real figures
            assert timing["latency_ms_p50"] < 5.0 and 4.0 < timing["period_ms_mean"] < 20.0
            assert "missed_deadlines" in timing and "jitter_ms_max" in timing and "rig_overruns" in timing
            curve = client.get(f"/api/sessions/{sid}/curve").json()
            assert [c["l"] for c in curve] == [0, 3]
            # the evaluation rollouts ran on the rig in real time too: one timing record per start state
            evaluations = client.get(f"/api/sessions/{sid}/evaluations").json()
            assert [len(e["timing"]) for e in evaluations] == [4, 4]  # the real-system X0
            assert all(t["samples"] > 0 and "missed_deadlines" in t for e in evaluations for t in e["timing"])
            # protocol 2: every stored action is the rig's word on what it applied
            meta = client.get(f"/api/sessions/{sid}/trajectories").json()
            assert {t["action_source"] for t in meta} == {"applied"} and all(t["learned_from"] for t in meta)
    finally:
        rig.terminate()
        rig.wait(10)


def test_an_offline_or_mismatched_rig_is_refused(server: LabServer) -> None:
    with server.client() as client:
        r = client.post(
            "/api/sessions",
            json={"plant": "pendulum", "algorithm": "er-q-samples", "source": {"rig": "nosuch"}},
        )
        assert r.status_code == 422 and "not online" in r.json()["detail"][0]["msg"]
        rig = start_rig(server, "manipulator", "arm1")
        try:
            wait_online(client, "arm1")
            r = client.post(
                "/api/sessions",
                json={"plant": "pendulum", "algorithm": "er-q-samples", "source": {"rig": "arm1"}},
            )
            assert r.status_code == 422 and "is a manipulator" in r.json()["detail"][0]["msg"]
        finally:
            rig.terminate()
            rig.wait(10)
        wait_online(client, "arm1", online=False)  # a clean exit removes the token at once


def test_the_rig_killed_mid_trial_pauses_the_session_and_it_resumes(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "pend2")
    with server.client() as client:
        wait_online(client, "pend2")
        body = teleport_session("pend2", 8, T=200, eval_every=100)
        sid = client.post("/api/sessions", json=body).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 2, timeout=120)

        def mid_trial() -> bool:
            last = client.get("/api/rigs/pend2").json()["last_state"]
            return bool(last and last["flags"] & p.FLAG_TRIAL_RUNNING)

        poll_until(mid_trial, 30, "rig pend2 in the middle of a trial")  # the kill must cut one
        rig.send_signal(signal.SIGKILL)
        killed_at = time.monotonic()
        rig.wait()
        paused = wait_status(client, sid, ("paused", "failed"), timeout=10)
        assert paused["status"] == "paused" and "rig pend2 offline" in paused["error"]
        assert time.monotonic() - killed_at < 2.0  # the issue: paused within 2 s
        kept = paused["progress"]["trajectories"]
        assert (
            kept >= 2 and paused["progress"]["samples"] == 200 * kept
        )  # committed trials intact, the cut one not stored
        rig = start_rig(server, "pendulum", "pend2")
        try:
            # back and idle: the session resumes by itself (docs/rig-protocol.md, "Offline and back")
            wait_status(client, sid, ("queued", "running", "finished"), timeout=30)
            done = wait_status(client, sid, ("finished", "failed", "paused"), timeout=180)
            assert done["status"] == "finished", done
            assert done["progress"]["trajectories"] == 8
        finally:
            rig.terminate()
            rig.wait(10)


def probe(server: LabServer, kind: str, rig_id: str, *args: str) -> Any:
    """The JSON line a probe of tests/backend/fakes/probes.py printed last."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.backend.fakes.probes",
            kind,
            f"tcp/127.0.0.1:{server.zenoh_port}",
            rig_id,
            *args,
        ],
        capture_output=True,
        timeout=60,
        text=True,
        cwd=REPO,
        env=login_env(server, LAB_USER),
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_rig_speaking_another_protocol_version_is_refused_clearly(server: LabServer) -> None:
    """Checked with the rest of its info: the rig is listed invalid with the reason, and a session on it
    is refused at creation (no worker starts to find out)."""
    fake = start_fake(server, "protocol99", "fake1")
    try:
        with server.client() as client:
            listed = poll_until(
                lambda: (
                    (r := client.get("/api/rigs/fake1")).status_code == 200
                    and r.json()["problem"]
                    and r.json()
                ),
                20,
                "the rig listed with its problem",
                0.2,
            )
            assert listed["valid"] is False and "protocol version 99" in listed["problem"]
            body = {"plant": "pendulum", "algorithm": "er-q-samples", "source": {"rig": "fake1"}}
            refused = client.post("/api/sessions", json=body)
            assert refused.status_code == 422 and "speaks protocol version 99" in refused.text
            assert client.get("/api/health").json()["status"] == "ok"  # nothing crashed
    finally:
        end(fake)


def test_the_watchdog_drives_the_rig_safe_when_the_lab_stops_answering(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "wd1", "--watchdog", "10")
    try:
        with server.client() as client:
            wait_online(client, "wd1")
        flags = probe(server, "watchdog", "wd1")
        running = [f for f in flags if f & p.FLAG_TRIAL_RUNNING]
        safe_after = [f for f in flags if f & p.FLAG_WATCHDOG]
        assert running, "the rig never ran the trial"
        assert safe_after, "the watchdog never fired"
        # after the watchdog, the rig stays safe
        last_running = max(i for i, f in enumerate(flags) if f & p.FLAG_TRIAL_RUNNING)
        assert all(f & p.FLAG_SAFE for f in flags[last_running + 1 :])
    finally:
        rig.terminate()
        rig.wait(10)


def test_goalkeeper_rig_streams_camera_frames(server: LabServer) -> None:
    """The rig's camera messages; a session on a goalkeeper rig, its outcomes and its frames on the page are
    tests/frontend/test_session_panels_browser.py's."""
    rig = start_rig(server, "goalkeeper", "keeper1")
    try:
        with server.client() as client:
            wait_online(client, "keeper1")
            # ten JPEG frames; their rate (up to 25/s) follows the host's load, so it is not asserted
            count, magic = probe(server, "camera", "keeper1", "10")
            assert count >= 10 and magic == "ffd8"
    finally:
        rig.terminate()
        rig.wait(10)


def test_a_stalled_rig_pauses_emulated_time_instead_of_bursting(server: LabServer) -> None:
    """SIGSTOP freezes the rig as a host descheduling its vCPU does: after it, the rig flags the stall and
    resumes its schedule from there, with no back-to-back samples to catch up."""
    rig = start_rig(server, "pendulum", "stall1")
    try:
        with server.client() as client:
            wait_online(client, "stall1")
        recorder = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "tests.backend.fakes.probes",
                "states",
                f"tcp/127.0.0.1:{server.zenoh_port}",
                "stall1",
                "2.0",
            ],
            stdout=subprocess.PIPE,
            text=True,
            cwd=REPO,
            env=login_env(server, LAB_USER),
        )
        assert recorder.stdout is not None and recorder.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        rig.send_signal(signal.SIGSTOP)
        time.sleep(0.1)
        rig.send_signal(signal.SIGCONT)
        seen = json.loads(recorder.communicate(timeout=30)[0].strip().splitlines()[-1])
        ks = [k for k, _, _ in seen]
        assert ks == list(range(ks[0], ks[0] + len(ks))), "a state was lost"
        stalled = [i for i, (_, _, flags) in enumerate(seen) if flags & p.FLAG_RIG_OVERRUN]
        assert stalled, "the stall was not flagged"
        gap = max(range(1, len(seen)), key=lambda i: seen[i][1] - seen[i - 1][1])
        assert seen[gap][1] - seen[gap - 1][1] > 0.08 and gap in stalled
        # a burst would deliver the ~20 missed ticks at once; on schedule, 20 ms hold about 4 (arrival
        # jitter on this machine allowed for)
        burst = [t for _, t, _ in seen[gap:] if t - seen[gap][1] <= 0.020]
        assert len(burst) <= 8, [round(1000 * (t - seen[gap][1]), 1) for t in burst]
    finally:
        rig.terminate()
        rig.wait(10)


def test_stop_puts_the_rig_in_safe_mode_at_once(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "pend3")
    try:
        with server.client() as client:
            wait_online(client, "pend3")
            body = teleport_session("pend3", 50, eval_every=100)
            sid = client.post("/api/sessions", json=body).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            wait_trajectories(client, sid, 1)
            assert client.post(f"/api/sessions/{sid}/stop").status_code == 200
            assert wait_status(client, sid, ("stopped",), timeout=30)["status"] == "stopped"
        assert probe(server, "status", "pend3")["mode"] == "safe"
    finally:
        rig.terminate()
        rig.wait(10)
