"""The repository on a real SQLite file: round trips, versions, bad files, locks, a full disk."""

from __future__ import annotations

import hashlib
import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from storage import (
    SCHEMA_VERSION,
    DatabaseBusyError,
    FencedError,
    NewerSchemaError,
    NotADatabaseError,
    NotFoundError,
    Repository,
    SampleBlock,
    Snapshot,
    StorageError,
)
from tests.storage.helpers import block, hold_write_lock


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_samples_round_trip_bit_exactly(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={"alpha": 0.1}, seed=3)
        blocks = [block(l) for l in range(1, 6)]
        for b in blocks:
            repo.add_trajectory(sid, b, outcome=None)
        arrays = repo.load_samples(sid)
        np.testing.assert_array_equal(arrays["x"], np.concatenate([b.x for b in blocks]))
        np.testing.assert_array_equal(arrays["r"], np.concatenate([b.r for b in blocks]))
        np.testing.assert_array_equal(arrays["terminal"], np.concatenate([b.terminal for b in blocks]))
        assert arrays["k"].tolist() == list(range(1500))
        assert arrays["tau"][:3].tolist() == [0, 1, 2] and arrays["l"][-1] == 5
        rec = repo.get_session(sid)
        assert (rec.trajectories, rec.samples, rec.status, rec.config) == (5, 1500, "created", {"alpha": 0.1})


def test_status_curve_snapshot_and_events(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={}, seed=0)
        repo.set_status(sid, "running")
        for l in (0, 10, 20):
            repo.add_evaluation(
                sid, l=l, interaction_time=1.5 * l, average_return=-100.0 + l, returns=[-1.0, -2.0]
            )
        assert [p["l"] for p in repo.curve(sid)] == [0, 10, 20]
        assert [p["l"] for p in repo.curve(sid, since=10)] == [20]
        theta = np.arange(12.0).reshape(3, 4)
        repo.add_snapshot(
            sid, Snapshot(l=20, interaction_time=30.0, theta=theta, state={"rng": {"a": 2**70}})
        )
        snap = repo.latest_snapshot(sid)
        assert snap is not None and snap.l == 20 and snap.state["rng"]["a"] == 2**70
        np.testing.assert_array_equal(snap.theta, theta)
        repo.set_status(sid, "failed", error="worker died")
        rec = repo.get_session(sid)
        assert rec.status == "failed" and rec.error == "worker died" and rec.finished_at is not None
        assert [e["message"] for e in repo.events(sid)] == ["created", "running", "failed: worker died"]
        with pytest.raises(ValueError, match="unknown 'exploded'"):
            repo.set_status(sid, "exploded")
        with pytest.raises(NotFoundError, match="session 999"):
            repo.get_session(999)


