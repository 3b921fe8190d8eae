"""Which rigs there are and what they say: the liveliness tokens under ``<prefix>/*/alive``, each rig's
``info`` (asked unconsolidated, so two rigs answering for one id show as a conflict), and the latest state
each one published. Zenoh keeps the tokens up to date; a background thread re-asks every online rig for its
info once a second and logs what changes (online, offline, conflict)."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from backend.lifecycle import lifecycle
from backend.rigs import protocol as p
from backend.rigs.info import info_problem
from backend.rigs.instances import ask_instances, collect_instances, distinct, rig_instances


@dataclass
class RigEntry:
    """What the lab knows of one rig id."""

    rig: str
    id_valid: bool
    """The id's form is right (1-64 ASCII letters, digits, '-', '_')."""
    online: bool = False
    info: dict[str, Any] | None = None
    instances: int = 0
    last_payload: bytes | None = None
    """The latest state message as it arrived: decoded only when asked for (every rig publishes at its Ts,
    and this runs in the server process)."""
    last_state_at: float | None = None  # time.monotonic() of its arrival
    invalid_reason: str | None = None
    info_problem: str | None = None
    """Why its latest info does not describe a rig the lab may run on (``backend.rigs.info``), or None."""
    since: float = field(default_factory=time.time)
    publishing: dict[int, float] = field(default_factory=dict)
    """Protocol 3: the instances whose states arrived, with when the latest did (time.monotonic())."""
    first_published: dict[int, float] = field(default_factory=dict)
    """When each instance's first state arrived: a rig restarted (its old instance silent before the new
    one's first state) is one rig, not two."""

    @property
    def valid(self) -> bool:
        """Sessions may run on it: its id is well formed and its info matches its plant."""
        return self.id_valid and self.info_problem is None

    @property
    def problem(self) -> str | None:
        return self.invalid_reason or self.info_problem

    @property
    def last_state(self) -> p.StateMessage | None:
        """The latest well-formed state, or None."""
        if self.last_payload is None:
            return None
        try:
            return p.decode_state(self.last_payload)
        except p.ProtocolError:
            return None

    TWIN_SECONDS = 2.0
    """A second instance's state keeps the id in conflict this long after it: a twin that went is forgotten."""

    def publishing_now(self) -> int:
        """How many protocol 3 instances publish side by side now: of those with a state within
        TWIN_SECONDS, the ones whose states overlap in time with another's (each published after the other
        began); an instance that went silent before the next one began (a restart) does not count twice."""
        now = time.monotonic()
        recent = [i for i, at in self.publishing.items() if now - at <= self.TWIN_SECONDS]
        if len(recent) <= 1:
            return len(recent)
        first = {i: self.first_published.get(i, self.publishing[i]) for i in recent}
        overlapping = {
            a
            for a in recent
            for b in recent
            if a != b and first[b] <= self.publishing[a] and first[a] <= self.publishing[b]
        }
        return max(1, len(overlapping))

    @property
    def instance_count(self) -> int:
        """How many rigs answer for the id as far as the lab can tell: by their info replies or their states."""
        return max(self.instances, self.publishing_now())

    @property
    def conflict(self) -> bool:
        """Two rigs answer for this id: two instances in the info replies, or (protocol 3) in the states —
        whatever their counters."""
        return self.instances > 1 or self.publishing_now() > 1

    def fresh(self, within: float) -> bool:
        """A state arrived within the last ``within`` seconds."""
        return self.last_state_at is not None and time.monotonic() - self.last_state_at <= within

    @property
    def idle(self) -> bool:
        """The latest state shows no trial running."""
        return self.last_state is not None and not self.last_state.flags & p.FLAG_TRIAL_RUNNING


MAX_RIGS = 1024
"""Rig ids tracked at most: a new id past it takes the place of the one offline longest; while every
tracked rig is online, a new id is not tracked (counted in ``untracked``)."""


