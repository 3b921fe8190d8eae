"""Stopping sessions and rigs so that a stop is final, and resuming sessions whose rig came back.

The order in ``stop_session`` is the design: first the worker's halt flag (from then on ``RemotePlant``
sends the rig no command or action that moves it), then ``estop`` to the rig itself (it goes safe and
latches: it refuses ``start`` and ``prepare`` until a new run arms it), then the status. Sessions that wait
in the queue for a stopped rig are paused, so that only a new user action — their resume — arms it again.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from backend.lifecycle import lifecycle
from storage import NotFoundError

if TYPE_CHECKING:
    from backend.state import LabState

from backend.services.session_status import FINAL

AUTO_RESUME = ("rig_offline", "rig_conflict")
"""Pause causes that end by themselves: the rig came back, or its duplicate went away."""


def estop_rig(lab: LabState, rig_id: str, *, session_id: int | None = None) -> float | None:
    """Send the latching stop to the rig, kept by ``lab.stops`` until the rig's states confirm it (an alarm
    if they do not: ``backend/services/estop.py``); returns the milliseconds until the rig replied (None: no
    reply within the stop's short wait, whatever the network). Queued sessions for the rig are paused (only
    their resume may arm it again)."""
    if lab.rigs is None or lab.stops is None:
        return None
    stop = lab.stops.stop(rig_id, session_id)
    ms = stop.replied_ms
    lifecycle(
        "rig.estop",
        level="warning",
        rig=rig_id,
        session=session_id,
        safe_ms=None if ms is None else round(ms, 2),
        acknowledged=stop.confirmed,
    )
    for waiting in lab.pool.waiting_for(f"rig:{rig_id}"):
        if lab.pool.pause(waiting, paused_by="estop", reason=f"rig {rig_id} emergency stop: resume to run"):
            lifecycle("session.paused", session=waiting, reason=f"rig {rig_id} emergency stop")
    return ms


def stop_acknowledged(lab: LabState, source: str) -> bool | None:
    """For a rig session: whether its rig's latest emergency stop is acknowledged — its own states show it
    latched (a reply alone is a rig's word that it heard, not that it holds); None when no stop of that
    rig was asked for (or the session runs on a simulator)."""
    if lab.stops is None or not source.startswith("rig:"):
        return None
    stop = lab.stops.status(source[4:])
    return None if stop is None else stop.confirmed


def rig_refusal(lab: LabState, source: str) -> str | None:
    """Why no session may start or resume on this source now (its rig's stop is unconfirmed), or None."""
    if lab.stops is None or not source.startswith("rig:"):
        return None
    return lab.stops.refusal(source[4:])


def stop_session(lab: LabState, session_id: int) -> float | None:
    """The emergency stop of one session, in every phase; returns the rig's time to safe (ms) if any."""
    rec = lab.repo.get_session(session_id)
    rig_id = rec.source[4:] if rec.source.startswith("rig:") else None
    running_here = lab.pool.running_on(rec.source) == session_id if rig_id else False
    lab.pool.stop(session_id)  # 1. the halt flag: the worker sends nothing more that moves the rig
    ms = None
    if rig_id is not None and (running_here or lab.pool.running_on(rec.source) is None):
        ms = estop_rig(lab, rig_id, session_id=session_id)  # 2. the rig latches safe
    # 3. the server's word: stopped now, whatever the worker is still finishing (a learning stage)
    if lab.repo.set_status(session_id, "stopped", unless=FINAL):
        lab.pool.publish_status(session_id, "stopped", safe_ms=None if ms is None else round(ms, 2))
    return ms


class RigSupervisor:
    """Resumes sessions paused because their rig went offline (or had a duplicate) as soon as the rig is
    back: online, one instance, publishing, idle and not used by another session. Checks every 0.25 s."""

    PERIOD = 0.25
    FRESH = 0.5  # a state within this many seconds: the rig is really back, not just its token

    def __init__(self, lab: LabState) -> None:
        self.lab = lab
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="erlab-rig-supervisor", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._closed.wait(self.PERIOD):
            try:
                self.once()
            except Exception as exc:  # the supervisor must outlive one bad round
                lifecycle("supervisor.error", level="error", error=repr(exc))

    def once(self) -> list[int]:
        lab = self.lab
        if lab.rigs is None:
            return []
        resumed = []
        for rec in lab.repo.paused_by(AUTO_RESUME):
            rig_id = rec.source[4:]
            entry = lab.rigs.entry(rig_id)
            if entry is None or not (entry.online and entry.valid and entry.info is not None):
                continue
            if entry.conflict or not entry.fresh(self.FRESH) or not entry.idle:
                continue
            if lab.pool.running_on(rec.source) is not None or lab.pool.is_active(rec.id):
                continue
            if rig_refusal(lab, rec.source) is not None:
                continue  # its rig's last emergency stop is unconfirmed: nothing runs on it
            try:
                lab.pool.submit(rec.id, by="lab")
            except NotFoundError:
                continue
            lifecycle("session.resumed", session=rec.id, rig=rig_id, by="rig back", was=rec.error)
            resumed.append(rec.id)
        return resumed

    def close(self) -> None:
        self._closed.set()
        self._thread.join(2)