def test_list_sessions_filters_and_pages(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        eid = repo.create_experiment(name="e", plant="pendulum", algorithms=["a", "b"], runs=2, params={})
        for alg in ("a", "b"):
            for seed in range(2):
                repo.create_session(plant="pendulum", algorithm=alg, config={}, seed=seed, experiment_id=eid)
        assert len(repo.list_sessions()) == 4
        assert [s.seed for s in repo.list_sessions(algorithm="b")] == [0, 1]
        assert len(repo.list_sessions(experiment_id=eid, offset=3)) == 1
        with pytest.raises(ValueError, match="≥ 0"):
            repo.list_sessions(offset=-1)
        assert repo.get_experiment(eid).algorithms == ["a", "b"]


def test_a_failed_write_leaves_nothing_half_written(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
        repo.add_trajectory(sid, block(1))
        with pytest.raises(StorageError, match="UNIQUE"):
            repo.add_trajectory(sid, block(1))  # same l again: the whole transaction rolls back
        bad = block(2)
        bad.x[5, 0] = np.nan
        with pytest.raises(ValueError, match="NaN"):
            repo.add_trajectory(sid, bad)
        assert repo.get_session(sid).trajectories == 1
        assert repo.check()["rows"]["samples"] == 1


def test_deleting_a_session_deletes_its_records(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
        repo.add_trajectory(sid, block(1))
        repo.delete_session(sid)
        assert repo.check()["rows"]["samples"] == 0 and repo.check()["rows"]["trajectories"] == 0


def test_a_file_that_is_not_sqlite_is_refused_and_untouched(tmp_path: Path) -> None:
    path = tmp_path / "lab.db"
    path.write_bytes(b"this is a CSV file, not a database\n" * 100)
    before = digest(path)
    with pytest.raises(NotADatabaseError, match=str(path)):
        Repository(path)
    assert digest(path) == before
    assert not (tmp_path / "lab.db-wal").exists()


def test_a_damaged_database_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "lab.db"
    with Repository(path) as repo:
        sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
        for l in range(1, 30):
            repo.add_trajectory(sid, block(l))
        repo.checkpoint()
    data = bytearray(path.read_bytes())
    data[4096 * 3 : 4096 * 6] = b"\xff" * (4096 * 3)
    path.write_bytes(bytes(data))
    # Either opening refuses it or the integrity check reports it; never a silent "repair".
    try:
        repo = Repository(path)
    except StorageError as exc:
        assert str(path) in str(exc)
        return
    with repo:
        try:
            report = repo.check()
        except StorageError as exc:
            assert str(path) in str(exc)
            return
        assert not report["ok"]


def test_a_newer_schema_is_refused_and_untouched(tmp_path: Path) -> None:
    path = tmp_path / "lab.db"
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.execute("CREATE TABLE future (x)")
    conn.commit()
    conn.close()
    before = digest(path)
    with pytest.raises(NewerSchemaError, match="newer than this ER Lab"):
        Repository(path)
    assert digest(path) == before


def test_a_locked_database_gives_a_clear_error_and_keeps_data(tmp_path: Path) -> None:
    path = tmp_path / "lab.db"
    with Repository(path) as repo:
        sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
        repo.add_trajectory(sid, block(1))
    holder = hold_write_lock(path, 3)
    try:
        with Repository(path, busy_timeout_ms=200) as repo:
            with pytest.raises(DatabaseBusyError, match="locked by another writer"):
                repo.add_trajectory(sid, block(2))
            assert repo.get_session(sid).trajectories == 1
    finally:
        holder.wait()
    with Repository(path) as repo:
        repo.add_trajectory(sid, block(2))  # once the lock is gone, writing works again
        assert repo.get_session(sid).trajectories == 2


def test_a_full_disk_gives_a_clear_error_and_keeps_committed_data(tmp_path: Path) -> None:
    mount = tmp_path / "small"
    mount.mkdir()
    if (
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("mounting a small tmpfs needs root (CI runs as root)")
    try:
        with Repository(mount / "lab.db") as repo:
            sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
            written = 0
            with pytest.raises(StorageError, match="full"):
                for l in range(1, 1000):
                    repo.add_trajectory(sid, block(l))
                    written = l
            assert written > 0
            assert repo.get_session(sid).trajectories == written
            assert repo.check()["ok"]
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_blocks_validate_shapes(tmp_path: Path) -> None:
    b = block(1)
    wrong = SampleBlock(
        l=1,
        first_k=0,
        x=b.x,
        u=b.u,
        x_next=b.x_next[:10],
        r=b.r,
        u_index=b.u_index,
        u_next_index=b.u_next_index,
        terminal=b.terminal,
    )
    with Repository(tmp_path / "lab.db") as repo, pytest.raises(ValueError, match="x_next"):
        sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
        repo.add_trajectory(sid, wrong)


def test_a_version_1_database_is_migrated_keeping_its_data(tmp_path: Path) -> None:
    """Schema 2 adds what a rig really did (applied-action flags, trial faults, action source) and why a
    session is paused; a file of schema 1 opens with its rows intact and those columns empty."""
    from storage.schema import MIGRATIONS

    path = tmp_path / "v1.db"
    conn = sqlite3.connect(path)
    conn.executescript(MIGRATIONS[0])
    conn.execute(
        "INSERT INTO sessions (plant, source, algorithm, config, seed, status, created_at, error) "
        "VALUES ('pendulum', 'rig:rig1', 'er-q-samples', '{}', 3, 'paused', 1.0, 'rig rig1 offline')"
    )
    conn.execute("PRAGMA user_version = 1")
    conn.commit()
    conn.close()
    with Repository(path) as repo:
        assert repo.check()["schema_version"] == SCHEMA_VERSION == 10
        assert repo.list_sweeps() == []  # schema 4's sweeps table, empty
        rec = repo.get_session(1)
        assert (rec.epoch, rec.placement) == (0, None)  # schema 5: no run has owned it yet
        assert (rec.name, rec.tags, rec.notes) == (None, [], "")  # schema 7: no words of the user's yet
        assert (rec.plant_fingerprint, rec.plant_origin) == (None, None)  # schema 9: its plant not recorded
        assert (rec.seed, rec.status, rec.error, rec.paused_by) == (3, "paused", "rig rig1 offline", None)
        repo.add_trajectory(1, block(1, 5))
        assert repo.trajectories(1)[0]["learned_from"] and repo.blocks(1)[0].applied_differs is None
        assert repo.blocks(1)[0].broken is None  # schema 6: no transition marked
        assert repo.set_status(1, "paused", error="rig rig1 offline", paused_by="rig_offline")
        assert [r.id for r in repo.paused_by(("rig_offline",))] == [1]
        assert not repo.set_status(1, "running", unless=("paused",))  # the guard leaves it as it is


def test_a_version_2_database_keeps_its_snapshot_counters(tmp_path: Path) -> None:
    """Schema 3 stores a snapshot's update count and exploration state in columns of their own; a file of
    schema 2 had them only inside the snapshot's JSON, and its session list shows them after the upgrade."""
    from storage.schema import MIGRATIONS

    path = tmp_path / "v2.db"
    conn = sqlite3.connect(path)
    conn.executescript(MIGRATIONS[0] + MIGRATIONS[1])
    conn.execute(
        "INSERT INTO sessions (id, plant, source, algorithm, config, seed, status, created_at) "
        "VALUES (1, 'pendulum', 'simulated', 'er-q-samples', '{}', 0, 'paused', 1.0)"
    )
    state = {"l": 4, "updates": 12_000, "exploration": {"epsilon": 0.95}, "rng": {}}
    conn.execute(
        "INSERT INTO snapshots VALUES (1, 4, 6.0, ?, '[1, 1]', ?, 1.0)",
        (np.zeros(1).tobytes(), json.dumps(state)),
    )
    conn.execute("PRAGMA user_version = 2")
    conn.commit()
    conn.close()
    with Repository(path) as repo:
        assert repo.check()["schema_version"] == SCHEMA_VERSION == 10
        rec = repo.get_session(1)
        assert (rec.updates, rec.exploration) == (12_000, {"epsilon": 0.95})
        snap = repo.latest_snapshot(1)
        assert (
            snap is not None
            and snap.state == state
            and (snap.updates, snap.exploration) == (12_000, {"epsilon": 0.95})
        )


def test_sweeps_are_stored_with_their_points(tmp_path: Path) -> None:
    with Repository(tmp_path / "s.db") as repo:
        eid = repo.create_experiment(
            name="p0", plant="pendulum", algorithms=["er-q-samples"], runs=1, params={}
        )
        spec = {"method": "grid", "space": {"alpha": [0.1]}, "runs": 1, "metric": "final"}
        points = [{"params": {"alpha": 0.1}, "experiment": eid}]
        sid = repo.create_sweep(
            name="s", plant="pendulum", algorithm="er-q-samples", spec=spec, points=points
        )
        again = repo.create_sweep(name="t", plant="pendulum", algorithm="er-q-samples", spec=spec, points=[])
        got = repo.get_sweep(sid)
        assert (got.name, got.spec, got.points) == ("s", spec, points)
        assert [s.id for s in repo.list_sweeps()] == [again, sid]  # newest first
        assert repo.check()["rows"]["sweeps"] == 2
        with pytest.raises(NotFoundError):
            repo.get_sweep(999)
        (listed, counts), *_ = repo.list_experiments()
        assert listed.id == eid and counts == {}


def test_a_stale_run_epoch_is_fenced_out_of_every_write(tmp_path: Path) -> None:
    """Each start or resume takes a new epoch; every write of a run carries its own and the writes of an
    earlier run (an orphaned worker) are refused whole, in their own transaction, whatever they write."""
    with Repository(tmp_path / "lab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={}, seed=0)
        first = repo.begin_run(sid, placement={"executor": "local", "host": "h", "pid": 11})
        repo.add_trajectory(sid, block(1), epoch=first)
        repo.add_snapshot(sid, Snapshot(l=1, interaction_time=1.5, theta=np.zeros((3, 4))), epoch=first)
        second = repo.begin_run(sid, placement={"executor": "local", "host": "h", "pid": 12})
        assert second == first + 1 and repo.get_session(sid).epoch == second
        stale_writes = [
            lambda: repo.add_trajectory(sid, block(2), epoch=first),
            lambda: repo.add_snapshot(
                sid, Snapshot(l=2, interaction_time=3.0, theta=np.ones((3, 4))), epoch=first
            ),
            lambda: repo.add_evaluation(
                sid, l=2, interaction_time=3.0, average_return=-1.0, returns=[-1.0], epoch=first
            ),
            lambda: repo.set_status(sid, "finished", epoch=first),
            lambda: repo.discard_after(sid, 0, epoch=first),
            lambda: repo.set_placement(sid, {"executor": "local", "pid": 11}, epoch=first),
        ]
        for write in stale_writes:
            with pytest.raises(FencedError, match=f"epoch {first} was refused; run epoch {second} owns"):
                write()
        rec = repo.get_session(sid)
        assert (rec.trajectories, rec.status, rec.placement) == (
            1,
            "created",
            {"executor": "local", "host": "h", "pid": 12},
        )
        assert repo.latest_snapshot(sid).l == 1 and repo.curve(sid) == []  # type: ignore[union-attr]
        repo.add_trajectory(sid, block(2), epoch=second)  # the owner writes on
        assert repo.set_status(sid, "finished", epoch=second)
        kinds = [(e["kind"], (e["data"] or {}).get("epoch")) for e in repo.events(sid)]
        assert ("epoch", first) in kinds and ("epoch", second) in kinds and ("status", second) in kinds
        # a server that died: its sessions are fenced out as they are marked interrupted
        sid2 = repo.create_session(plant="pendulum", algorithm="er-q-samples", config={}, seed=0)
        orphan = repo.begin_run(sid2)
        repo.set_status(sid2, "running", epoch=orphan)
        assert repo.interrupt_running() == [sid2]
        with pytest.raises(FencedError):
            repo.add_trajectory(sid2, block(1), epoch=orphan)
        assert repo.get_session(sid2).status == "interrupted"


def test_another_process_closing_the_file_leaves_this_ones_commits_visible(tmp_path: Path) -> None:
    """Reading a database file's header with open()/close() in a process that has SQLite connections to it
    dropped all their POSIX locks: another process's connection, closing, took itself for the last, deleted
    the WAL — and this process went on committing into the deleted file, seen by no other reader (the
    'disk I/O error' of read-only connections was this)."""
    path = tmp_path / "lab.db"
    count = "import sqlite3,sys; c=sqlite3.connect(sys.argv[1]); print(c.execute('SELECT COUNT(*) FROM trajectories').fetchone()[0])"
    with Repository(path) as repo:
        sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
        repo.add_trajectory(sid, block(1))
        assert repo.get_session(sid).trajectories == 1  # a read connection opened after the writer
        other = subprocess.run(
            [sys.executable, "-c", count, str(path)], capture_output=True, text=True, check=True
        )
        assert other.stdout.strip() == "1"
        assert Path(f"{path}-wal").exists(), "the other process's close left the WAL in place"
        repo.add_trajectory(sid, block(2))
        other = subprocess.run(
            [sys.executable, "-c", count, str(path)], capture_output=True, text=True, check=True
        )
        assert other.stdout.strip() == "2", "the second commit is seen by another process"
        assert repo.get_session(sid).trajectories == 2


def test_conditions_on_settings_and_results_are_evaluated_in_the_query(tmp_path: Path) -> None:
    """Issue 40: `alpha>=0.1` and `final_return>-1500` (what the run table's search and the client's
    filters send) keep the runs that pass; a comparison with a word that is not a number is refused."""
    from storage import ListingError

    with Repository(tmp_path / "lab.db") as repo:
        ids = {}
        for alpha, final in ((0.05, -2000.0), (0.1, -1200.0), (0.2, -900.0)):
            sid = repo.create_session(
                plant="pendulum", algorithm="er-q-samples", config={"alpha": alpha}, seed=0
            )
            repo.add_evaluation(sid, l=1, interaction_time=1.5, average_return=final, returns=[final])
            ids[alpha] = sid
        repo.create_session(
            plant="pendulum", algorithm="er-q-samples", config={}, seed=1
        )  # no alpha, no result

        def found(search: str) -> set[int]:
            return {r.id for r in repo.list_sessions(search=search)}

        assert found("alpha>=0.1") == {ids[0.1], ids[0.2]}
        assert found("alpha<0.1") == {ids[0.05]}
        assert found("alpha!=0.1") == {ids[0.05], ids[0.2]}
        assert found("final_return>-1500") == {ids[0.1], ids[0.2]}
        assert found("alpha>0.05 best_return<=-1000") == {ids[0.1]}
        assert found("alpha=0.2") == {ids[0.2]}
        assert repo.count_sessions(search="final_return>-1500") == 2
        for bad in ("alpha>abc", "final_return<nan"):
            with pytest.raises(ListingError, match="compares with"):
                repo.list_sessions(search=bad)
