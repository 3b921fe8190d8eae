"""schemathesis (pinned in uv.lock) against the real OpenAPI document of a real server: every operation,
every check, a bounded number of cases each, state-changing operations included (sessions it creates and
starts run in the one worker of this server, which ends with it). It must find nothing.

``positive_data_acceptance`` is narrowed in tests/backend/schemathesis.toml to the five operations whose
validity depends on another field or on the lab's state (a rig online, the plant's state size, the
algorithm's hyperparameters), each with its reason there; everywhere else it applies, as do
``ensure_resource_availability`` and the rest (issue 26: a session with no snapshot yet is 409, declared)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import start_server, stop_server

ST = Path(sys.executable).parent / "st"
CONFIG = Path(__file__).with_name("schemathesis.toml")
"""Where a check is narrowed to the operations it cannot apply to, each with its reason."""


def test_schemathesis_finds_no_failure(tmp_path_factory: pytest.TempPathFactory) -> None:
    assert ST.exists(), "run `make test`: it installs schemathesis from uv.lock"
    srv = start_server(tmp_path_factory.mktemp("fuzz"), extra_env={"ERLAB_WORKERS": "1"})
    try:
        out = subprocess.run(
            [
                str(ST),
                "--config-file",
                str(CONFIG),
                "run",
                f"{srv.url}/openapi.json",
                "-H",
                f"Authorization: Bearer {srv.token}",
                "--max-examples",
                "30",
                "--workers",
                "1",
                "--seed",
                "1",
                "--generation-database",
                "none",
                "--no-color",
            ],
            cwd=tmp_path_factory.mktemp("fuzz-report"),
            capture_output=True,
            text=True,
            timeout=600,
        )
        summary = out.stdout[out.stdout.find("SUMMARY") :]
        assert out.returncode == 0 and "passed" in summary and "failure" not in summary, out.stdout[-6000:]
        assert srv.process.poll() is None  # the server is still up after it all
    finally:
        stop_server(srv)
