"""``erlab reproduce --quick`` end to end for every suite (a lab started by the command, its SQLite file, its
workers; Zenoh rigs in separate processes for the real-time one), and the claim arithmetic on curves
whose answers are known."""

from __future__ import annotations

import json
import math
import os
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.reproduction import SUITES
from backend.reproduction.metrics import catch_rates, dip, gap, mean_at, time_within
from tests.conftest import REPO, free_port


def reproduce(tmp_path: Path, name: str, *extra: str, timeout: float = 400) -> tuple[dict[str, Any], str]:
    out = tmp_path / "out"
    env = {
        **os.environ,
        "ERLAB_ZENOH_LISTEN": f"tcp/127.0.0.1:{free_port()}",
        "ERLAB_VIEWER_PORT": str(free_port()),
    }
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "reproduce",
            name,
            "--quick",
            "--port",
            str(free_port()),
            "--data-dir",
            str(tmp_path / "var"),
            "--out",
            str(out),
            *extra,
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = (out / f"{name}.md").read_text()
    results = json.loads((out / f"{name}.json").read_text())
    for line in report.splitlines():
        if line.startswith("!["):
            png = out / line[line.index("(") + 1 : -1]
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    return results, report


def claims_rows(report: str) -> list[str]:
    section = report.split("## Claims", 1)[1].split("\n## ", 1)[0]
    return [row for row in section.splitlines() if row.startswith("| ") and "verdict" not in row]


def stored_sessions(tmp_path: Path) -> list[tuple[Any, ...]]:
    with sqlite3.connect(tmp_path / "var" / "erlab.db") as db:
        return db.execute("SELECT algorithm, status, experiment_id, source FROM sessions").fetchall()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_quick_pendulum_runs_every_algorithm_through_the_lab(tmp_path: Path) -> None:
    results, report = reproduce(tmp_path, "pendulum")
    curves = {n: c for e in results["experiments"].values() for n, c in e["curves"].items()}
    assert set(curves) == {
        "er-q-samples",
        "er-q-trajectories",
        "er-sarsa-samples",
        "er-sarsa-trajectories",
        "sarsa-lambda",
        "q-lambda",
        "lspi-online",
    }
    assert all(c["runs"] == 2 and len(c["time"]) == 2 for c in curves.values())  # l = 0 and l = 10
    # even 10 trajectories of ER take the mean return well above θ = 0's
    assert curves["er-q-samples"]["mean"][-1] > curves["er-q-samples"]["mean"][0] + 200
    assert results["reference"]["mean_return"] < 0
    rows = claims_rows(report)
    assert len(rows) >= 8 and all(("reproduced" in r) or ("not checked" in r) for r in rows)
    assert "Fig. 7" in report and "pendulum-trajectory.png" in report
    missed = [r for r in rows if "**not reproduced**" in r]
    assert not missed or report.count("\n- **") == len(missed)  # each one explained under the table
    stored = stored_sessions(tmp_path)
    assert len(stored) == 7 * 2 and {s[1] for s in stored} == {"finished"}
    assert len({s[2] for s in stored}) == 4  # one lab experiment per plan


@pytest.mark.long
@pytest.mark.timeout(600)
def test_quick_manipulator_and_goalkeeper(tmp_path: Path) -> None:
    results, report = reproduce(tmp_path / "m", "manipulator")
    assert set(results["experiments"]) == {"er", "classic"}
    assert "Fig. 11" in report and len(results["experiments"]["er"]["rollout"]["states"]) == 101
    results, report = reproduce(tmp_path / "g", "goalkeeper", "--runs", "3")
    trials = results["experiments"]["er"]["trials"]
    assert len(trials) == 3 and all(len(run) == 10 for run in trials.values())
    assert {t["outcome"] for run in trials.values() for t in run} <= {"caught", "goal", "wide"}
    assert "goalkeeper-policy.png" in report and "catch rate" in report


@pytest.mark.long
@pytest.mark.timeout(600)
def test_quick_realtime_pendulum_shares_rigs_one_session_at_a_time(tmp_path: Path) -> None:
    results, report = reproduce(tmp_path, "realtime-pendulum", "--rigs", "2")
    sessions = results["experiments"]["er"]["sessions"]
    assert {s["source"] for s in sessions} == {"rig:repro-pendulum-1", "rig:repro-pendulum-2"}
    assert all(s["status"] == "finished" for s in sessions)
    for rig in ("rig:repro-pendulum-1", "rig:repro-pendulum-2"):
        spans = sorted((s["started_at"], s["finished_at"]) for s in sessions if s["source"] == rig)
        assert len(spans) == 2 and spans[0][1] <= spans[1][0], f"two sessions drove {rig} at once: {spans}"
    trials = [t for run in results["experiments"]["er"]["trials"].values() for t in run]
    assert len(trials) == 8 and all(t["timing"]["samples"] == 300 for t in trials)
    assert "missed of" in report
    # the paper's real-system starts (±u_max for random intervals, not a teleport): all different, off rest
    from storage import Repository

    with Repository(tmp_path / "var" / "erlab.db") as repo:
        starts = np.array([b.x[0] for s in sessions for b in repo.blocks(s["id"])])
    assert len(starts) == 8 and len({tuple(x) for x in starts.round(6)}) == 8
    assert np.abs(starts).max() > 0.5


