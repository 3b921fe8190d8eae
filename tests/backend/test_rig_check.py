"""``erlab rig check``: the emulator passes every obligation; a rig that skips the safety ones fails them."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest

from tests.backend.rig_support import end, start_fake, start_rig, wait_online
from tests.conftest import REPO, LabServer, start_server, stop_server


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("rig-check"))
    yield srv
    stop_server(srv)


def check(server: LabServer, rig_id: str) -> tuple[int, dict[str, str]]:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "rig",
            "check",
            "--id",
            rig_id,
            "--connect",
            f"tcp/127.0.0.1:{server.zenoh_port}",
            "--data-dir",
            str(server.data_dir),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    rows = {}
    for line in out.stdout.splitlines():
        for verdict in ("pass", "FAIL"):
            name, sep, _ = line.partition(f"  {verdict}  ")
            if sep:
                rows[name.strip()] = verdict
    return out.returncode, rows


OBLIGATIONS = {
    "info reply",
    "version fields",
    "states while idle",
    "control commands",
    "sampling at Ts",
    "clipping",
    "late actions counted",
    "malformed actions ignored",
    "watchdog",
    "stop latch",
    "instance binding",
    "credentials",
}


def test_the_emulator_passes_the_conformance_check(server: LabServer) -> None:
    rig = start_rig(server, "pendulum", "good1")
    try:
        with server.client() as client:
            wait_online(client, "good1")
        code, rows = check(server, "good1")
        assert set(rows) == OBLIGATIONS and set(rows.values()) == {"pass"}, rows
        assert code == 0
    finally:
        end(rig)


def test_a_rig_without_its_safety_obligations_fails_the_right_lines(server: LabServer) -> None:
    rig = start_fake(server, "broken", "broken1")
    try:
        with server.client() as client:
            wait_online(client, "broken1")
        code, rows = check(server, "broken1")
        assert code == 1
        failed = {name for name, verdict in rows.items() if verdict == "FAIL"}
        # and it applies an action whatever instance it names
        assert failed == {
            "clipping",
            "late actions counted",
            "malformed actions ignored",
            "watchdog",
            "stop latch",
            "instance binding",
        }, rows
    finally:
        end(rig)


def test_a_rig_whose_watchdog_fires_earlier_than_it_declares_fails_the_watchdog_line(
    server: LabServer,
) -> None:
    """Issue 39, point 3: it declared 40 samples and fired after 10; this passed before."""
    rig = start_fake(server, "lying-early-watchdog", "liar-early-watchdog")
    try:
        with server.client() as client:
            wait_online(client, "liar-early-watchdog")
        code, rows = check(server, "liar-early-watchdog")
        assert code == 1 and rows["watchdog"] == "FAIL", rows
        assert {name for name, verdict in rows.items() if verdict == "FAIL"} == {"watchdog"}, rows
    finally:
        end(rig)


def test_the_check_fails_a_router_that_lets_anyone_in(server: LabServer) -> None:
    """The credentials line: the lab's router refuses a link without a login; a router without logins (a
    bare Zenoh router here, in this process) fails it."""
    import zenoh

    from backend.rigs.conformance import check_login
    from tests.conftest import free_port

    assert check_login([f"tcp/127.0.0.1:{server.zenoh_port}"], "good1", "erlab/rigs").passed
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf):
        open_router = check_login([endpoint], "good1", "erlab/rigs")
    assert not open_router.passed and "ACCEPTS" in open_router.detail


def test_a_rig_written_from_the_document_alone_passes_the_check(server: LabServer) -> None:
    """Issue 27: a rig written from docs/rig-protocol.md alone failed the check on the watchdog's applied
    action 3 of 3 times. tests/backend/fakes/doc_rig.py imports nothing of the lab (its byte layouts from the
    document's tables, its loop the document's pseudo-code, its own physics) and passes every line."""
    rig = subprocess.Popen(
        [sys.executable, "-m", "tests.backend.fakes.doc_rig", "docrig1",
         f"tcp/127.0.0.1:{server.zenoh_port}", str(server.login("docrig1"))],
        cwd=REPO, stdout=subprocess.PIPE,
    )  # fmt: skip
    try:
        assert rig.stdout is not None and rig.stdout.readline().strip() == b"ready"
        with server.client() as client:
            wait_online(client, "docrig1")
        code, rows = check(server, "docrig1")
        assert set(rows) == OBLIGATIONS and set(rows.values()) == {"pass"}, rows
        assert code == 0
    finally:
        end(rig)


def test_a_restarted_rig_is_one_rig_and_twins_are_two() -> None:
    """Issue 39, point 3: a rig restarted with a new instance (the old one silent before the new one's first
    state) was a conflict for up to 2 s and a session created then was refused; twins publishing side by
    side are a conflict at once."""
    import time

    from backend.rigs.directory import RigEntry

    now = time.monotonic()
    restarted = RigEntry("rig1", True)
    restarted.first_published, restarted.publishing = {1: now - 1.0, 2: now - 0.2}, {1: now - 0.3, 2: now}
    assert restarted.publishing_now() == 1 and not restarted.conflict
    twins = RigEntry("rig1", True)
    twins.first_published, twins.publishing = {1: now - 1.0, 2: now - 0.5}, {1: now, 2: now - 0.01}
    assert twins.publishing_now() == 2 and twins.conflict
    gone = RigEntry("rig1", True)
    gone.first_published, gone.publishing = {1: now - 9.0, 2: now - 1.0}, {1: now - 5.0, 2: now}
    assert gone.publishing_now() == 1  # an instance silent longer than TWIN_SECONDS is forgotten
