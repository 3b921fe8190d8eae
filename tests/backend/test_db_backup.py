"""Issue 26, point 5: the database as a user keeps it. A backup taken while a session writes, a damaged file
that `erlab db check` reports as FAILED (never a traceback), a restore that brings the backup back (refused
while the lab runs), a 0-byte file refused instead of silently re-created, one lab per database, and an
erlab.db that holds everything after a clean stop."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import pytest

from storage import NotADatabaseError, Repository
from tests.backend.test_cli import erlab
from tests.conftest import start_server, stop_server
from tests.polling import wait_status, wait_trajectories


def damage(db: Path) -> None:
    """Junk over whole pages in the middle of the file, their b-tree headers too (the file's header stays)."""
    data = bytearray(db.read_bytes())
    page = 4096
    middle = len(data) // page // 2
    for i in range(middle, min(middle + 8, len(data) // page)):
        data[i * page : (i + 1) * page] = bytes((i * 37 + j) % 251 for j in range(page))
    db.write_bytes(bytes(data))


def test_backup_while_a_session_runs_check_restore_and_one_lab_per_database(tmp_path: Path) -> None:
    server = start_server(tmp_path / "lab", rigs=())
    db = server.data_dir / "erlab.db"
    copy = tmp_path / "copy.db"
    try:
        with server.client() as client:
            body = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 40}
            sid = client.post("/api/sessions", json=body).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            wait_trajectories(client, sid, 2, 60)
            during = erlab("db", "backup", str(copy), "--db", str(db), "--json")
            assert during.returncode == 0, during.stderr
            report = json.loads(during.stdout)
            assert report["ok"] and report["rows"]["sessions"] == 1 and report["samples"] > 0
            # a restore under a running lab is refused, and a second lab on the same file does not start
            refused = erlab("db", "restore", str(copy), "--db", str(db))
            assert refused.returncode == 2 and "in use by a running lab" in refused.stderr, refused.stderr
            with pytest.raises(RuntimeError, match="one lab per database"):
                start_server(server.data_dir, rigs=(), startup_timeout=20)
            wait_status(client, sid, ("finished",), 120)
        assert erlab("db", "backup", str(copy), "--db", str(db)).returncode == 2  # never overwrites
    finally:
        stop_server(server)
    # after a clean stop, erlab.db alone holds everything
    alone = tmp_path / "alone.db"
    shutil.copy(db, alone)
    with sqlite3.connect(alone) as conn:
        assert conn.execute("SELECT COUNT(*) FROM sessions").fetchone()[0] == 1
    finished = json.loads(erlab("db", "check", "--db", str(db), "--json").stdout)

    damage(db)
    checked = erlab("db", "check", "--db", str(db))
    assert checked.returncode == 1 and "FAILED" in checked.stdout and "Traceback" not in checked.stderr
    restored = erlab("db", "restore", str(copy), "--db", str(db), "--json")
    assert restored.returncode == 0, restored.stderr
    back = json.loads(restored.stdout)
    assert back["ok"] and back["rows"]["sessions"] == 1 and back["previous"].endswith(".before-restore-1")
    assert 0 < back["samples"] < finished["samples"]  # the backup's moment, taken mid-run
    with Repository(db) as repo:  # and the lab opens it: the session, resumable from what was backed up
        assert repo.get_session(sid).status in ("running", "queued", "interrupted")


@pytest.mark.parametrize("kind", ["empty", "directory", "junk"])
def test_a_damaged_or_missing_file_is_failed_never_a_traceback(tmp_path: Path, kind: str) -> None:
    db = tmp_path / "erlab.db"
    if kind == "empty":
        db.write_bytes(b"")
    elif kind == "directory":
        db.mkdir()
    else:
        db.write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 64)
    checked = erlab("db", "check", "--db", str(db))
    assert checked.returncode == 1 and "FAILED" in checked.stdout, checked.stdout + checked.stderr
    assert "Traceback" not in checked.stderr
    if kind == "empty":
        with pytest.raises(NotADatabaseError, match="empty"):
            Repository(db)
        assert db.stat().st_size == 0  # never re-created silently
