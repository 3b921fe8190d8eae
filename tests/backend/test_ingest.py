"""The lab's ingest of sessions that run elsewhere (issue 30): steps in the storage layout, group commits
that keep each session's fencing, an outbox that makes a session wait rather than grow, sparse snapshots
that still resume bit-exact, and a flood past the lab's ceiling (synthetic producers in processes of their
own, a real SQLite file, its write lock held by another process meanwhile)."""

from __future__ import annotations

import os
import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

import storage.writer
from backend.recording import SessionJob, build_session, stored_job
from backend.services.ingest import (
    DRAIN_BYTES,
    SNAPSHOT_EVERY_STEPS,
    Drained,
    Ingest,
    Notice,
    SessionStep,
    StepOutbox,
)
from backend.services.ray_worker import SessionActor
from learners import LearningSession, resolve, simulated
from storage import FencedError, Repository
from tests.backend.ingest_load import Load, run_load, synthetic_step, template_step
from tests.conftest import free_port
from tests.storage.helpers import WriteLockHolder


def step(l: int) -> SessionStep:
    template, theta = template_step(1, np.random.default_rng(l))
    return synthetic_step(template, theta, l, Load(1, l, snapshot_every=1))


def stored_ls(repo: Repository, sid: int) -> list[int]:
    return [t["l"] for t in repo.trajectories(sid)]


