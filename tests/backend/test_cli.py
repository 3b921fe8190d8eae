"""The ``erlab`` command line: help, version, and one error style for user mistakes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from backend import __version__
from storage.schema import SCHEMA_VERSION
from tests.conftest import REPO


def erlab(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "backend.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_subcommands() -> None:
    out = erlab("--help")
    assert out.returncode == 0
    for command in ("serve", "plants", "version"):
        assert command in out.stdout


def test_each_subcommand_has_help() -> None:
    for command in ("serve", "plants", "version"):
        out = erlab(command, "--help")
        assert out.returncode == 0, out.stderr
        assert "usage: erlab" in out.stdout


def test_version() -> None:
    out = erlab("version")
    assert out.returncode == 0
    assert out.stdout.strip() == f"erlab {__version__}"


def test_user_mistake_is_one_line_without_traceback() -> None:
    out = erlab("plants", "nosuchplant")
    assert out.returncode == 2
    assert out.stderr.startswith("erlab: error: unknown plant 'nosuchplant'")
    assert "Traceback" not in out.stderr
    assert "pendulum" in out.stderr


def test_bad_port_is_a_usage_error() -> None:
    out = erlab("serve", "--port", "70000")
    assert out.returncode == 2
    assert "erlab: error:" in out.stderr and "Traceback" not in out.stderr


def test_plants_lists_all_three() -> None:
    out = erlab("plants")
    assert out.returncode == 0
    for name in ("pendulum", "manipulator", "goalkeeper"):
        assert name in out.stdout


def test_run_json_reports_curve_and_totals() -> None:
    import json

    out = erlab(
        "run",
        "--plant",
        "pendulum",
        "--algorithm",
        "er-q-samples",
        "--trajectories",
        "4",
        "--set",
        "eval_every=2",
        "--json",
    )
    assert out.returncode == 0, out.stderr
    body = json.loads(out.stdout)
    assert [p["l"] for p in body["curve"]] == [0, 2, 4]
    assert body["curve"][-1]["interaction_time"] == 6.0
    assert body["final_return"] == body["curve"][-1]["return"]
    assert body["updates"] == 10 * 300 * (1 + 2 + 3 + 4)  # N·l·T after each trajectory l
    assert body["wall_seconds"] > 0


def test_run_rejects_bad_overrides_with_the_field_name() -> None:
    out = erlab("run", "--plant", "pendulum", "--algorithm", "er-q-samples", "--set", "N=0")
    assert out.returncode == 2 and out.stderr.startswith("erlab: error: N = 0")
    out = erlab("run", "--plant", "pendulum", "--algorithm", "er-q-samples", "--set", "alpha")
    assert out.returncode == 2 and "NAME=VALUE" in out.stderr


def test_db_check_and_export(tmp_path: Path) -> None:
    from backend.recording import new_session, run_recorded
    from storage import Repository

    db = tmp_path / "lab.db"
    with Repository(db) as repo:
        sid = new_session(repo, plant="pendulum", algorithm="er-q-samples", overrides={"trajectories": 2})
        run_recorded(repo, sid)
    out = erlab("db", "check", "--db", str(db), "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["ok"] and report["samples"] == 600 and report["schema_version"] == SCHEMA_VERSION
    out = erlab("export", str(sid), "--db", str(db))
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("k,l,tau,x0,x1,u0,x_next0,x_next1,r,terminal") and len(lines) == 601
    assert lines[1].split(",")[:3] == ["0", "1", "0"]
    npz = tmp_path / "s.npz"
    assert erlab("export", str(sid), "--db", str(db), "--format", "npz", "-o", str(npz)).returncode == 0
    import numpy as np

    with np.load(npz) as data:
        assert data["x"].shape == (600, 2)
    assert erlab("db", "vacuum", "--db", str(db)).returncode == 0
    missing = erlab("export", "42", "--db", str(db))
    assert missing.returncode == 2 and "session 42 does not exist" in missing.stderr
    corrupt = tmp_path / "junk.db"
    corrupt.write_text("not sqlite")
    bad = erlab("db", "check", "--db", str(corrupt))
    assert (
        bad.returncode == 1
        and "FAILED: not an SQLite database" in bad.stdout
        and "Traceback" not in bad.stderr
    )


def test_the_parsers_offer_the_real_suite_names() -> None:
    """The names are written in backend/cli/_common.py so that `erlab --help` imports no numerical code
    (plants are an open registry: a handler checks a plant's name, the parser offers none)."""
    from backend.cli._common import SUITE_NAMES
    from backend.reproduction import SUITES

    assert list(SUITE_NAMES) == sorted(SUITES)


def test_help_imports_no_numerical_code() -> None:
    code = "import sys; from backend.cli import build_parser; build_parser(); print(sorted(m for m in ('numba', 'numpy', 'matplotlib', 'zenoh', 'plants') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_sweep_runs_a_grid_through_a_lab_and_prints_the_ranking(tmp_path: Path) -> None:
    from tests.conftest import free_port

    args = ("sweep", "--plant", "pendulum", "--algorithm", "er-q-samples", "--runs", "1")
    out = erlab(
        *args,
        "--grid",
        "alpha=0.05,0.3",
        "--trajectories",
        "2",
        "--set",
        "T=40",
        "--port",
        str(free_port()),
        "--data-dir",
        str(tmp_path),
        "--json",
    )
    assert out.returncode == 0, out.stderr
    sweep = json.loads(out.stdout)
    assert [p["params"] for p in sweep["points"]] == [{"alpha": 0.05}, {"alpha": 0.3}]
    assert sweep["finished"] == sweep["sessions"] == 2 and sorted(sweep["ranking"]) == [0, 1]
    assert all(p["score"]["runs"] == 1 for p in sweep["points"])
    # mistakes are one line each, before a lab starts
    both = erlab(*args, "--grid", "alpha=0.1", "--range", "N=1:3")
    assert both.returncode == 2 and "not both" in both.stderr
    neither = erlab(*args)
    assert neither.returncode == 2 and "--grid" in neither.stderr
    bad_range = erlab(*args, "--range", "alpha=0.1")
    assert bad_range.returncode == 2 and "LOW:HIGH" in bad_range.stderr


def test_a_recorded_run_is_a_stored_session_with_the_same_curve(tmp_path: Path) -> None:
    """Issue 40: `erlab run --record` stores the command-line run in the lab's database (the dashboard of a
    lab on that data dir shows it), and learns exactly what the same run unrecorded learns."""
    from storage import Repository

    base = [sys.executable, "-m", "backend.cli", "run", "--plant", "pendulum", "--algorithm", "er-q-samples"]
    base += ["--trajectories", "3", "--set", "T=60", "--set", "eval_every=1", "--json"]
    env = {**os.environ, "ERLAB_DATA_DIR": str(tmp_path)}
    plain = subprocess.run(base, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    recorded = subprocess.run(
        [*base, "--record"], cwd=REPO, env=env, capture_output=True, text=True, timeout=120
    )
    assert plain.returncode == 0 and recorded.returncode == 0, recorded.stderr
    a, b = json.loads(plain.stdout), json.loads(recorded.stdout)
    assert a["curve"] == b["curve"] and b["session"] == 1
    with Repository(tmp_path / "erlab.db") as repo:
        rec = repo.get_session(1)
        assert (rec.status, rec.trajectories, rec.plant_origin["kind"]) == ("finished", 3, "built-in")
        assert [p["return"] for p in repo.curve(1)] == [p["return"] for p in b["curve"]]
