"""The repository: the lab's database in the language of the domain. No SQL outside ``storage/``.

Writes go through the single ``Writer`` thread, one transaction each; reads use read-only connections,
one per calling thread, and see consistent WAL snapshots while the writer writes.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from storage.blobs import array, blob, block_from_row, concatenate, sample_row
from storage.connection import BUSY_TIMEOUT_MS, open_reader, translate
from storage.errors import NotFoundError, StorageError
from storage.records import (
    PAUSE_CAUSES,
    SESSION_STATUSES,
    ExperimentRecord,
    SampleBlock,
    SessionRecord,
    Snapshot,
    SweepRecord,
)
from storage.writer import Writer

_SESSION_COLUMNS = "id, experiment_id, plant, source, algorithm, config, seed, status, created_at, started_at, finished_at, error, paused_by"
# what a session's summary needs beyond its row, each an indexed lookup (no curve or snapshot is loaded):
# trajectories, samples, the latest evaluation's return, the latest snapshot's updates and exploration
_SESSION_SUMMARY = (
    "(SELECT COUNT(*) FROM trajectories t WHERE t.session_id = s.id), "
    "(SELECT SUM(length) FROM trajectories t WHERE t.session_id = s.id), "
    "(SELECT average_return FROM evaluations e WHERE e.session_id = s.id ORDER BY l DESC LIMIT 1), "
    "(SELECT updates || ' ' || exploration FROM snapshots p WHERE p.session_id = s.id ORDER BY l DESC LIMIT 1), "
    "(SELECT MAX(average_return) FROM evaluations e WHERE e.session_id = s.id)"
)
_SNAPSHOT_COLUMNS = "l, interaction_time, theta, theta_shape, state, updates, exploration"


def _event(c: sqlite3.Connection, session_id: int | None, level: str, kind: str, message: str) -> None:
    """One line of a session's event log, in the transaction of what it tells."""
    c.execute(
        "INSERT INTO events (session_id, at, level, kind, message) VALUES (?, ?, ?, ?, ?)",
        (session_id, time.time(), level, kind, message),
    )


def _snapshot(row: tuple[Any, ...]) -> Snapshot:
    l, t, theta, shape, state, updates, exploration = row
    return Snapshot(
        int(l),
        float(t),
        array(theta, "float64", tuple(json.loads(shape))),
        json.loads(state),
        int(updates),
        json.loads(exploration),
    )


_SWEEP_COLUMNS = "id, name, plant, algorithm, spec, points, created_at"


def _sweep(row: tuple[Any, ...]) -> SweepRecord:
    i, name, plant, algorithm, spec, points, created = row
    return SweepRecord(i, name, plant, algorithm, json.loads(spec), json.loads(points), created)


def _next_id(c: sqlite3.Connection, table: str) -> int:
    """The next id of ``table``, never one handed out before (deleted ones included)."""
    row = c.execute(
        f"UPDATE id_sequence SET last = MAX(last, (SELECT COALESCE(MAX(id), 0) FROM {table})) + 1 "
        "WHERE name = ? RETURNING last",
        (table,),
    ).fetchone()
    return int(row[0])


