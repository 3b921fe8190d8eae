"""Issue 26, point 3: a full disk left its session ``running`` with no worker and answered writes with 500.
Now the session fails with the reason, the lab keeps serving reads, writes get 507 or a 422 that names the
disk, and what was committed stays; freed, the lab writes again. On a real, small tmpfs (mounting one needs
root, as CI runs)."""

from __future__ import annotations

import errno
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import LabServer, start_server, stop_server
from tests.polling import wait_status


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    mount = tmp_path / "small"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=24m", "tmpfs", str(mount)], capture_output=True
    )
    if made.returncode != 0:
        pytest.skip("mounting a small tmpfs needs root (CI runs as root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def fill(disk: Path, leave: int) -> Path:
    """A file taking the disk's free space but ``leave`` bytes."""
    filler = disk / "filler"
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    with filler.open("wb") as fh:
        try:
            fh.write(b"\0" * max(0, free - leave))
            fh.flush()
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    return filler


def test_a_full_disk_fails_the_session_with_the_reason_and_reads_go_on(small_disk: Path) -> None:
    srv: LabServer = start_server(small_disk / "lab", rigs=())
    try:
        with srv.client() as client:
            body = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 400, "params": {"N": 1}}
            sid = client.post("/api/sessions", json=body).json()["id"]
            filler = fill(small_disk, leave=400_000)
            assert client.post(f"/api/sessions/{sid}/start").status_code == 200
            failed = wait_status(client, sid, ("failed", "interrupted", "finished"), timeout=120)
            assert failed["status"] == "failed", failed
            assert "disk is full" in failed["error"], failed
            stored = failed["progress"]["trajectories"]
            assert stored > 0  # it ran, then met the full disk
            # the lab keeps serving reads: lists, the session, its samples, its log, health
            assert client.get("/api/health").status_code == 200
            assert client.get("/api/sessions").status_code == 200
            assert client.get(f"/api/sessions/{sid}/samples", params={"limit": 10}).status_code == 200
            assert any(
                "disk is full" in e["message"] for e in client.get(f"/api/sessions/{sid}/events").json()
            )
            # writes are refused clearly, never 500
            refused = client.post("/api/sessions", json=body)
            assert refused.status_code in (422, 507), refused.text
            assert "disk" in refused.text
            # freed, the lab writes again (and takes its reserve back); the failed run's data is all there
            filler.unlink()
            small = {**body, "trajectories": 3}
            again = client.post("/api/sessions", json=small).json()["id"]
            assert client.post(f"/api/sessions/{again}/start").status_code == 200
            assert wait_status(client, again, ("finished", "failed", "interrupted"))["status"] == "finished"
            assert (small_disk / "lab" / "erlab.db.reserve").stat().st_size == 2 << 20
            kept = client.get(f"/api/sessions/{sid}/samples", params={"limit": 10_000}).json()
            assert kept["total"] == stored * 300, kept["total"]
    finally:
        stop_server(srv)
