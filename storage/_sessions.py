"""Sessions: their rows, the status machine's writes, run epochs (fencing), placement, the event log."""

from __future__ import annotations

import json
import sqlite3
import time
from typing import Any

from storage._base import RepositoryBase, event, fence, next_id
from storage.errors import NotFoundError
from storage.records import PAUSE_CAUSES, SESSION_STATUSES, SessionRecord

SESSION_COLUMNS = (
    "id, experiment_id, plant, source, algorithm, config, seed, status, created_at, started_at, finished_at, "
    "error, paused_by, epoch, placement, name, tags, notes, plant_fingerprint"
)
# what a session's summary needs beyond its row, each an indexed lookup (no curve or snapshot is loaded):
# trajectories, samples, the latest evaluation's return, the latest snapshot's updates and exploration
SESSION_SUMMARY = (
    "(SELECT COUNT(*) FROM trajectories t WHERE t.session_id = s.id), "
    "(SELECT SUM(length) FROM trajectories t WHERE t.session_id = s.id), "
    "(SELECT average_return FROM evaluations e WHERE e.session_id = s.id ORDER BY l DESC LIMIT 1), "
    "(SELECT updates || ' ' || exploration FROM snapshots p WHERE p.session_id = s.id ORDER BY l DESC LIMIT 1), "
    "(SELECT MAX(average_return) FROM evaluations e WHERE e.session_id = s.id), "
    # what the run belongs to, by name: an experiment's, and the sweep whose point that experiment is
    "(SELECT name FROM experiments x WHERE x.id = s.experiment_id), "
    "CASE WHEN s.experiment_id IS NULL THEN NULL ELSE (SELECT w.id FROM sweeps w, json_each(w.points) p "
    "WHERE json_extract(p.value, '$.experiment') = s.experiment_id LIMIT 1) END, "
    # the plant it ran, as recorded: its sampling time and origin (readable when the plug-in is gone)
    "(SELECT json_extract(v.spec, '$.ts') || ' ' || v.origin FROM plant_versions v "
    "WHERE v.fingerprint = s.plant_fingerprint)"
)
_NO_SUMMARY = "0, 0, NULL, NULL, NULL, NULL, NULL, NULL"
_EVENT_COLUMNS = ("id", "at", "level", "kind", "message", "data")


class Unset:
    """A field ``annotate`` leaves as it is (None is a value: no name)."""


UNSET = Unset()


def session_from_row(row: tuple[Any, ...]) -> SessionRecord:
    rec = SessionRecord(*row[:13])
    rec.config = json.loads(row[5])
    rec.epoch = int(row[13])
    rec.placement = None if row[14] is None else json.loads(row[14])
    rec.name, rec.tags, rec.notes = row[15], json.loads(row[16] or "[]"), row[17] or ""
    rec.plant_fingerprint = row[18]
    rec.trajectories, rec.samples = int(row[19] or 0), int(row[20] or 0)
    rec.latest_return = None if row[21] is None else float(row[21])
    if row[22] is not None:
        updates, _, exploration = str(row[22]).partition(" ")
        rec.updates = int(float(updates or 0))
        rec.exploration = json.loads(exploration or "{}")
    rec.best_return = None if row[23] is None else float(row[23])
    rec.experiment_name = row[24]
    rec.sweep_id = None if row[25] is None else int(row[25])
    if row[26] is not None:
        ts, _, origin = str(row[26]).partition(" ")
        rec.plant_ts, rec.plant_origin = float(ts), json.loads(origin)
    return rec


def record_plant(c: sqlite3.Connection, identity: dict[str, Any] | None) -> str | None:
    """Keep a plant's spec and origin under its fingerprint (once); the fingerprint, or None."""
    if identity is None:
        return None
    fingerprint = str(identity["fingerprint"])
    c.execute(
        "INSERT OR IGNORE INTO plant_versions (fingerprint, name, origin, spec, recorded_at) VALUES (?, ?, ?, ?, ?)",
        (
            fingerprint,
            str(identity["name"]),
            json.dumps(identity["origin"]),
            json.dumps(identity["spec"], allow_nan=False),
            time.time(),
        ),
    )
    return fingerprint


