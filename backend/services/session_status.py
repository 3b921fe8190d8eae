"""The session status machine in one place: which actions each status allows. The routes refuse the others
with 409 and this reason, and every session the API returns lists its allowed ``actions``, which is what the
dashboard draws its buttons from."""

from __future__ import annotations

from typing import Literal

from storage.records import SessionStatus

Action = Literal["start", "resume", "pause", "stop", "delete"]

ALLOWED: dict[str, tuple[Action, ...]] = {
    "created": ("start", "stop", "delete"),
    "queued": ("pause", "stop"),
    "running": ("pause", "stop"),
    "paused": ("resume", "stop", "delete"),
    "interrupted": ("resume", "stop", "delete"),
    "finished": ("delete",),
    "stopped": ("delete",),
    "failed": ("delete",),
}
"""A stop is never refused while anything may still run (it is the emergency stop); a session is deleted
only when nothing runs it."""

FINAL: tuple[SessionStatus, ...] = ("finished", "stopped", "failed")

_WHY: dict[Action, str] = {
    "start": "only a created session can be started (use resume)",
    "resume": "only a paused or interrupted session can be resumed",
    "pause": "only a queued or running session can be paused",
    "stop": "it has ended already",
    "delete": "stop it before deleting",
}


def allowed_actions(status: str) -> list[Action]:
    return list(ALLOWED.get(status, ()))


def refusal(action: Action, session_id: int, status: str) -> str | None:
    """Why ``action`` is not allowed for a session in ``status``, or None when it is."""
    if action in allowed_actions(status):
        return None
    if action == "stop":
        return f"session {session_id} is already {status}"
    return f"session {session_id} is {status}; {_WHY[action]}"