class RigDirectory:
    REFRESH_SECONDS = 1.0
    INFO_TIMEOUT = 1.0
    """How long the background refresh waits for the info replies (asked of every online rig at once)."""

    def __init__(self, session: zenoh.Session, prefix: str = p.DEFAULT_PREFIX) -> None:
        self._session = session
        self._prefix = prefix
        self._rigs: dict[str, RigEntry] = {}
        self.untracked = 0
        """Messages of rig ids not tracked (the table was full of online rigs) or oversized states dropped."""
        self.on_state: Callable[[str], None] | None = None
        """Told each rig id whose state arrives (from Zenoh's thread: it must return at once)."""
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._wake = threading.Event()
        self._tokens = session.liveliness().declare_subscriber(
            f"{prefix}/*/alive", self._on_token, history=True
        )
        self._states = session.declare_subscriber(f"{prefix}/*/state", self._on_state)
        self._thread = threading.Thread(target=self._refresh_loop, name="erlab-rig-directory", daemon=True)
        self._thread.start()

    # --- Zenoh callbacks -----------------------------------------------------------------------------
    def _rig_of(self, key: str) -> str:
        parts = key[len(self._prefix) + 1 :].split("/") if key.startswith(self._prefix + "/") else []
        return parts[0] if len(parts) == 2 else ""

    def _entry(self, rig_id: str) -> RigEntry | None:
        """The id's entry, made if it is new (called under the lock); None when the table is full of online
        rigs: a flood of made-up ids must not grow the lab's memory."""
        entry = self._rigs.get(rig_id)
        if entry is None:
            if len(self._rigs) >= MAX_RIGS:
                offline = [e for e in self._rigs.values() if not e.online]
                if not offline:
                    self.untracked += 1
                    return None
                del self._rigs[min(offline, key=lambda e: e.since).rig]
            valid = p.valid_id(rig_id)
            entry = RigEntry(
                rig=rig_id,
                id_valid=valid,
                invalid_reason=None if valid else "not a valid rig id (1-64 ASCII letters, digits, '-', '_')",
            )
            self._rigs[rig_id] = entry
        return entry

    def _on_token(self, sample: zenoh.Sample) -> None:
        rig_id = self._rig_of(str(sample.key_expr))
        if not rig_id:
            return
        online = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            entry = self._entry(rig_id)
            if entry is None or entry.online == online:
                return
            entry.online, entry.since = online, time.time()
            if not online:
                entry.instances, entry.info = 0, None
        lifecycle("rig.online" if online else "rig.offline", rig=rig_id, valid=entry.valid)
        self._wake.set()

    def _on_state(self, sample: zenoh.Sample) -> None:
        rig_id = self._rig_of(str(sample.key_expr))
        if not rig_id:
            return
        if len(sample.payload) > p.MAX_STATE_BYTES:
            self.untracked += 1  # not even copied: a 20 MB "state" must not sit in the lab's memory
            return
        payload = sample.payload.to_bytes()
        with self._lock:
            entry = self._entry(rig_id)
            if entry is None:
                return
            now = time.monotonic()
            entry.last_payload, entry.last_state_at = payload, now
            instance = p.state_instance(payload)
            if instance is not None:
                before = entry.publishing_now()
                if instance not in entry.publishing and len(entry.publishing) >= 4:
                    oldest = min(entry.publishing, key=entry.publishing.__getitem__)
                    del entry.publishing[oldest]
                    entry.first_published.pop(oldest, None)
                entry.first_published.setdefault(instance, now)
                entry.publishing[instance] = now
                twin = entry.publishing_now() > 1 and before <= 1
            else:
                twin = False
        if twin:
            lifecycle("rig.conflict", level="warning", rig=rig_id, instances=entry.publishing_now())
        if self.on_state is not None:
            self.on_state(rig_id)

    # --- info, refreshed -----------------------------------------------------------------------------
    def _resync_tokens(self) -> None:
        """Ask Zenoh which tokens are alive now: two rigs declaring one token can make the subscriber's
        stream of puts and deletes disagree with what is there."""
        alive = set()
        for reply in self._session.liveliness().get(f"{self._prefix}/*/alive", timeout=1.0):
            if reply.ok is not None:
                rig_id = self._rig_of(str(reply.ok.key_expr))
                if rig_id:
                    alive.add(rig_id)
        changed = []
        with self._lock:
            for rig_id in alive:
                self._entry(rig_id)
            for entry in list(self._rigs.values()):
                online = entry.rig in alive
                if online != entry.online:
                    entry.online, entry.since = online, time.time()
                    if not online:
                        entry.instances, entry.info = 0, None
                    changed.append((entry.rig, online, entry.valid))
        for rig_id, online, valid in changed:
            lifecycle("rig.online" if online else "rig.offline", rig=rig_id, valid=valid)

    def _refresh_loop(self) -> None:
        while not self._closed.is_set():
            self._wake.wait(self.REFRESH_SECONDS)
            self._wake.clear()
            with contextlib.suppress(Exception):
                self._resync_tokens()
            with self._lock:
                ids = [e.rig for e in self._rigs.values() if e.online and e.id_valid]
            with contextlib.suppress(Exception):  # a session closing under us
                self.refresh_all(ids)

    def refresh_all(self, ids: list[str], timeout: float | None = None) -> None:
        """Ask every one of these rigs for its info at once and wait for the replies together: twenty rigs
        that never answer cost one timeout, not twenty."""
        timeout = self.INFO_TIMEOUT if timeout is None else timeout
        asked = {
            rig_id: ask_instances(self._session, p.keys(rig_id, self._prefix)["info"], timeout)
            for rig_id in ids
        }
        for rig_id, replies in asked.items():
            self._note(rig_id, collect_instances(replies))

    def refresh(self, rig_id: str, timeout: float = 1.0) -> RigEntry | None:
        """Ask the rig for its info now; returns the updated entry (None for an unknown or invalid id)."""
        if not p.valid_id(rig_id):
            return None
        return self._note(rig_id, rig_instances(self._session, p.keys(rig_id, self._prefix)["info"], timeout))

    def _note(self, rig_id: str, answers: list[dict[str, Any]]) -> RigEntry | None:
        with self._lock:
            entry = self._entry(rig_id)
            if entry is None:
                return None
            before = entry.conflict
            entry.instances = distinct(answers)
            changed_problem = False
            if answers:
                info = {k: v for k, v in answers[0].items() if not k.startswith("_")}
                entry.info = info
                problem = info_problem(rig_id, info)
                changed_problem = problem != entry.info_problem
                entry.info_problem = problem
            conflict = entry.conflict
        if changed_problem:
            lifecycle(
                "rig.invalid" if entry.info_problem else "rig.valid",
                level="warning" if entry.info_problem else "info",
                rig=rig_id,
                problem=entry.info_problem,
            )
        if conflict != before:
            lifecycle(
                "rig.conflict" if conflict else "rig.conflict_cleared",
                level="warning" if conflict else "info",
                rig=rig_id,
                instances=entry.instance_count,
            )
        return entry

    # --- queries -------------------------------------------------------------------------------------
    def entries(self, offset: int = 0, limit: int | None = None) -> list[RigEntry]:
        """Tracked rigs by id; a page of them with ``offset`` and ``limit``."""
        with self._lock:
            ordered = sorted(self._rigs.values(), key=lambda e: e.rig)
        return ordered[offset : None if limit is None else offset + limit]

    def count(self) -> int:
        with self._lock:
            return len(self._rigs)

    def entry(self, rig_id: str) -> RigEntry | None:
        with self._lock:
            return self._rigs.get(rig_id)

    def online(self) -> list[str]:
        """Valid rig ids online now."""
        with self._lock:
            return sorted(e.rig for e in self._rigs.values() if e.online and e.valid)

    def is_online(self, rig_id: str) -> bool:
        with self._lock:
            entry = self._rigs.get(rig_id)
            return entry is not None and entry.online and entry.valid

    def info(self, rig_id: str, timeout: float = 1.0) -> dict[str, Any] | None:
        """The rig's ``info`` reply (asked now), or None when it does not answer."""
        entry = self.refresh(rig_id, timeout)
        return None if entry is None else entry.info if entry.instances else None

    def command(self, rig_id: str, cmd: str, timeout: float = 1.0) -> bool:
        """Send a control command (``estop``, ``safe``) straight to every rig answering for this id (all of
        them: a stop must reach a duplicate too); True when at least one acknowledged."""
        if not p.valid_id(rig_id):
            return False
        acknowledged = False
        for reply in self._session.get(
            p.keys(rig_id, self._prefix)["control"],
            payload=p.encode_json({"cmd": cmd}),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout,
        ):
            acknowledged = acknowledged or reply.ok is not None
        return acknowledged

    def emergency_stop(self, rig_id: str, timeout: float = 1.0) -> bool:
        """``estop`` (latching, protocol 2) and ``safe`` for a version 1 rig, which does not know estop."""
        if self.command(rig_id, "estop", timeout):
            return True
        return self.command(rig_id, "safe", timeout)

    def close(self) -> None:
        self._closed.set()
        self._wake.set()
        with contextlib.suppress(Exception):
            self._tokens.undeclare()
            self._states.undeclare()
