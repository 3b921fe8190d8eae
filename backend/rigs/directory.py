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
from backend.rigs.remote import distinct, rig_instances


@dataclass
class RigEntry:
    """What the lab knows of one rig id."""

    rig: str
    valid: bool
    online: bool = False
    info: dict[str, Any] | None = None
    instances: int = 0
    last_payload: bytes | None = None
    """The latest state message as it arrived: decoded only when asked for (every rig publishes at its Ts,
    and this runs in the server process)."""
    last_state_at: float | None = None  # time.monotonic() of its arrival
    invalid_reason: str | None = None
    since: float = field(default_factory=time.time)

    @property
    def last_state(self) -> p.StateMessage | None:
        """The latest well-formed state, or None."""
        if self.last_payload is None:
            return None
        try:
            return p.decode_state(self.last_payload)
        except p.ProtocolError:
            return None

    @property
    def conflict(self) -> bool:
        return self.instances > 1

    def fresh(self, within: float) -> bool:
        """A state arrived within the last ``within`` seconds."""
        return self.last_state_at is not None and time.monotonic() - self.last_state_at <= within

    @property
    def idle(self) -> bool:
        """The latest state shows no trial running."""
        return self.last_state is not None and not self.last_state.flags & p.FLAG_TRIAL_RUNNING


class RigDirectory:
    REFRESH_SECONDS = 1.0

    def __init__(self, session: zenoh.Session, prefix: str = p.DEFAULT_PREFIX) -> None:
        self._session = session
        self._prefix = prefix
        self._rigs: dict[str, RigEntry] = {}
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

    def _entry(self, rig_id: str) -> RigEntry:
        entry = self._rigs.get(rig_id)
        if entry is None:
            valid = p.valid_id(rig_id)
            entry = RigEntry(
                rig=rig_id,
                valid=valid,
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
            if entry.online == online:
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
        payload = sample.payload.to_bytes()
        with self._lock:
            entry = self._entry(rig_id)
            entry.last_payload, entry.last_state_at = payload, time.monotonic()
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
            for entry in self._rigs.values():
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
                ids = [e.rig for e in self._rigs.values() if e.online and e.valid]
            for rig_id in ids:
                with contextlib.suppress(Exception):  # a session closing under us, a rig vanishing
                    self.refresh(rig_id)

    def refresh(self, rig_id: str, timeout: float = 1.0) -> RigEntry | None:
        """Ask the rig for its info now; returns the updated entry (None for an unknown or invalid id)."""
        if not p.valid_id(rig_id):
            return None
        answers = rig_instances(self._session, p.keys(rig_id, self._prefix)["info"], timeout)
        with self._lock:
            entry = self._entry(rig_id)
            before = entry.conflict
            entry.instances = distinct(answers)
            if answers:
                info = {k: v for k, v in answers[0].items() if not k.startswith("_")}
                entry.info = info
            conflict = entry.conflict
        if conflict != before:
            lifecycle(
                "rig.conflict" if conflict else "rig.conflict_cleared",
                level="warning" if conflict else "info",
                rig=rig_id,
                instances=entry.instances,
            )
        return entry

    # --- queries -------------------------------------------------------------------------------------
    def entries(self) -> list[RigEntry]:
        with self._lock:
            return sorted(self._rigs.values(), key=lambda e: e.rig)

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
