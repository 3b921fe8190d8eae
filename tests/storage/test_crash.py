"""Real processes: a writer killed with SIGKILL mid-run, and a reader polling while the writer writes."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from storage import Repository
from tests.conftest import REPO

WRITER = """
import sys
from storage import Repository
from tests.storage.helpers import block
repo = Repository(sys.argv[1])
sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={}, seed=0)
print(sid, flush=True)
for l in range(1, 100000):
    repo.add_trajectory(sid, block(l, seed=l % 7))
"""

READER = """
import sys, time
from storage import Repository
from storage.connection import open_reader
conn = open_reader(sys.argv[1])
deadline = time.monotonic() + float(sys.argv[2])
checks = 0
while time.monotonic() < deadline:
    conn.execute("BEGIN")
    t = conn.execute("SELECT COUNT(*), COALESCE(SUM(length), 0) FROM trajectories").fetchone()
    s = conn.execute("SELECT COUNT(*), COALESCE(SUM(count), 0) FROM samples").fetchone()
    conn.execute("COMMIT")
    if t != s:
        print("INCONSISTENT", t, s, flush=True)
        sys.exit(1)
    checks += 1
print("checks", checks, flush=True)
"""


def all_trajectories_complete(path: Path) -> tuple[int, int]:
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    rows = conn.execute(
        "SELECT t.l, t.length, s.count, length(s.x) FROM trajectories t LEFT JOIN samples s USING (session_id, l)"
    ).fetchall()
    conn.close()
    for l, length, count, xbytes in rows:
        assert count == length == 300, f"trajectory {l} is partial"
        assert xbytes == 300 * 2 * 8
    return len(rows), sum(r[1] for r in rows)


def test_sigkill_mid_run_leaves_only_complete_trajectories(tmp_path: Path) -> None:
    path = tmp_path / "lab.db"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert proc.stdout is not None
    proc.stdout.readline()
    time.sleep(1.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n_traj, n_samples = all_trajectories_complete(path)
    assert n_traj > 10 and n_samples == 300 * n_traj
    with Repository(path) as repo:  # and the lab reopens it and goes on
        assert repo.check()["ok"]
        sid = repo.list_sessions()[0].id
        assert repo.load_samples(sid)["x"].shape == (n_samples, 2)


def test_a_reader_process_sees_consistent_snapshots_while_the_writer_writes(tmp_path: Path) -> None:
    path = tmp_path / "lab.db"
    Repository(path).close()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    writer = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)], cwd=REPO, stdout=subprocess.PIPE, env=env
    )
    assert writer.stdout is not None
    writer.stdout.readline()
    reader = subprocess.run(
        [sys.executable, "-c", READER, str(path), "2.0"],
        cwd=REPO,
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    writer.kill()
    writer.wait()
    assert reader.returncode == 0, reader.stdout + reader.stderr
    checks = int(reader.stdout.split()[-1])
    assert checks > 20
    n_traj, _ = all_trajectories_complete(path)
    assert n_traj > 10
