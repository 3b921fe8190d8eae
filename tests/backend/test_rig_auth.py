"""Issue 25, point 1: only the lab commands a rig and only real rigs feed it — on the embedded default (the
lab's own router with its generated logins and access control). An outsider's Zenoh client, in a process of
its own, tries what the issue found it could do: without a login, and with another rig's login. (The compose
arrangement's router: tests/backend/test_deploy.py.)"""

from __future__ import annotations

import json
import stat
import subprocess
import sys
from pathlib import Path
from typing import Any

from backend.zenoh_auth import LAB_USER, dictionary_path, read_dictionary
from tests.backend.rig_support import (
    Probe,
    end,
    login_env,
    start_rig,
    start_session,
    teleport_session,
    wait_online,
)
from tests.conftest import REPO, LabServer
from tests.polling import wait_status, wait_trajectories


def attack(server: LabServer, rig_id: str, env: dict[str, str]) -> dict[str, Any]:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.backend.fakes.probes",
            "attack",
            f"tcp/127.0.0.1:{server.zenoh_port}",
            rig_id,
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
        env=env,
    )
    assert out.returncode == 0, out.stderr
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def test_the_lab_generates_private_logins_and_refuses_a_link_without_one(
    lab_server: LabServer, tmp_path: Path
) -> None:
    path = dictionary_path(lab_server.data_dir)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    users = read_dictionary(path)
    assert LAB_USER in users and "attacked1" in users and len(users[LAB_USER]) >= 32
    with lab_server.client() as client:
        assert client.get("/api/health").json()["zenoh"]["authenticated"] is True
    assert attack(lab_server, "attacked1", login_env(None, None))["connected"] is False
    wrong = tmp_path / "wrong.credentials"
    wrong.write_text(f"{LAB_USER}:not-the-password\n")
    assert (
        attack(lab_server, "attacked1", {**login_env(None, None), "ERLAB_ZENOH_CREDENTIALS": str(wrong)})[
            "connected"
        ]
        is False
    )


def test_another_rig_can_neither_command_a_rig_nor_speak_for_it_nor_pose_as_one(
    lab_server: LabServer,
) -> None:
    """An admitted rig (twin1's login) attacks rig attacked1: during a session (a state with the largest
    counter paused sessions before, a forged camera frame reached dashboards) and after its emergency stop
    (re-armed and driven before). Nothing gets through, and a rig posed under a new id is never listed."""
    server = lab_server
    rig = start_rig(server, "pendulum", "attacked1")
    probe = Probe(server)
    try:
        probe.watch("attacked1")
        seen_frames: list[bytes] = []
        probe._subs.append(
            probe.session.declare_subscriber(
                "erlab/rigs/attacked1/camera", lambda s: seen_frames.append(s.payload.to_bytes())
            )
        )
        with server.client() as client:
            wait_online(client, "attacked1")
            sid = start_session(client, teleport_session("attacked1", 3, T=200, eval_every=100))
            wait_trajectories(client, sid, 1, 60)
            during = attack(server, "attacked1", login_env(server, "twin1"))
            assert during["connected"] is True and all(not a for a in during["answers"].values()), during
            done = wait_status(client, sid, ("finished", "failed", "paused"), 120)
            assert done["status"] == "finished", done  # never paused by the forged state
            events = client.get(f"/api/sessions/{sid}/events").json()
            assert not [e for e in events if (e["data"] or {}).get("status") == "paused"], events
            assert client.get("/api/rigs/attacked-posed").status_code == 404
            assert max(m.k for _, m in probe.seen("attacked1")) < 2**63 and not seen_frames

            assert client.post("/api/rigs/attacked1/safe").json()["stop_acknowledged"] is True
            after = attack(server, "attacked1", login_env(server, "twin1"))
            assert all(not a for a in after["answers"].values()), after
            status = probe.status("attacked1")
            assert status["latched"] is True and status["mode"] == "safe", status
            assert status["actions_while_latched"] == 0
    finally:
        probe.close()
        end(rig)
