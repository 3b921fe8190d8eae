"""Fixtures shared by the suite: a real lab server on a free loopback port."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


TOKEN = "test-token-not-secret"

TEST_RIGS = (
    *("arm1", "back1", "broken1", "busy1", "dup1", "estop1", "fake1", "good1", "keeper1", "late1"),
    *("old1", "pend1", "pend2", "pend3", "phys1", "refuse1", "stall1", "stop1", "truth1", "wd1", "wd2"),
    *("uikeeper", "uinolatch", "uirig", "uirig2", "twin1", "twin2", "twin3", "attacked1"),
    *("lat1", "part1", "reset1", "drop1", "jump1", "lag20", "docrig1"),
    *("stop-trial", "stop-drive", "stop-evaluation", "stop-stage", "stop-fqi"),
    *("liar-ts", "liar-watchdog", "liar-spec", "liar-name", "somebody-else", "liar-early-watchdog"),
    *("cartrig1",),
)
"""The rig ids the suite's servers admit: their router reads its users at start (backend/zenoh_auth.py), so a
test's rig id is listed here."""


@dataclass
class LabServer:
    url: str
    data_dir: Path
    process: subprocess.Popen[bytes]
    log: Path
    token: str = TOKEN
    zenoh_port: int = 0
    viewer_port: int = 0
    """viser's own port (loopback; the lab relays to it)."""

    def login(self, user: str) -> Path:
        """The credentials file a rig (its id) or the lab ("lab") logs in to this server's router with."""
        from backend.zenoh_auth import LAB_USER, lab_credential, rig_credentials_path, zenoh_dir

        if user == LAB_USER:
            path = zenoh_dir(self.data_dir) / "lab.credentials"
            path.write_text(lab_credential(self.data_dir).line() + "\n")
            path.chmod(0o600)
            return path
        path = rig_credentials_path(self.data_dir, user)
        assert path.is_file(), f"rig {user!r} is not admitted: add it to tests.conftest.TEST_RIGS"
        return path

    def client(self, **kwargs: object) -> httpx.Client:
        """An HTTP client that presents the token."""
        return httpx.Client(
            base_url=self.url, headers={"Authorization": f"Bearer {self.token}"}, timeout=30, **kwargs
        )  # type: ignore[arg-type]

    @property
    def ws_url(self) -> str:
        return self.url.replace("http://", "ws://")


def start_server(
    data_dir: Path,
    *,
    extra_env: dict[str, str] | None = None,
    port: int | None = None,
    startup_timeout: float = 30,
    rigs: tuple[str, ...] = TEST_RIGS,
) -> LabServer:
    """A lab server on a free loopback port, once its health route answers (``startup_timeout`` seconds
    at most: joining a Ray cluster as its client takes longer than the rest of a start)."""
    port = port or free_port()
    data_dir.mkdir(parents=True, exist_ok=True)
    from backend.zenoh_auth import add_rig

    for rig_id in rigs:
        add_rig(data_dir, rig_id)
    log = data_dir / "server.log"
    zenoh_port = free_port()
    env = {
        **os.environ,
        "ERLAB_DATA_DIR": str(data_dir),
        "ERLAB_TOKEN": TOKEN,
        "ERLAB_ZENOH_LISTEN": f"tcp/127.0.0.1:{zenoh_port}",
        "ERLAB_VIEWER_PORT": str(free_port()),
        # the suite's own load on this 2-core VM misses up to 8% of a 200 Hz rig's deadlines (measured: 6.0,
        # 7.9, 8.0% in one run), which paused sessions the tests did not mean to pause; the lab's default
        # is 5%, and the deadline test's rig misses 25%
        "ERLAB_RIG_MISSED_LIMIT": "0.15",
        **(extra_env or {}),
    }
    process = subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "serve", "--port", str(port)],
        cwd=REPO,
        env=env,
        stdout=log.open("ab"),
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + startup_timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"server exited with {process.returncode}:\n{log.read_text()}")
        try:
            if httpx.get(f"{url}/api/health", timeout=1).status_code == 200:
                return LabServer(
                    url=url,
                    data_dir=data_dir,
                    process=process,
                    log=log,
                    zenoh_port=zenoh_port,
                    viewer_port=int(env["ERLAB_VIEWER_PORT"]),
                )
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    process.kill()
    raise RuntimeError(f"server did not answer within {startup_timeout} s:\n{log.read_text()}")


def stop_server(server: LabServer) -> None:
    server.process.terminate()
    try:
        server.process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        server.process.kill()
        server.process.wait()


@pytest.fixture(scope="session")
def lab_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    server = start_server(tmp_path_factory.mktemp("lab"))
    yield server
    stop_server(server)


SUITE_BUDGET_SECONDS = 15 * 60
"""What `make test`'s pytest may take on 2 cores (issue 42): said at the end of a whole run, never failed on
(a noisy machine must not block a landing)."""


def pytest_sessionstart(session: pytest.Session) -> None:
    session.config.stash[_STARTED] = time.monotonic()


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter, config: pytest.Config) -> None:
    started = config.stash.get(_STARTED, None)
    if started is None or len(terminalreporter.stats.get("passed", [])) < 200:
        return  # a part of the suite: its time says nothing of the budget
    spent = time.monotonic() - started
    over = spent - SUITE_BUDGET_SECONDS
    terminalreporter.write_line(
        f"suite time {spent / 60:.1f} min: {abs(over) / 60:.1f} min {'over' if over > 0 else 'under'} "
        f"its {SUITE_BUDGET_SECONDS // 60}-minute budget"
    )


_STARTED = pytest.StashKey[float]()