class Repository:
    def __init__(self, path: Path | str, *, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> None:
        self.path = Path(path)
        self.busy_timeout_ms = busy_timeout_ms
        self._writer = Writer(self.path, busy_timeout_ms)
        self._local = threading.local()

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> Repository:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # --- connections -------------------------------------------------------------------------------
    def _reader(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = open_reader(self.path, self.busy_timeout_ms)
            self._local.conn = conn
        return conn

    def _read(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        try:
            return self._reader().execute(sql, args).fetchall()
        except sqlite3.OperationalError as exc:
            if "disk I/O error" not in str(exc):
                raise translate(exc, self.path, self.busy_timeout_ms) from exc
            # Another process's last connection checkpointed and removed the WAL index under this
            # read-only connection (it cannot recreate it): open a fresh one and read again, once.
            self._local.conn = None
            try:
                return self._reader().execute(sql, args).fetchall()
            except sqlite3.Error as again:
                raise translate(again, self.path, self.busy_timeout_ms) from again
        except sqlite3.Error as exc:
            raise translate(exc, self.path, self.busy_timeout_ms) from exc

    # --- experiments and sessions ------------------------------------------------------------------
    def create_experiment(
        self, *, name: str, plant: str, algorithms: list[str], runs: int, params: dict[str, Any]
    ) -> int:
        def job(c: sqlite3.Connection) -> int:
            eid = _next_id(c, "experiments")
            c.execute(
                "INSERT INTO experiments (id, name, plant, algorithms, runs, params, created_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (eid, name, plant, json.dumps(algorithms), runs, json.dumps(params), time.time()),
            )
            return eid

        return self._writer.run(job)

    def get_experiment(self, experiment_id: int) -> ExperimentRecord:
        rows = self._read(
            "SELECT id, name, plant, algorithms, runs, params, created_at FROM experiments WHERE id = ?",
            (experiment_id,),
        )
        if not rows:
            raise NotFoundError(f"experiment {experiment_id} does not exist")
        i, name, plant, algs, runs, params, created = rows[0]
        return ExperimentRecord(i, name, plant, json.loads(algs), runs, json.loads(params), created)

    def list_experiments(
        self, *, offset: int = 0, limit: int = 100
    ) -> list[tuple[ExperimentRecord, dict[str, int]]]:
        """Experiments newest first, each with its sessions counted by status."""
        rows = self._read(
            "SELECT id, name, plant, algorithms, runs, params, created_at FROM experiments ORDER BY id DESC "
            "LIMIT ? OFFSET ?",
            (limit, offset),
        )
        out = []
        for i, name, plant, algs, runs, params, created in rows:
            counts = dict(
                self._read(
                    "SELECT status, COUNT(*) FROM sessions WHERE experiment_id = ? GROUP BY status", (i,)
                )
            )
            record = ExperimentRecord(i, name, plant, json.loads(algs), runs, json.loads(params), created)
            out.append((record, {str(k): int(v) for k, v in counts.items()}))
        return out

    def create_sweep(
        self, *, name: str, plant: str, algorithm: str, spec: dict[str, Any], points: list[dict[str, Any]]
    ) -> int:
        def job(c: sqlite3.Connection) -> int:
            sweep_id = _next_id(c, "sweeps")
            c.execute(
                "INSERT INTO sweeps (id, name, plant, algorithm, spec, points, created_at) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (sweep_id, name, plant, algorithm, json.dumps(spec), json.dumps(points), time.time()),
            )
            return sweep_id

        return self._writer.run(job)

    def get_sweep(self, sweep_id: int) -> SweepRecord:
        rows = self._read(f"SELECT {_SWEEP_COLUMNS} FROM sweeps WHERE id = ?", (sweep_id,))
        if not rows:
            raise NotFoundError(f"sweep {sweep_id} does not exist")
        return _sweep(rows[0])

    def list_sweeps(self, *, offset: int = 0, limit: int = 100) -> list[SweepRecord]:
        rows = self._read(
            f"SELECT {_SWEEP_COLUMNS} FROM sweeps ORDER BY id DESC LIMIT ? OFFSET ?", (limit, offset)
        )
        return [_sweep(r) for r in rows]

    def create_session(
        self,
        *,
        plant: str,
        algorithm: str,
        config: dict[str, Any],
        seed: int,
        source: str = "simulated",
        experiment_id: int | None = None,
    ) -> int:
        def job(c: sqlite3.Connection) -> int:
            sid = _next_id(c, "sessions")
            c.execute(
                "INSERT INTO sessions (id, experiment_id, plant, source, algorithm, config, seed, status, created_at) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, 'created', ?)",
                (sid, experiment_id, plant, source, algorithm, json.dumps(config), seed, time.time()),
            )
            _event(c, sid, "info", "status", "created")
            return sid

        return self._writer.run(job)

    def set_status(
        self,
        session_id: int,
        status: str,
        *,
        error: str | None = None,
        paused_by: str | None = None,
        unless: tuple[str, ...] = (),
    ) -> bool:
        """Set a session's status (and, for 'paused', why). With ``unless``, leave a session whose status is
        one of those as it is (a worker must not overwrite the server's 'stopped'). True when written."""
        if status not in SESSION_STATUSES:
            raise ValueError(f"status: unknown {status!r}; allowed: {list(SESSION_STATUSES)}")
        if paused_by is not None and paused_by not in PAUSE_CAUSES:
            raise ValueError(f"paused_by: unknown {paused_by!r}; allowed: {list(PAUSE_CAUSES)}")
        if status == "paused" and paused_by is None:
            paused_by = "user"

        def job(c: sqlite3.Connection) -> bool:
            now = time.time()
            guard = f" AND status NOT IN ({', '.join('?' * len(unless))})" if unless else ""
            cur = c.execute(
                # a pause says its own reason (none for a user's); other statuses keep the last error
                "UPDATE sessions SET status = ?, error = CASE WHEN ? IN ('running', 'paused') THEN ? "
                "ELSE COALESCE(?, error) END, paused_by = ? WHERE id = ?" + guard,
                (status, status, error, error, paused_by, session_id, *unless),
            )
            exists = (
                cur.rowcount > 0 or c.execute("SELECT 1 FROM sessions WHERE id = ?", (session_id,)).fetchone()
            )
            if cur.rowcount == 0 and unless and exists:
                return False
            if cur.rowcount == 0:
                raise NotFoundError(f"session {session_id} does not exist")
            if status == "running":
                c.execute(
                    "UPDATE sessions SET started_at = COALESCE(started_at, ?) WHERE id = ?", (now, session_id)
                )
            if status in ("finished", "stopped", "failed"):
                c.execute("UPDATE sessions SET finished_at = ? WHERE id = ?", (now, session_id))
            level = "error" if status == "failed" else "info"
            _event(c, session_id, level, "status", status if error is None else f"{status}: {error}")
            return True

        return bool(self._writer.run(job))

    def _session(self, row: tuple[Any, ...]) -> SessionRecord:
        rec = SessionRecord(*row[:13])
        rec.config = json.loads(row[5])
        rec.trajectories, rec.samples = int(row[13] or 0), int(row[14] or 0)
        rec.latest_return = None if row[15] is None else float(row[15])
        if row[16] is not None:
            updates, _, exploration = str(row[16]).partition(" ")
            rec.updates = int(float(updates or 0))
            rec.exploration = json.loads(exploration or "{}")
        rec.best_return = None if row[17] is None else float(row[17])
        return rec

    def get_session(self, session_id: int) -> SessionRecord:
        rows = self._read(
            f"SELECT {_SESSION_COLUMNS}, {_SESSION_SUMMARY} FROM sessions s WHERE id = ?",
            (session_id,),
        )
        if not rows:
            raise NotFoundError(f"session {session_id} does not exist")
        return self._session(rows[0])

    def session_exists(self, session_id: int) -> bool:
        return bool(self._read("SELECT 1 FROM sessions WHERE id = ?", (session_id,)))

    def list_sessions(
        self,
        *,
        status: str | None = None,
        plant: str | None = None,
        algorithm: str | None = None,
        experiment_id: int | None = None,
        offset: int = 0,
        limit: int = 100,
    ) -> list[SessionRecord]:
        if offset < 0 or limit < 0:
            raise ValueError("offset and limit must be ≥ 0")
        where, args = [], []
        for column, value in (
            ("status", status),
            ("plant", plant),
            ("algorithm", algorithm),
            ("experiment_id", experiment_id),
        ):
            if value is not None:
                where.append(f"{column} = ?")
                args.append(value)
        clause = f"WHERE {' AND '.join(where)}" if where else ""
        rows = self._read(
            f"SELECT {_SESSION_COLUMNS}, {_SESSION_SUMMARY} FROM sessions s {clause} ORDER BY id LIMIT ? OFFSET ?",
            (*args, limit, offset),
        )
        return [self._session(r) for r in rows]

    def delete_session(self, session_id: int) -> None:
        def job(c: sqlite3.Connection) -> None:
            if c.execute("DELETE FROM sessions WHERE id = ?", (session_id,)).rowcount == 0:
                raise NotFoundError(f"session {session_id} does not exist")

        self._writer.run(job)

    # --- the learning record -----------------------------------------------------------------------
    def add_trajectory(
        self,
        session_id: int,
        block: SampleBlock,
        *,
        outcome: str | None = None,
        timing: dict[str, Any] | None = None,
        actions: str | None = None,
    ) -> None:
        """A trajectory and all its samples, in one transaction. ``actions`` says whose word the stored
        actions are: 'applied' (the rig reported them), 'sent' (the lab's, unverified), None (a simulator)."""
        block.validate()
        row = sample_row(session_id, block)
        start = blob(block.x[0] if block.count else np.zeros(block.x.shape[1]), "float64")

        def job(c: sqlite3.Connection) -> None:
            c.execute(
                "INSERT INTO trajectories (session_id, l, first_k, length, start_state, outcome, timing, created_at, "
                "fault, actions) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    session_id,
                    block.l,
                    block.first_k,
                    block.count,
                    start,
                    outcome,
                    None if timing is None else json.dumps(timing),
                    time.time(),
                    block.fault,
                    actions,
                ),
            )
            c.execute("INSERT INTO samples VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", row)

        self._writer.run(job)

    def add_snapshot(self, session_id: int, snapshot: Snapshot) -> None:
        theta = np.asarray(snapshot.theta, dtype=np.float64)

        def job(c: sqlite3.Connection) -> None:
            c.execute(
                "INSERT OR REPLACE INTO snapshots (session_id, l, interaction_time, theta, theta_shape, state, "
                "created_at, updates, exploration) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    session_id,
                    snapshot.l,
                    snapshot.interaction_time,
                    blob(theta, "float64"),
                    json.dumps(list(theta.shape)),
                    json.dumps(snapshot.state),
                    time.time(),
                    int(snapshot.updates),
                    json.dumps(snapshot.exploration),
                ),
            )

        self._writer.run(job)

    def latest_snapshot(self, session_id: int) -> Snapshot | None:
        rows = self._read(
            f"SELECT {_SNAPSHOT_COLUMNS} FROM snapshots WHERE session_id = ? ORDER BY l DESC LIMIT 1",
            (session_id,),
        )
        return _snapshot(rows[0]) if rows else None

    def snapshot_at(self, session_id: int, l: int) -> Snapshot | None:
        """The snapshot taken after trajectory l, or None."""
        rows = self._read(
            f"SELECT {_SNAPSHOT_COLUMNS} FROM snapshots WHERE session_id = ? AND l = ?", (session_id, l)
        )
        return _snapshot(rows[0]) if rows else None

    def add_evaluation(
        self,
        session_id: int,
        *,
        l: int,
        interaction_time: float,
        average_return: float,
        returns: list[float],
        extra: dict[str, Any] | None = None,
    ) -> None:
        if not np.isfinite(average_return):
            raise ValueError(
                f"evaluation of session {session_id} at l = {l}: average return is {average_return}"
            )

        def job(c: sqlite3.Connection) -> None:
            c.execute(
                "INSERT OR REPLACE INTO evaluations VALUES (?, ?, ?, ?, ?, ?)",
                (
                    session_id,
                    l,
                    interaction_time,
                    average_return,
                    json.dumps(returns),
                    None if extra is None else json.dumps(extra),
                ),
            )

        self._writer.run(job)

    def log_event(self, session_id: int | None, level: str, kind: str, message: str) -> None:
        self._writer.run(lambda c: _event(c, session_id, level, kind, message))

    def events(self, session_id: int, since_id: int = 0) -> list[dict[str, Any]]:
        rows = self._read(
            "SELECT id, at, level, kind, message FROM events WHERE session_id = ? AND id > ? ORDER BY id",
            (session_id, since_id),
        )
        return [dict(zip(("id", "at", "level", "kind", "message"), r, strict=True)) for r in rows]

    def curve(self, session_id: int, since: int = -1) -> list[dict[str, Any]]:
        """Evaluation points with trajectory index l > since, in order."""
        rows = self._read(
            "SELECT l, interaction_time, average_return FROM evaluations WHERE session_id = ? AND l > ? ORDER BY l",
            (session_id, since),
        )
        return [{"l": l, "interaction_time": t, "return": r} for l, t, r in rows]

    def evaluations(self, session_id: int) -> list[dict[str, Any]]:
        """Every evaluation point in full: l, interaction time, average and per-state returns, and what else
        the evaluation recorded (horizon; outcomes per start state for episodic plants)."""
        rows = self._read(
            "SELECT l, interaction_time, average_return, returns, extra FROM evaluations "
            "WHERE session_id = ? ORDER BY l",
            (session_id,),
        )
        return [
            {
                "l": l,
                "interaction_time": t,
                "return": r,
                "returns": json.loads(rs),
                **({} if extra is None else json.loads(extra)),
            }
            for l, t, r, rs, extra in rows
        ]

    def blocks(self, session_id: int, *, from_l: int = 0, to_l: int | None = None) -> list[SampleBlock]:
        """The sample blocks of trajectories from_l ≤ l ≤ to_l, in order."""
        rows = self._read(
            "SELECT s.l, s.first_k, s.count, s.state_dim, s.action_dim, s.x, s.u, s.x_next, s.r, s.u_index, "
            "s.u_next_index, s.terminal, s.applied_differs, t.fault FROM samples s JOIN trajectories t "
            "ON t.session_id = s.session_id AND t.l = s.l WHERE s.session_id = ? AND s.l >= ? AND s.l <= ? ORDER BY s.l",
            (session_id, from_l, to_l if to_l is not None else 2**62),
        )
        return [block_from_row(row) for row in rows]

    def sample_page(self, session_id: int, offset: int, limit: int) -> tuple[int, dict[str, np.ndarray]]:
        """(total, the samples offset … offset + limit − 1 as arrays): reads only the blocks that hold them
        (the row index of each block comes from the small (l, count) columns, not the blobs)."""
        rows = self._read("SELECT l, count FROM samples WHERE session_id = ? ORDER BY l", (session_id,))
        counts = np.array([r[1] for r in rows], dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)]) if len(rows) else np.zeros(1, np.int64)
        total = int(starts[-1])
        end = min(offset + limit, total)
        if offset >= end:
            return total, concatenate([])
        first = int(np.searchsorted(starts, offset, side="right") - 1)
        last = int(np.searchsorted(starts, end, side="left") - 1)
        blocks = self.blocks(session_id, from_l=int(rows[first][0]), to_l=int(rows[last][0]))
        arrays = concatenate(blocks)
        skip = offset - int(starts[first])
        return total, {name: a[skip : skip + end - offset] for name, a in arrays.items()}

    def load_samples(self, session_id: int) -> dict[str, np.ndarray]:
        """Every sample of a session as contiguous arrays: k, l, tau, x, u, x_next, r, u_index, u_next_index, terminal."""
        return concatenate(self.blocks(session_id))

    def trajectories(self, session_id: int) -> list[dict[str, Any]]:
        rows = self._read(
            "SELECT l, first_k, length, outcome, timing, fault, actions FROM trajectories WHERE session_id = ? ORDER BY l",
            (session_id,),
        )
        return [
            {
                "l": l,
                "first_k": k,
                "length": n,
                "outcome": o,
                "timing": None if t is None else json.loads(t),
                "fault": fault,
                "learned_from": fault is None,
                "action_source": actions,
            }
            for l, k, n, o, t, fault, actions in rows
        ]

    def paused_by(self, causes: tuple[str, ...]) -> list[SessionRecord]:
        """Paused sessions whose pause has one of these causes (indexed)."""
        rows = self._read(
            f"SELECT {_SESSION_COLUMNS}, 0, 0, NULL, NULL, NULL FROM sessions WHERE status = 'paused' AND paused_by IN "
            f"({', '.join('?' * len(causes))}) ORDER BY id",
            causes,
        )
        return [self._session(r) for r in rows]

    def discard_after(self, session_id: int, l: int) -> int:
        """Delete the trajectories (with samples), evaluations and snapshots after trajectory l: what a
        resume from the snapshot at l collects again. Returns the number of trajectories removed."""

        def job(c: sqlite3.Connection) -> int:
            n = c.execute("DELETE FROM trajectories WHERE session_id = ? AND l > ?", (session_id, l)).rowcount
            c.execute("DELETE FROM evaluations WHERE session_id = ? AND l > ?", (session_id, l))
            c.execute("DELETE FROM snapshots WHERE session_id = ? AND l > ?", (session_id, l))
            if n:
                _event(
                    c,
                    session_id,
                    "warning",
                    "resume",
                    f"discarded {n} trajectories after l = {l} (no snapshot)",
                )
            return int(n)

        return self._writer.run(job)

    def interrupt_running(self) -> list[int]:
        """Sessions left running or queued by a server that died: mark them interrupted (resumable)."""
        rows = self._read("SELECT id FROM sessions WHERE status IN ('running', 'queued')")
        ids = [int(r[0]) for r in rows]
        for sid in ids:
            self.set_status(sid, "interrupted", error="the server stopped while this session ran")
        return ids

    # --- maintenance -------------------------------------------------------------------------------
    def check(self) -> dict[str, Any]:
        """Integrity check, schema version and row counts."""
        rows = self._read("PRAGMA integrity_check")
        counts = {
            table: int(self._read(f"SELECT COUNT(*) FROM {table}")[0][0])
            for table in (
                "experiments",
                "sweeps",
                "sessions",
                "trajectories",
                "samples",
                "snapshots",
                "evaluations",
                "events",
            )
        }
        samples = int(self._read("SELECT COALESCE(SUM(count), 0) FROM samples")[0][0])
        version = int(self._read("PRAGMA user_version")[0][0])
        return {
            "integrity": [r[0] for r in rows],
            "ok": rows == [("ok",)],
            "schema_version": version,
            "rows": counts,
            "samples": samples,
        }

    def vacuum(self) -> None:
        def job(c: sqlite3.Connection) -> None:
            c.execute("COMMIT")  # VACUUM cannot run inside a transaction
            c.execute("VACUUM")
            c.execute("BEGIN")

        self._writer.run(job)

    def checkpoint(self) -> None:
        def job(c: sqlite3.Connection) -> None:
            c.execute("COMMIT")
            c.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            c.execute("BEGIN")

        self._writer.run(job)


__all__ = ["Repository", "StorageError"]
