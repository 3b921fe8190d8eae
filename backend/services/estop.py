"""An emergency stop is confirmed by the rig, or it is an alarm.

``StopKeeper.stop`` sends the rig its stop once and waits only ``REPLY_WAIT`` for its reply and the state
that shows it, so a stop request answers within a bound that does not depend on the network. Whatever the reply, the stop stays
*pending* until the rig's own state shows it latched (``FLAG_LATCHED``; a protocol 1 rig, which has no
latch, its ``FLAG_SAFE``): until then the keeper sends it again every ``RESEND_EVERY`` seconds, and at
once whenever a state of that rig arrives that does not show it (the rig is heard from again after a
partition). A stop unconfirmed ``ALARM_AFTER`` seconds after it was asked for raises an alarm: the
lifecycle log, the session's event log and a stream message say "rig <id> did not confirm the emergency
stop"; the rigs page and the session show it until it is confirmed. While a rig's last stop is
unconfirmed no session may start or resume on it (``refusal``).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from backend.lifecycle import lifecycle
from backend.rigs import protocol as p

if TYPE_CHECKING:
    from backend.rigs.directory import RigDirectory

REPLY_WAIT = 0.08
"""Seconds a stop request waits for the rig's reply before it answers (acknowledged or not)."""
RESEND_EVERY = 0.05
"""Seconds between two sends of a stop that the rig's states do not show yet."""
ALARM_AFTER = 0.5
"""Seconds after which an unconfirmed stop is an alarm."""


@dataclass
class PendingStop:
    rig: str
    session: int | None
    command: str
    """'estop' (protocol ≥ 2: latching) or 'safe' (a protocol 1 rig knows no latch)."""
    asked_at: float = field(default_factory=time.monotonic)
    asked_wall: float = field(default_factory=time.time)
    sends: int = 0
    replied_ms: float | None = None
    """Milliseconds from the request to the rig's first reply, or None."""
    confirmed_ms: float | None = None
    """Milliseconds from the request to the first state showing the stop, or None while unconfirmed."""
    alarmed: bool = False
    last_send: float = 0.0

    @property
    def confirmed(self) -> bool:
        return self.confirmed_ms is not None

    @property
    def alarm(self) -> str | None:
        return (
            f"rig {self.rig} did not confirm the emergency stop"
            if self.alarmed and not self.confirmed
            else None
        )

    def view(self) -> dict[str, Any]:
        return {
            "asked_at": self.asked_wall,
            "session": self.session,
            "command": self.command,
            "acknowledged": self.confirmed,
            "replied_ms": None if self.replied_ms is None else round(self.replied_ms, 2),
            "confirmed_ms": None if self.confirmed_ms is None else round(self.confirmed_ms, 2),
            "sends": self.sends,
            "alarm": self.alarm,
        }


