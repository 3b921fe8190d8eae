"""docker-compose.yml's arrangement, run without Docker (no engine here): a Zenoh router loading
deploy/zenoh-router.json5 and deploy/zenoh-credentials.txt, the lab with the compose file's environment, and
an emulated rig with the compose file's command — separate processes on loopback, only the endpoints moved
there. Then the router's access control is checked against forged messages."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from importlib.metadata import version
from typing import Any

import pytest
import yaml

from backend.cli import build_parser
from tests.backend.test_rigs import teleport_session, wait_online, wait_status
from tests.conftest import REPO, LabServer, free_port, start_server, stop_server

COMPOSE: dict[str, Any] = yaml.safe_load((REPO / "docker-compose.yml").read_text())
CREDENTIALS = dict(
    line.split(":", 1) for line in (REPO / "deploy" / "zenoh-credentials.txt").read_text().split()
)

ROUTER = """
import json, sys, zenoh
conf = zenoh.Config.from_file(sys.argv[1])
conf.insert_json5("listen/endpoints", json.dumps([sys.argv[2]]))
conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(sys.argv[3]))
s = zenoh.open(conf)
print("ready", flush=True)
sys.stdin.read()  # until the test closes it
s.close()
"""


@dataclass
class Deployment:
    endpoint: str
    lab: LabServer
    router: subprocess.Popen[str]


def moved(value: str, endpoint: str) -> str:
    return endpoint if value == "tcp/zenoh:7447" else value


def test_the_compose_file_is_consistent() -> None:
    services = COMPOSE["services"]
    assert {"zenoh", "lab", "rig-pendulum", "rig-goalkeeper"} <= set(services)
    images = [s["image"] for s in services.values() if "image" in s]
    assert images and all(":" in i and not i.endswith(":latest") for i in images)  # pinned
    zenoh_image = services["zenoh"]["image"]
    assert zenoh_image == f"eclipse/zenoh:{version('eclipse-zenoh')}"  # the router matches the Python wheel
    for name in ("lab", "rig-pendulum", "rig-goalkeeper"):
        assert "zenoh" in services[name]["depends_on"]
        command = services[name]["command"]
        assert command[0] == "erlab"
        # the whole command line parses with the CLI's own parser (argparse exits on a bad one)
        args = build_parser().parse_args(command[1:])
        assert callable(args.handler), command
    for mount in services["zenoh"]["volumes"]:
        assert (REPO / mount.split(":")[0]).is_file(), mount
    # every rig logs in as a user of the credentials file, under its own id (the access-control subject)
    for name in ("rig-pendulum", "rig-goalkeeper"):
        command = services[name]["command"]
        user = command[command.index("--user") + 1]
        assert user == command[command.index("--id") + 1] == name
        assert services[name]["environment"]["ERLAB_ZENOH_PASSWORD"] == CREDENTIALS[user]
    lab_env = services["lab"]["environment"]
    assert lab_env["ERLAB_ZENOH_PASSWORD"] == CREDENTIALS[lab_env["ERLAB_ZENOH_USER"]]


@pytest.fixture(scope="module")
def deployment(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Deployment]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen(
        [
            sys.executable,
            "-c",
            ROUTER,
            str(REPO / "deploy" / "zenoh-router.json5"),
            endpoint,
            str(REPO / "deploy" / "zenoh-credentials.txt"),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert router.stdout is not None and router.stdout.readline().strip() == "ready"
    env = {k: moved(str(v), endpoint) for k, v in COMPOSE["services"]["lab"]["environment"].items()}
    env.pop("ERLAB_DATA_DIR")  # the test's own folder
    lab = start_server(tmp_path_factory.mktemp("deploy"), extra_env=env)
    yield Deployment(endpoint, lab, router)
    stop_server(lab)
    router.communicate("", timeout=10)


def compose_rig(deployment: Deployment, name: str) -> tuple[list[str], dict[str, str]]:
    """A rig service's command line (endpoint moved to loopback) and its environment."""
    service = COMPOSE["services"][name]
    command = [moved(w, deployment.endpoint) for w in service["command"]]
    return [sys.executable, "-m", "backend.cli", *command[1:]], {**os.environ, **service["environment"]}


