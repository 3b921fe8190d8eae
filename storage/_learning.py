"""The learning record of a session: trajectories with their samples, snapshots, evaluations. Every write
a run makes carries the run's epoch and is refused once another run owns the session."""

from __future__ import annotations

import json
import sqlite3
from typing import Any

import numpy as np

from storage._base import RepositoryBase, event, fence
from storage.blobs import array, block_from_row, concatenate
from storage.records import SampleBlock, Snapshot
from storage.steps import StepRows, evaluation_row, snapshot_row, trajectory_rows

_SNAPSHOT_COLUMNS = "l, interaction_time, theta, theta_shape, state, updates, exploration"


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


_INSERT_TRAJECTORY = (
    "INSERT INTO trajectories (session_id, l, first_k, length, start_state, outcome, timing, created_at, fault, "
    "actions) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
_INSERT_SAMPLES = "INSERT INTO samples VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
_INSERT_SNAPSHOT = (
    "INSERT OR REPLACE INTO snapshots (session_id, l, interaction_time, theta, theta_shape, state, created_at, "
    "updates, exploration) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
_INSERT_EVALUATION = "INSERT OR REPLACE INTO evaluations VALUES (?, ?, ?, ?, ?, ?)"


def _insert_steps(c: sqlite3.Connection, session_id: int, steps: list[StepRows]) -> None:
    c.executemany(
        _INSERT_TRAJECTORY, [(session_id, *s.trajectory) for s in steps if s.trajectory is not None]
    )
    c.executemany(_INSERT_SAMPLES, [(session_id, *s.samples) for s in steps if s.samples is not None])
    c.executemany(_INSERT_EVALUATION, [(session_id, *e) for s in steps for e in s.evaluations])
    c.executemany(_INSERT_SNAPSHOT, [(session_id, *s.snapshot) for s in steps if s.snapshot is not None])
    c.executemany(
        "INSERT OR REPLACE INTO metrics (session_id, name, l, value) VALUES (?, ?, ?, ?)",
        [(session_id, *m) for s in steps for m in s.metrics],
    )


class LearningStore(RepositoryBase):
    def add_trajectory(
        self,
        session_id: int,
        block: SampleBlock,
        *,
        outcome: str | None = None,
        timing: dict[str, Any] | None = None,
        actions: str | None = None,
        epoch: int | None = None,
    ) -> None:
        """A trajectory and all its samples, in one transaction. ``actions`` says whose word the stored
        actions are: 'applied' (the rig reported them), 'sent' (the lab's, unverified), None (a simulator).
        ``epoch``: the run's (``begin_run``); a stale run's write is refused."""
        trajectory, samples = trajectory_rows(block, outcome=outcome, timing=timing, actions=actions)
        self.add_steps(session_id, [StepRows(block.l, trajectory, samples)], epoch=epoch)

    def add_snapshot(self, session_id: int, snapshot: Snapshot, *, epoch: int | None = None) -> None:
        self.add_steps(session_id, [StepRows(snapshot.l, snapshot=snapshot_row(snapshot))], epoch=epoch)

    def add_steps(self, session_id: int, steps: list[StepRows], *, epoch: int | None = None) -> None:
        """Steps made elsewhere (``storage.steps``), checked and inserted as they are, in one transaction,
        which the writer may group with other sessions' (a group commit: each session's steps commit whole
        or not at all, a fenced run's refused without touching the others')."""
        for step in steps:
            step.check()

        def job(c: sqlite3.Connection) -> None:
            fence(c, session_id, epoch)
            _insert_steps(c, session_id, steps)

        self._writer.run(job, group=True)

    def metrics(self, session_id: int, *, since: int = -1) -> dict[str, dict[str, list[Any]]]:
        """Each series a session's learning stages reported, by name: its trajectories ``l``, the samples
        collected by the end of each (``k``, for an interaction-time axis) and the values."""
        rows = self._read(
            "SELECT m.name, m.l, m.value, t.first_k + t.length FROM metrics m LEFT JOIN trajectories t "
            "ON t.session_id = m.session_id AND t.l = m.l WHERE m.session_id = ? AND m.l > ? ORDER BY m.name, m.l",
            (session_id, since),
        )
        out: dict[str, dict[str, list[Any]]] = {}
        for name, l, value, k in rows:
            series = out.setdefault(name, {"l": [], "k": [], "value": []})
            series["l"].append(int(l))
            series["k"].append(None if k is None else int(k))
            series["value"].append(float(value))
        return out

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
        epoch: int | None = None,
    ) -> None:
        if not np.isfinite(average_return):
            raise ValueError(
                f"evaluation of session {session_id} at l = {l}: average return is {average_return}"
            )
        row = evaluation_row(
            l=l,
            interaction_time=interaction_time,
            average_return=average_return,
            returns=returns,
            extra=extra,
        )
        self.add_steps(session_id, [StepRows(l, evaluations=[row])], epoch=epoch)

    def curve(self, session_id: int, since: int = -1, *, compute: bool = False) -> list[dict[str, Any]]:
        """Evaluation points with trajectory index l > since, in order. With ``compute``, each also says the
        updates made by then and the session's compute (wall) seconds (None where they were not kept: the
        updates fall back to the snapshot after the same trajectory)."""
        if not compute:
            rows = self._read(
                "SELECT l, interaction_time, average_return FROM evaluations WHERE session_id = ? AND l > ? "
                "ORDER BY l",
                (session_id, since),
            )
            return [{"l": l, "interaction_time": t, "return": r} for l, t, r in rows]
        rows = self._read(
            "SELECT e.l, e.interaction_time, e.average_return, "
            "COALESCE(json_extract(e.extra, '$.updates'), p.updates), json_extract(e.extra, '$.compute.wall') "
            "FROM evaluations e LEFT JOIN snapshots p ON p.session_id = e.session_id AND p.l = e.l "
            "WHERE e.session_id = ? AND e.l > ? ORDER BY e.l",
            (session_id, since),
        )
        return [
            {"l": l, "interaction_time": t, "return": r, "updates": u, "wall": w} for l, t, r, u, w in rows
        ]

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
            "s.u_next_index, s.terminal, s.applied_differs, s.broken, t.fault FROM samples s JOIN trajectories t "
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

    def discard_after(self, session_id: int, l: int, *, epoch: int | None = None) -> int:
        """Delete the trajectories (with samples), evaluations and snapshots after trajectory l: what a
        resume from the snapshot at l collects again. Returns the number of trajectories removed."""

        def job(c: sqlite3.Connection) -> int:
            fence(c, session_id, epoch)
            n = c.execute("DELETE FROM trajectories WHERE session_id = ? AND l > ?", (session_id, l)).rowcount
            c.execute("DELETE FROM evaluations WHERE session_id = ? AND l > ?", (session_id, l))
            c.execute("DELETE FROM snapshots WHERE session_id = ? AND l > ?", (session_id, l))
            c.execute("DELETE FROM metrics WHERE session_id = ? AND l > ?", (session_id, l))
            if n:
                event(
                    c,
                    session_id,
                    "warning",
                    "resume",
                    f"discarded {n} trajectories after l = {l} (no snapshot)",
                    {"discarded": int(n), "after_l": l},
                )
            return int(n)

        return self._writer.run(job)
