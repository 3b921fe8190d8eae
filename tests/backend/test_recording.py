"""Learning sessions recorded in SQLite, and resumed from it to the same θ as an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from backend.recording import load_session, new_session, run_recorded
from storage import Repository
from tests.conftest import REPO

OVERRIDES = {"trajectories": 9, "eval_every": 3}


def test_every_event_is_stored(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        sid = new_session(repo, plant="pendulum", algorithm="er-q-samples", overrides=OVERRIDES, seed=2)
        session = run_recorded(repo, sid)
        rec = repo.get_session(sid)
        assert rec.status == "finished" and rec.trajectories == 9 and rec.samples == 9 * 300
        assert repo.curve(sid) == session.curve
        np.testing.assert_array_equal(repo.load_samples(sid)["x"], session.memory.x[: session.memory.size])
        snap = repo.latest_snapshot(sid)
        assert snap is not None and snap.l == 9
        np.testing.assert_array_equal(snap.theta, session.theta)


def test_stopped_and_resumed_run_ends_with_the_same_theta(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        straight = new_session(
            repo, plant="pendulum", algorithm="er-sarsa-trajectories", overrides=OVERRIDES, seed=5
        )
        uninterrupted = run_recorded(repo, straight)
        resumed_id = new_session(
            repo, plant="pendulum", algorithm="er-sarsa-trajectories", overrides=OVERRIDES, seed=5
        )
        run_recorded(repo, resumed_id, stop_after=4)
        assert repo.get_session(resumed_id).status == "paused"
    with Repository(tmp_path / "lab.db") as repo:  # a new process would open the file afresh
        assert load_session(repo, resumed_id).l == 4
        resumed = run_recorded(repo, resumed_id)
        np.testing.assert_array_equal(resumed.theta, uninterrupted.theta)
        assert repo.curve(resumed_id) == repo.curve(straight)


KILLED_RUN = """
import sys
from backend.recording import new_session, run_recorded
from storage import Repository
repo = Repository(sys.argv[1])
sid = new_session(repo, plant="pendulum", algorithm="er-q-trajectories", overrides={"trajectories": 200, "eval_every": 3}, seed=1)
print(sid, flush=True)
run_recorded(repo, sid, on_event=lambda e: print(e.kind, e.l, flush=True))
"""


def test_a_run_killed_mid_trajectory_resumes_bit_exactly(tmp_path: Path) -> None:
    path = tmp_path / "lab.db"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED_RUN, str(path)], cwd=REPO, stdout=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout is not None
    sid = int(proc.stdout.readline())
    for line in proc.stdout:
        if line.startswith("stage 6"):
            break
    time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with Repository(path) as repo:
        stored = repo.get_session(sid)
        assert stored.status == "running"  # the dead process could not say otherwise
        snap = repo.latest_snapshot(sid)
        assert snap is not None and snap.l >= 6
        end = snap.l + 3
        repo.set_status(sid, "interrupted")
        # finish the interrupted run 3 trajectories past its snapshot, and compare with a straight run
        session = load_session(repo, sid)
        session.cfg.trajectories = end
        repo.discard_after(sid, session.l)
        while not session.done:
            session.step()
        straight_id = new_session(
            repo,
            plant="pendulum",
            algorithm="er-q-trajectories",
            overrides={"trajectories": 200, "eval_every": 3},
            seed=1,
        )
        straight = load_session(repo, straight_id)
        straight.cfg.trajectories = end
        while not straight.done:
            straight.step()
        np.testing.assert_array_equal(session.theta, straight.theta)