def start_compose_rig(deployment: Deployment, name: str) -> subprocess.Popen[bytes]:
    command, env = compose_rig(deployment, name)
    return subprocess.Popen(command, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_the_compose_arrangement_runs_a_realtime_session(deployment: Deployment) -> None:
    rig = start_compose_rig(deployment, "rig-pendulum")
    try:
        with deployment.lab.client() as client:
            assert client.get("/api/health").json()["zenoh"]["state"] == "open"
            listed = wait_online(client, "rig-pendulum")  # liveliness through the router's ACL
            assert listed is not None and listed["name"] == "pendulum"
            created = client.post(
                "/api/sessions", json=teleport_session("rig-pendulum", 2, T=100, eval_every=2)
            )
            assert created.status_code == 201, created.text
            sid = created.json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            done = wait_status(client, sid, ("finished", "failed", "paused"), timeout=120)
            assert done["status"] == "finished", (done["error"], done)
            timing = client.get(f"/api/sessions/{sid}/trajectories/2").json()["timing"]
            assert timing["samples"] == 100
    finally:
        rig.terminate()
        rig.wait(10)


ACL_PROBE = """
import json, sys, time, zenoh

def open_as(user, password):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
    if user:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return zenoh.open(conf)

creds = json.loads(sys.argv[2])
lab = open_as("lab", creds["lab"])
pend = open_as("rig-pendulum", creds["rig-pendulum"])
keeper = open_as("rig-goalkeeper", creds["rig-goalkeeper"])
states, actions = [], []
lab.declare_subscriber("erlab/rigs/**/state", lambda s: states.append(s.payload.to_bytes().decode()))
pend.declare_subscriber("erlab/rigs/rig-pendulum/action", lambda s: actions.append(s.payload.to_bytes().decode()))
pend.declare_queryable("erlab/rigs/rig-pendulum/control", lambda q: q.reply(q.key_expr, b"done"))
time.sleep(1.0)
pend.put("erlab/rigs/rig-pendulum/state", b"own state")
keeper.put("erlab/rigs/rig-pendulum/state", b"forged state")
lab.put("erlab/rigs/rig-pendulum/action", b"lab action")
keeper.put("erlab/rigs/rig-pendulum/action", b"forged action")
def answers(session):
    return [r.ok.payload.to_bytes().decode() for r in session.get("erlab/rigs/rig-pendulum/control", timeout=1.0) if r.ok]
lab_q, keeper_q = answers(lab), answers(keeper)
time.sleep(0.5)
try:
    open_as("lab", "wrong password").close()
    wrong = "connected"
except Exception as exc:
    wrong = "refused"
try:
    open_as(None, None).close()
    anonymous = "connected"
except Exception as exc:
    anonymous = "refused"
print(json.dumps({"states": states, "actions": actions, "lab_query": lab_q, "keeper_query": keeper_q,
                  "wrong_password": wrong, "anonymous": anonymous}))
for s in (lab, pend, keeper):
    s.close()
"""


def test_the_router_lets_a_rig_speak_only_for_itself(deployment: Deployment) -> None:
    out = subprocess.run(
        [sys.executable, "-c", ACL_PROBE, deployment.endpoint, json.dumps(CREDENTIALS)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["states"] == ["own state"]  # the goalkeeper rig cannot publish the pendulum's state
    assert seen["actions"] == ["lab action"]  # nor send it actions
    assert seen["lab_query"] == ["done"] and seen["keeper_query"] == []  # nor command it
    assert seen["wrong_password"] == "refused" and seen["anonymous"] == "refused"


def test_a_rig_with_a_wrong_password_is_refused_clearly(deployment: Deployment) -> None:
    command, env = compose_rig(deployment, "rig-goalkeeper")
    started = time.monotonic()
    out = subprocess.run(
        command,
        cwd=REPO,
        env={**env, "ERLAB_ZENOH_PASSWORD": "not the password"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and time.monotonic() - started < 30
    assert "Unable to connect" in out.stderr or "could not open" in out.stderr, out.stderr