class SessionStore(RepositoryBase):
    def plant_version(self, fingerprint: str) -> dict[str, Any] | None:
        """The plant a fingerprint stands for, as recorded: name, origin, spec (None: never recorded)."""
        rows = self._read(
            "SELECT name, origin, spec, recorded_at FROM plant_versions WHERE fingerprint = ?", (fingerprint,)
        )
        if not rows:
            return None
        name, origin, spec, at = rows[0]
        return {
            "fingerprint": fingerprint,
            "name": name,
            "origin": json.loads(origin),
            "spec": json.loads(spec),
            "recorded_at": at,
        }

    def create_session(
        self,
        *,
        plant: str,
        algorithm: str,
        config: dict[str, Any],
        seed: int,
        source: str = "simulated",
        experiment_id: int | None = None,
        plant_identity: dict[str, Any] | None = None,
    ) -> int:
        """A new session; ``plant_identity`` (name, origin, spec, fingerprint) ties it to the exact plant."""

        def job(c: sqlite3.Connection) -> int:
            sid = next_id(c, "sessions")
            fingerprint = record_plant(c, plant_identity)
            c.execute(
                "INSERT INTO sessions (id, experiment_id, plant, source, algorithm, config, seed, status, "
                "created_at, plant_fingerprint) VALUES (?, ?, ?, ?, ?, ?, ?, 'created', ?, ?)",
                (
                    sid,
                    experiment_id,
                    plant,
                    source,
                    algorithm,
                    json.dumps(config),
                    seed,
                    time.time(),
                    fingerprint,
                ),
            )
            event(c, sid, "info", "status", "created", {"status": "created"})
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
        epoch: int | None = None,
    ) -> bool:
        """Set a session's status (and, for 'paused', why). With ``unless``, leave a session whose status is
        one of those as it is (a worker must not overwrite the server's 'stopped'). With ``epoch``, the
        write of a run: refused (``FencedError``) once another run owns the session. True when written."""
        if status not in SESSION_STATUSES:
            raise ValueError(f"status: unknown {status!r}; allowed: {list(SESSION_STATUSES)}")
        if paused_by is not None and paused_by not in PAUSE_CAUSES:
            raise ValueError(f"paused_by: unknown {paused_by!r}; allowed: {list(PAUSE_CAUSES)}")
        if status == "paused" and paused_by is None:
            paused_by = "user"

        def job(c: sqlite3.Connection) -> bool:
            fence(c, session_id, epoch)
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
            level = "error" if status == "failed" else "warning" if status == "interrupted" else "info"
            data: dict[str, Any] = {"status": status}
            for key, value in (("error", error), ("paused_by", paused_by), ("epoch", epoch)):
                if value is not None:
                    data[key] = value
            event(c, session_id, level, "status", status if error is None else f"{status}: {error}", data)
            return True

        return bool(self._writer.run(job))

    # --- runs: who owns a session now --------------------------------------------------------------
    def begin_run(self, session_id: int, *, placement: dict[str, Any] | None = None) -> int:
        """A new run of the session (a start or resume): it takes the next epoch, which every write of
        the run carries; the writes of any earlier run are refused from now on. Returns the epoch."""

        def job(c: sqlite3.Connection) -> int:
            epoch = _next_epoch(c, session_id)
            event(c, session_id, "info", "epoch", f"run epoch {epoch} begins", {"epoch": epoch})
            if placement is not None:
                _place(c, session_id, placement, epoch)
            return epoch

        return int(self._writer.run(job))

    def fence_out(self, session_id: int, reason: str) -> int:
        """End the current run's ownership without starting another (its worker is gone or must be
        ignored): a later write of it is refused. Returns the new epoch."""

        def job(c: sqlite3.Connection) -> int:
            epoch = _next_epoch(c, session_id)
            event(c, session_id, "warning", "epoch", f"run fenced out: {reason}", {"epoch": epoch})
            return epoch

        return int(self._writer.run(job))

    def set_placement(self, session_id: int, placement: dict[str, Any], *, epoch: int | None = None) -> None:
        """Where the session's run goes (executor, host, node, pid): kept after it ends, and logged."""
        self._writer.run(lambda c: _place(c, session_id, placement, epoch))

    def add_to_placement(
        self, session_id: int, fields: dict[str, Any], *, epoch: int | None = None, logged: bool = True
    ) -> None:
        """More of where and how the run goes (its process; what the process learns only there, logged as
        its ``provenance``)."""
        self._writer.run(lambda c: _add_place(c, session_id, fields, epoch, logged))

    def get_session(self, session_id: int) -> SessionRecord:
        rows = self._read(
            f"SELECT {SESSION_COLUMNS}, {SESSION_SUMMARY} FROM sessions s WHERE id = ?",
            (session_id,),
        )
        if not rows:
            raise NotFoundError(f"session {session_id} does not exist")
        return session_from_row(rows[0])

    def session_exists(self, session_id: int) -> bool:
        return bool(self._read("SELECT 1 FROM sessions WHERE id = ?", (session_id,)))

    def annotate(
        self,
        session_id: int,
        *,
        name: str | Unset | None = UNSET,
        tags: list[str] | Unset = UNSET,
        notes: str | Unset = UNSET,
    ) -> None:
        """Set the user's name, tags or notes of a session (those given; any status: they are not the run's)."""
        changes = {
            k: json.dumps(v) if k == "tags" else v
            for k, v in (("name", name), ("tags", tags), ("notes", notes))
            if not isinstance(v, Unset)
        }

        def job(c: sqlite3.Connection) -> None:
            if changes:
                sets = ", ".join(f"{k} = ?" for k in changes)
                found = c.execute(f"UPDATE sessions SET {sets} WHERE id = ?", (*changes.values(), session_id))
            else:
                found = c.execute("SELECT 1 FROM sessions WHERE id = ?", (session_id,))
            if found.rowcount == 0 or (not changes and found.fetchone() is None):
                raise NotFoundError(f"session {session_id} does not exist")

        self._writer.run(job)

    def delete_session(self, session_id: int) -> None:
        def job(c: sqlite3.Connection) -> None:
            if c.execute("DELETE FROM sessions WHERE id = ?", (session_id,)).rowcount == 0:
                raise NotFoundError(f"session {session_id} does not exist")

        self._writer.run(job)

    def paused_by(self, causes: tuple[str, ...]) -> list[SessionRecord]:
        """Paused sessions whose pause has one of these causes (indexed)."""
        rows = self._read(
            f"SELECT {SESSION_COLUMNS}, {_NO_SUMMARY} FROM sessions WHERE status = 'paused' AND paused_by IN "
            f"({', '.join('?' * len(causes))}) ORDER BY id",
            causes,
        )
        return [session_from_row(r) for r in rows]

    def interrupt_running(self) -> list[int]:
        """Sessions left running or queued by a server that died: mark them interrupted (resumable) and
        fence their runs out, so that a worker the crash left behind can write nothing more."""
        rows = self._read("SELECT id FROM sessions WHERE status IN ('running', 'queued')")
        ids = [int(r[0]) for r in rows]
        for sid in ids:
            self.fence_out(sid, "the server stopped while this session ran")
            self.set_status(sid, "interrupted", error="the server stopped while this session ran")
        return ids

    # --- the event log -----------------------------------------------------------------------------
    def log_event(
        self,
        session_id: int | None,
        level: str,
        kind: str,
        message: str,
        data: dict[str, Any] | None = None,
    ) -> None:
        self._writer.run(lambda c: event(c, session_id, level, kind, message, data))

    def events(self, session_id: int, since_id: int = 0, limit: int = 10_000) -> list[dict[str, Any]]:
        """A session's lifecycle log in order: status changes with their reasons, run epochs,
        placements, resumes (``data`` holds each line's fields)."""
        rows = self._read(
            f"SELECT {', '.join(_EVENT_COLUMNS)} FROM events WHERE session_id = ? AND id > ? ORDER BY id LIMIT ?",
            (session_id, since_id, limit),
        )
        out = []
        for row in rows:
            item = dict(zip(_EVENT_COLUMNS, row, strict=True))
            item["data"] = None if item["data"] is None else json.loads(item["data"])
            out.append(item)
        return out