def test_group_commits_keep_each_sessions_fencing(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        sids = [repo.create_session(plant="pendulum", algorithm="x", config={}, seed=i) for i in range(12)]
        epochs = {sid: repo.begin_run(sid) for sid in sids}
        stale = sids[5]
        repo.begin_run(stale)  # another run owns it now: its old epoch's writes are refused
        errors: dict[int, BaseException] = {}
        gate = threading.Barrier(len(sids))

        def write(sid: int) -> None:
            gate.wait()
            try:
                for l in range(1, 9):
                    repo.add_steps(sid, [step(l).rows], epoch=epochs[sid])
            except BaseException as exc:
                errors[sid] = exc

        before = repo._writer.stats.transactions
        threads = [threading.Thread(target=write, args=(sid,)) for sid in sids]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert list(errors) == [stale] and isinstance(errors[stale], FencedError)
        for sid in sids:
            assert stored_ls(repo, sid) == ([] if sid == stale else list(range(1, 9)))
            assert (repo.latest_snapshot(sid) is None) == (sid == stale)
        jobs = 11 * 8 + 1
        assert repo._writer.stats.transactions - before < jobs, "jobs that waited together were grouped"
        assert repo.check()["ok"]


def test_a_damaged_step_is_refused_before_it_reaches_the_file(tmp_path: Path) -> None:
    with Repository(tmp_path / "lab.db") as repo:
        sid = repo.create_session(plant="pendulum", algorithm="x", config={}, seed=0)
        good, bad = step(1), step(2)
        assert bad.rows.samples is not None
        bad.rows.samples = (*bad.rows.samples[:5], bad.rows.samples[5][:-8], *bad.rows.samples[6:])
        with pytest.raises(ValueError, match="x is not"):
            repo.add_steps(sid, [good.rows, bad.rows])
        assert stored_ls(repo, sid) == []  # the whole drain refused: nothing of it stored
        nan = step(3)
        nan.rows.evaluations = [(3, 4.5, float("nan"), "[]", None)]
        with pytest.raises(ValueError, match="not finite"):
            repo.add_steps(sid, [nan.rows])
        repo.add_steps(sid, [good.rows])
        assert stored_ls(repo, sid) == [1]


def test_a_full_outbox_makes_its_session_wait_and_drops_no_step() -> None:
    size = step(1).rows.nbytes
    outbox = StepOutbox(limit_bytes=3 * size, drain_bytes=2 * size)
    for l in range(1, 4):
        outbox.put_step(step(l))
    for _ in range(200):
        outbox.put_message("state", {"n": _})
    blocked = threading.Event()
    put = threading.Thread(target=lambda: (blocked.set(), outbox.put_step(step(4))))
    put.start()
    blocked.wait()
    put.join(0.3)
    assert put.is_alive(), "the fourth step waits for room"
    first = outbox.drain(0.0)
    assert [s.rows.l for s in first.steps] == [1, 2]  # a drain takes at most drain_bytes
    assert first.waiting and first.backlog == 1  # and says the session waits
    assert [m[1]["n"] for m in first.messages] == list(range(200 - 64, 200))  # the live feed: the latest
    put.join(5)
    assert not put.is_alive()
    outbox.end()
    rest = outbox.drain(0.0)
    assert [s.rows.l for s in rest.steps] == [3, 4] and rest.backlog == 0
    assert rest.waited > 0.2 and not rest.waiting
    assert outbox.held_bytes == 0


def test_sparse_snapshots_resume_bit_exact(tmp_path: Path) -> None:
    """The actor sends a snapshot every few steps and with its last; a session whose node was lost resumes
    from the last snapshot the lab had, collects again what came after, and ends where an uninterrupted
    run ends."""
    overrides = {"trajectories": 30, "eval_every": 7}
    cfg = asdict(resolve("er-q-samples", "pendulum", overrides))
    reference = LearningSession(
        simulated("pendulum"), "er-q-samples", resolve("er-q-samples", "pendulum", overrides), seed=3
    )
    reference.run()
    published: list[tuple[int, list[Notice]]] = []
    with Repository(tmp_path / "lab.db") as repo:
        whole, lost = (
            repo.create_session(plant="pendulum", algorithm="er-q-samples", config=cfg, seed=3)
            for _ in range(2)
        )
        actor = SessionActor()
        assert actor.run(SessionJob(whole, "pendulum", "er-q-samples", cfg, 3)) == ("finished", None)
        steps: list[SessionStep] = []
        while True:
            drained: Drained = actor.drain(0.0, 0.0)
            steps += drained.steps
            if not drained.backlog:
                break
        ingest = Ingest(repo, lambda sid, notices: published.append((sid, notices)))
        ingest.commit(whole, repo.begin_run(whole), Drained(steps, []))
        # the other lost its node after step 25: the lab had committed up to there
        ingest.commit(lost, repo.begin_run(lost), Drained([s for s in steps if s.rows.l <= 25], []))

        snaps = [l for l in range(1, 31) if repo.snapshot_at(whole, l) is not None]
        assert snaps[-1] == 30 and len(snaps) < 30
        assert all(b - a <= SNAPSHOT_EVERY_STEPS for a, b in zip([0, *snaps], snaps, strict=False))
        assert stored_ls(repo, whole) == list(range(1, 31))
        np.testing.assert_array_equal(repo.latest_snapshot(whole).theta, reference.theta)  # type: ignore[union-attr]
        assert [p["return"] for p in repo.curve(whole)] == [p["return"] for p in reference.curve]
        kinds = {kind for _, notices in published for kind, _ in notices}
        assert {"trajectory", "stage", "snapshot", "evaluation"} <= kinds

        job = stored_job(repo, lost)
        assert job.resumes_at == max(l for l in snaps if l <= 25)
        repo.discard_after(lost, job.resumes_at)
        session = build_session(job)
        session.run()
        np.testing.assert_array_equal(session.theta, reference.theta)
        assert session.curve == reference.curve


def test_a_flood_past_the_ceiling_stays_bounded_loses_no_step_and_reports_the_lag(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    db = tmp_path / "lab.db"
    monkeypatch.setattr(storage.writer, "WAL_RESTART_BYTES", 16 * 2**20)  # the flood writes ~100 MB
    outbox = 256 * 1024
    load = Load(sessions=40, steps=120, rate=None, outbox_bytes=outbox)  # producers as fast as they can
    seen: dict[str, float] = {}

    def wal_bytes() -> int:
        return os.path.getsize(f"{db}-wal") if os.path.exists(f"{db}-wal") else 0

    def fault(ingest: Ingest) -> None:
        t0 = time.monotonic()
        while holder.holding():
            seen["wal"] = max(seen.get("wal", 0), wal_bytes())
            report = ingest.report()
            seen["lag"] = max(seen.get("lag", 0.0), report["lag_s"])
            seen["waiting"] = max(seen.get("waiting", 0), report["waiting_for_lab"])
            time.sleep(0.05)
        seen["held"] = time.monotonic() - t0
        while threading.active_count() > 3 and ingest.steps_total < 40 * 120:
            seen["wal"] = max(seen.get("wal", 0), wal_bytes())
            time.sleep(0.02)

    with Repository(db) as repo:
        holder = WriteLockHolder(db, 1.5)  # started ahead: it takes the lock the moment it is told
        # the lock taken before the lab drains (a lab saturated by the flood starves another writer's lock)
        result = run_load(repo, load, free_port=free_port, before=holder.take, during=fault)
        step_size = step(1).rows.nbytes
        # nothing lost: every step of every session, in order, each with its snapshot where sent
        for sid in range(1, 41):
            assert stored_ls(repo, sid) == list(range(1, 121))
            assert repo.latest_snapshot(sid) is not None and repo.latest_snapshot(sid).l == 120  # type: ignore[union-attr]
        assert result.steps == 40 * 120
        assert repo.check()["ok"]
    # bounded on both sides: each node-side outbox within its bound (plus the one step that may exceed
    # it), the lab's held drains within sessions × DRAIN_BYTES
    assert result.outbox_peak_bytes <= outbox + step_size
    assert result.lab_in_flight_peak_bytes <= load.sessions * DRAIN_BYTES
    # and said: the lag grew with the hold, sessions were seen waiting for the lab
    assert seen["held"] >= 1.0 and seen["lag"] >= 1.0
    assert result.max_waiting >= 1 or seen["waiting"] >= 1
    # and the WAL stays bounded although the writer never paused (it restarts it between transactions)
    # (without the restart: ~120 MB; the margin is the checkpointer's pass and the group commits meanwhile)
    assert seen["wal"] <= storage.writer.WAL_RESTART_BYTES + 32 * 2**20, seen["wal"]
