"""What the rig tests share: rig processes on the lab's Zenoh endpoint, a Zenoh peer of the test's own to
ask a rig for its status and watch its states, and waiting for conditions instead of sleeping."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import zenoh

from backend.rigs import protocol as p
from backend.rigs.emulated import serve_command
from backend.zenoh_auth import LAB_USER, read_credentials
from tests.conftest import REPO, LabServer
from tests.polling import poll_until


def start_rig(server: LabServer, plant: str, rig_id: str, *extra: str) -> subprocess.Popen[bytes]:
    """An emulated rig logged in to the server's router as itself (``extra`` may move its endpoint)."""
    return subprocess.Popen(
        serve_command(
            plant,
            rig_id,
            f"tcp/127.0.0.1:{server.zenoh_port}",
            "--credentials",
            str(server.login(rig_id)),
            *extra,
        ),
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def login_env(server: LabServer | None, user: str | None) -> dict[str, str]:
    """The environment of a fake or probe process that logs in as ``user`` (none: as nobody)."""
    env = dict(os.environ)
    env.pop("ERLAB_ZENOH_CREDENTIALS", None)
    if server is not None and user is not None:
        env["ERLAB_ZENOH_CREDENTIALS"] = str(server.login(user))
    return env


def start_fake(
    server: LabServer,
    kind: str,
    rig_id: str,
    endpoint: str | None = None,
    *,
    login: str | bool | None = True,
    record: Path | None = None,
) -> subprocess.Popen[bytes]:
    """A misbehaving rig of tests/backend/fakes/rigs.py, once it says it is ready; logged in as the rig
    (``login=True``), as another user, or as nobody (``None``)."""
    user = rig_id if login is True else login if isinstance(login, str) else None
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tests.backend.fakes.rigs",
            kind,
            rig_id,
            endpoint or f"tcp/127.0.0.1:{server.zenoh_port}",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        env={**login_env(server, user), **({} if record is None else {"ERLAB_FAKE_RECORD": str(record)})},
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
    return proc


def end(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def rig_listed(client: httpx.Client, rig_id: str) -> dict[str, Any] | None:
    r = client.get(f"/api/rigs/{rig_id}")
    return r.json() if r.status_code == 200 else None


def check_against_the_rigs_record(client: httpx.Client, sid: int, record: Path, ts: float) -> dict[str, int]:
    """Issue 27's measure: every stored transition that is learned from (its trial learned from, the sample
    not marked broken) is, in the rig's own record, a state x_k, the action the rig applied over [k, k+1) and
    the very next state it sampled, one period later by its clock. Returns the counts of learned and of
    broken transitions."""
    samples = client.get(f"/api/sessions/{sid}/samples", params={"limit": 100_000}).json()["samples"]
    learned_from = {t["l"]: t["learned_from"] for t in client.get(f"/api/sessions/{sid}/trajectories").json()}
    rec = np.load(record)
    row_of = {tuple(s): i for i, s in enumerate(rec["state"].tolist())}
    learned = broken = 0
    for x, u, x_next, l, is_broken in zip(
        samples["x"], samples["u"], samples["x_next"], samples["l"], samples["broken"], strict=True
    ):
        if is_broken:
            broken += 1
            continue
        if not learned_from[l]:
            continue
        i = row_of[tuple(x)]
        assert rec["state"][i + 1].tolist() == x_next, f"x_next is not the rig's next state after row {i}"
        assert rec["applied"][i + 1].tolist() == u, f"u is not what the rig applied over row {i}'s period"
        period = rec["rig_time"][i + 1] - rec["rig_time"][i]
        assert abs(period - ts) <= 0.5 * ts, f"row {i}: a period of {1000 * period:.2f} ms"
        learned += 1
    return {"learned": learned, "broken": broken}


def wait_online(
    client: httpx.Client, rig_id: str, online: bool = True, timeout: float = 30
) -> dict[str, Any] | None:
    """Wait until the rig is listed (with its info) as online, or gone."""

    def check() -> dict[str, Any] | bool | None:
        rigs = {r["rig"]: r for r in client.get("/api/plants").json() if r["kind"] == "rig"}
        if (rig_id in rigs) == online:
            return rigs.get(rig_id) or True
        return None

    found = poll_until(check, timeout, f"rig {rig_id} {'online' if online else 'offline'}", 0.1)
    return found if isinstance(found, dict) else None


def teleport_session(rig_id: str, trajectories: int, **params: int) -> dict[str, Any]:
    """The body of an ER-Q session on a pendulum rig that places each start state ("teleport")."""
    return {
        "plant": "pendulum",
        "algorithm": "er-q-samples",
        "trajectories": trajectories,
        "params": params,
        "source": {"rig": rig_id, "teleport": True},
    }


class Probe:
    """The test's own Zenoh client of the lab's router, logged in as the lab: a rig's control status, and the states it publishes."""

    def __init__(self, server: LabServer) -> None:
        login = read_credentials(server.login(LAB_USER))  # it commands rigs: only the lab may
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{server.zenoh_port}"]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(login.user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(login.password))
        self.session = zenoh.open(conf)
        self._lock = threading.Lock()
        self.states: dict[str, list[tuple[float, p.StateMessage]]] = {}
        self._subs: list[Any] = []

    def status(self, rig_id: str, timeout: float = 3.0) -> dict[str, Any]:
        for reply in self.session.get(
            p.keys(rig_id)["control"], payload=p.encode_json({"cmd": "status"}), timeout=timeout
        ):
            if reply.ok is not None:
                answer: dict[str, Any] = p.decode_json(reply.ok.payload.to_bytes())
                return answer
        raise AssertionError(f"rig {rig_id} did not answer status")

    def command(self, rig_id: str, cmd: str, **args: Any) -> tuple[bool, str]:
        for reply in self.session.get(
            p.keys(rig_id)["control"], payload=p.encode_json({"cmd": cmd, **args}), timeout=3.0
        ):
            if reply.ok is not None:
                return True, reply.ok.payload.to_bytes().decode()
            assert reply.err is not None
            return False, reply.err.payload.to_bytes().decode()
        raise AssertionError(f"rig {rig_id} did not answer {cmd}")

    def watch(self, rig_id: str) -> None:
        """Record every state the rig publishes from now on, with the local arrival time."""
        self.states[rig_id] = []

        def on_state(sample: zenoh.Sample) -> None:
            msg = p.decode_state(sample.payload.to_bytes())
            with self._lock:
                self.states[rig_id].append((time.monotonic(), msg))

        self._subs.append(self.session.declare_subscriber(p.keys(rig_id)["state"], on_state))

    def seen(self, rig_id: str) -> list[tuple[float, p.StateMessage]]:
        with self._lock:
            return list(self.states.get(rig_id, []))

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()


def create_session(client: httpx.Client, body: dict[str, Any]) -> int:
    """Create a session; its id."""
    created = client.post("/api/sessions", json=body)
    assert created.status_code == 201, created.text
    return int(created.json()["id"])


def start_session(client: httpx.Client, body: dict[str, Any]) -> int:
    """Create a session and start it; its id."""
    sid = create_session(client, body)
    assert client.post(f"/api/sessions/{sid}/start").status_code == 200
    return sid
