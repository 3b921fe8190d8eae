"""One action on many sessions at once — a whole experiment, a whole sweep, or a selection from the run table:
start, pause, resume or stop each session the status machine allows it for, and say which were skipped and
why (one request stops a 1 960-session sweep, which took 1 960 before); a selection may also be deleted, or
tagged and untagged.

A stop is each session's emergency stop (``rig_control.stop_session``: the halt flag, the rig latched safe,
the status), never skipped while anything may run; resumes and starts are refused all together, before any
is queued, when they would overfill the queue."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

from backend.services import rig_control
from backend.services.budget import queue_refusal
from backend.services.session_status import refusal
from backend.state import LabState
from storage import NotFoundError

BulkAction = Literal["start", "pause", "resume", "stop"]
"""What one call does to a whole experiment or sweep."""
SelectionAction = Literal["start", "pause", "resume", "stop", "delete", "tag", "untag"]
"""What one call does to runs picked in the run table."""
MAX_TAGS = 20


class QueueFullError(Exception):
    """Starting or resuming these sessions would overfill the lab's queue (nothing was queued)."""


@dataclass
class BulkResult:
    action: SelectionAction
    changed: list[int] = field(default_factory=list)
    """Sessions the action applied to."""
    skipped: list[tuple[int, str]] = field(default_factory=list)
    """(session, why not): its status does not allow the action, or its rig may not be safe."""


def act(lab: LabState, session_ids: Iterable[int], action: BulkAction) -> BulkResult:
    result = BulkResult(action)
    ready: list[int] = []
    for sid in session_ids:
        try:
            rec = lab.repo.get_session(sid)
        except NotFoundError:
            result.skipped.append((sid, f"session {sid} does not exist"))
            continue
        reason = refusal(action, sid, rec.status)
        if reason is None and action in ("start", "resume"):
            reason = rig_control.rig_refusal(lab, rec.source)
        if reason is not None:
            result.skipped.append((sid, reason))
        else:
            ready.append(sid)
    if action in ("start", "resume") and ready:
        refused = queue_refusal(lab.pool.queued(), len(ready), limit=lab.settings.max_queued_sessions)
        if refused is not None:
            raise QueueFullError(refused)
    for sid in ready:
        if action == "stop":
            rig_control.stop_session(lab, sid)
        elif action == "pause":
            if not lab.pool.pause(sid):
                result.skipped.append((sid, f"session {sid} has ended meanwhile; there is nothing to pause"))
                continue
        else:
            lab.pool.submit(sid)
        result.changed.append(sid)
    return result


def act_on_selection(
    lab: LabState, session_ids: Iterable[int], action: SelectionAction, tag: str | None = None
) -> BulkResult:
    """``act``, or delete each session nothing runs, or add or remove ``tag`` on each."""
    if action in ("start", "pause", "resume", "stop"):
        return act(lab, session_ids, action)
    result = BulkResult(action)
    for sid in session_ids:
        try:
            rec = lab.repo.get_session(sid)
        except NotFoundError:
            result.skipped.append((sid, f"session {sid} does not exist"))
            continue
        if action == "delete":
            reason = refusal("delete", sid, rec.status)
            if reason is None and lab.pool.is_active(sid):
                reason = f"session {sid} is {rec.status} but its worker has not ended yet; try again"
            if reason is not None:
                result.skipped.append((sid, reason))
                continue
            lab.repo.delete_session(sid)
        else:
            assert tag is not None  # the route refuses tag and untag without one
            has = tag in rec.tags
            if (action == "tag") == has:
                result.skipped.append((sid, f"session {sid} {'has' if has else 'has no'} tag {tag!r}"))
                continue
            if action == "tag" and len(rec.tags) >= MAX_TAGS:
                result.skipped.append((sid, f"session {sid} has {MAX_TAGS} tags already"))
                continue
            tags = [*rec.tags, tag] if action == "tag" else [t for t in rec.tags if t != tag]
            lab.repo.annotate(sid, tags=tags)
        result.changed.append(sid)
    return result