class StopKeeper:
    def __init__(
        self,
        rigs: RigDirectory,
        *,
        on_alarm: Callable[[PendingStop], None] = lambda _stop: None,
        on_confirmed: Callable[[PendingStop], None] = lambda _stop: None,
    ) -> None:
        self.rigs = rigs
        self.on_alarm = on_alarm
        self.on_confirmed = on_confirmed
        self._stops: dict[str, PendingStop] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._closed = threading.Event()
        rigs.on_state = self._heard_from
        self._thread = threading.Thread(target=self._loop, name="erlab-stop-keeper", daemon=True)
        self._thread.start()

    # --- the stop ------------------------------------------------------------------------------------
    def stop(self, rig_id: str, session_id: int | None = None) -> PendingStop:
        """Send the rig its stop now and keep it until the rig's states confirm it. Returns at the rig's
        reply or after ``REPLY_WAIT`` seconds, whichever comes first."""
        entry = self.rigs.entry(rig_id)
        protocol = (
            (entry.info or {}).get("protocol", p.PROTOCOL_VERSION)
            if entry is not None
            else p.PROTOCOL_VERSION
        )
        command = "safe" if protocol == 1 else "estop"
        stop = PendingStop(rig_id, session_id, command)
        with self._lock:
            self._stops[rig_id] = stop
        deadline = time.monotonic() + REPLY_WAIT
        self._send(stop, REPLY_WAIT)
        # its next state (one period later) shows the latch: waited for within the same short bound
        while not self._check(stop) and time.monotonic() < deadline:
            time.sleep(0.002)
        self._wake.set()
        return stop

    def status(self, rig_id: str) -> PendingStop | None:
        """The rig's latest stop (confirmed or not), or None when none was asked for since the lab started."""
        with self._lock:
            return self._stops.get(rig_id)

    def refusal(self, rig_id: str) -> str | None:
        """Why no session may start or resume on this rig now, or None."""
        stop = self.status(rig_id)
        if stop is None or stop.confirmed:
            return None
        return (
            f"rig {rig_id} has not confirmed its emergency stop (asked {time.monotonic() - stop.asked_at:.1f} s ago, "
            f"sent {stop.sends} times): it may not be safe; no session runs on it until its states show the latch"
        )

    # --- keeping it ----------------------------------------------------------------------------------
    def _send(self, stop: PendingStop, wait: float) -> None:
        entry = self.rigs.entry(stop.rig)
        state = entry.last_state if entry is not None else None
        if state is not None and state.version == 1:
            stop.command = "safe"  # its states say protocol 1 (its info may not have): it knows no estop
        stop.sends += 1
        stop.last_send = time.monotonic()
        with contextlib.suppress(Exception):  # a session closing under us: the next round sends again
            if self.rigs.command(stop.rig, stop.command, timeout=wait) and stop.replied_ms is None:
                stop.replied_ms = (time.monotonic() - stop.asked_at) * 1000

    def _check(self, stop: PendingStop) -> bool:
        """Whether the rig's latest state (arrived after the stop was asked for) shows it; notes it."""
        if stop.confirmed:
            return True
        entry = self.rigs.entry(stop.rig)
        if entry is None or entry.last_state_at is None or entry.last_state_at < stop.asked_at:
            return False
        state = entry.last_state
        shown = p.FLAG_SAFE if stop.command == "safe" else p.FLAG_LATCHED
        if state is None or not state.flags & shown:
            return False
        stop.confirmed_ms = (entry.last_state_at - stop.asked_at) * 1000
        lifecycle(
            "rig.estop_confirmed",
            rig=stop.rig,
            session=stop.session,
            confirmed_ms=round(stop.confirmed_ms, 2),
            sends=stop.sends,
            after_alarm=stop.alarmed,
        )
        with contextlib.suppress(Exception):
            self.on_confirmed(stop)
        return True

    def _heard_from(self, rig_id: str) -> None:
        """A state of ``rig_id`` arrived (called from Zenoh's thread: only a wake-up)."""
        with self._lock:
            stop = self._stops.get(rig_id)
        if stop is not None and not stop.confirmed:
            self._wake.set()

    def _loop(self) -> None:
        while not self._closed.is_set():
            self._wake.wait(RESEND_EVERY)
            self._wake.clear()
            with self._lock:
                pending = [s for s in self._stops.values() if not s.confirmed]
            for stop in pending:
                if self._check(stop):
                    continue
                now = time.monotonic()
                if not stop.alarmed and now - stop.asked_at > ALARM_AFTER:
                    stop.alarmed = True
                    lifecycle(
                        "rig.estop_unconfirmed",
                        level="error",
                        rig=stop.rig,
                        session=stop.session,
                        sends=stop.sends,
                    )
                    with contextlib.suppress(Exception):
                        self.on_alarm(stop)
                if now - stop.last_send >= RESEND_EVERY or self._fresh_since_send(stop):
                    self._send(stop, RESEND_EVERY)

    def _fresh_since_send(self, stop: PendingStop) -> bool:
        entry = self.rigs.entry(stop.rig)
        return entry is not None and entry.last_state_at is not None and entry.last_state_at > stop.last_send

    def close(self) -> None:
        self._closed.set()
        self._wake.set()
        self._thread.join(2)