def _next_epoch(c: sqlite3.Connection, session_id: int) -> int:
    row = c.execute(
        "UPDATE sessions SET epoch = epoch + 1 WHERE id = ? RETURNING epoch", (session_id,)
    ).fetchone()
    if row is None:
        raise NotFoundError(f"session {session_id} does not exist")
    return int(row[0])


WHERE = ("executor", "host", "node", "pid")


def _add_place(
    c: sqlite3.Connection, session_id: int, fields: dict[str, Any], epoch: int | None, logged: bool
) -> None:
    fence(c, session_id, epoch)
    c.execute(
        "UPDATE sessions SET placement = json_patch(COALESCE(placement, '{}'), ?) WHERE id = ?",
        (json.dumps(fields), session_id),
    )
    if logged:
        message = "computes with " + ", ".join(map(str, fields.values()))
        event(c, session_id, "info", "provenance", message, {**fields, "epoch": epoch})


def _place(c: sqlite3.Connection, session_id: int, placement: dict[str, Any], epoch: int | None) -> None:
    fence(c, session_id, epoch)
    c.execute("UPDATE sessions SET placement = ? WHERE id = ?", (json.dumps(placement), session_id))
    # the log line says where; the machine and the code are in its fields (and the session's placement)
    where = ", ".join(f"{k} {placement[k]}" for k in WHERE if placement.get(k) is not None)
    event(c, session_id, "info", "placement", f"runs on {where}", {**placement, "epoch": epoch})