@pytest.mark.long
@pytest.mark.timeout(600)
def test_quick_beyond_answers_every_question_through_the_lab(tmp_path: Path) -> None:
    results, report = reproduce(tmp_path, "beyond")
    experiments = results["experiments"]
    for heading in (
        "Replay order",
        "Database pruning",
        "Circular features",
        "Fitted Q-iteration",
        "end of each trajectory",
        "ER-SARSA within 5%",
    ):
        assert heading in report, heading
    assert report.count("- **Measured**") >= 10  # a measured verdict under every comparison
    assert "µs per update" in report and "| prioritized + sweep |" in report
    assert experiments["manipulator"]["plant"] == "manipulator"
    assert experiments["backward"]["params"] == {"order": "backward"}
    assert experiments["prioritized"]["params"]["priority_weights"] == "max"  # Schaul's, as first measured
    assert experiments["prioritized-annealed"]["params"] == {"order": "prioritized"}  # the lab's defaults
    for label in ("uniform", "circular"):  # the swing-up judged from 25 hanging starts, not one
        near = experiments[label]["neighbourhood"]
        assert len(near) == 25 * len(experiments[label]["rollouts"])
        assert {tuple(n["start"]) for n in near} == {tuple(s) for s in SUITES["beyond"].neighbourhood}
    assert "Verdicts" in report and "Wilcoxon" in report and "stays within 5%" in report
    assert (tmp_path / "out" / "beyond.json").stat().st_size < 5_000_000
    sweep = experiments["sarsa-sweep"]["sweep"]
    assert len(sweep["points"]) == 2 and sweep["finished"] == sweep["sessions"] == 2
    best = sweep["points"][sweep["ranking"][0]]["params"]
    assert {k: experiments["sarsa-best"]["params"][k] for k in best} == best  # the best point, run again
    stored = stored_sessions(tmp_path)
    assert {s[1] for s in stored} == {"finished"}
    algorithms = {s[0] for s in stored}
    assert {"fqi-trees", "q-batch-end", "q-lambda", "er-q-trajectories", "er-sarsa-samples"} <= algorithms
    with sqlite3.connect(tmp_path / "var" / "erlab.db") as db:
        configs = [json.loads(c) for (c,) in db.execute("SELECT config FROM sessions")]
    assert {c.get("order") for c in configs} >= {"uniform", "backward", "prioritized"}
    assert any(c.get("circular_features") for c in configs)
    assert {c.get("prune_cap") for c in configs if c.get("prune") == "prototypes"} == {5000, 20000}


def _curve(times: list[float], mean: list[float]) -> dict[str, Any]:
    return {"time": times, "mean": mean, "min": mean, "max": mean, "ci_low": mean, "ci_high": mean, "runs": 1}


def test_claim_arithmetic() -> None:
    c = _curve([0, 60, 300], [-3000.0, -1450.0, -1400.0])
    assert mean_at(c, 180) == pytest.approx(-1425.0)
    assert math.isnan(mean_at(c, 400))
    assert gap(-1450.0, -1384.9) == pytest.approx(65.1 / 1384.9)
    assert time_within(c, -1384.9, 0.05) == 60
    assert time_within(c, -1384.9, 0.001) is None
    # within 5% at 60 s, out again at 120 s, back in from 180 s: it *stays* within from 180 s
    bounce = _curve([0, 60, 120, 180, 300], [-3000.0, -1450.0, -1500.0, -1420.0, -1400.0])
    assert time_within(bounce, -1384.9, 0.05) == 180
    # good at t = 1, drops by 30 (of |best| = 100), then recovers: a 30% dip
    assert dip(_curve([0, 1, 2, 3], [-300.0, -105.0, -135.0, -100.0])) == pytest.approx(0.30)
    assert dip(_curve([0, 1, 2], [-300.0, -120.0, -100.0])) == 0.0
    rates = catch_rates({"1": [{"outcome": "caught"}, {"outcome": "wide"}], "2": [{"outcome": "goal"}]})
    np.testing.assert_array_equal(rates, [[1.0, np.nan], [0.0, np.nan]])


def test_reproduce_refuses_bad_arguments(tmp_path: Path) -> None:
    for args, message in (
        (["nonsense"], "invalid choice"),
        (["pendulum", "--runs", "0"], "--runs"),
        (["realtime-pendulum", "--url", "http://127.0.0.1:9"], "leave out --url"),
        (["goalkeeper", "--url", f"http://127.0.0.1:{free_port()}"], "no lab answers"),
        (["beyond", "--only", "uniform", "nonsense"], "has no experiment nonsense"),
    ):
        done = subprocess.run(
            [sys.executable, "-m", "backend.cli", "reproduce", *args, "--out", str(tmp_path)],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2 and message in done.stderr, done.stderr
