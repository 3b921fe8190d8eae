"""The errors a script handles: each carries the lab's own message and, where there is one, the answer's
HTTP status. ``LabError`` is the base of them all."""

from __future__ import annotations

from typing import Any


class LabError(Exception):
    """Something the lab refused or could not do; ``str()`` is the lab's message."""

    def __init__(self, message: str, *, status: int | None = None, detail: Any = None) -> None:
        super().__init__(message)
        self.message = message
        self.status = status
        self.detail = detail
        """The answer's ``detail`` as the lab sent it (a 422's list of problems, by field)."""


class UnreachableError(LabError):
    """No lab answers at the URL (not started, stopped, another port)."""


class UnauthorizedError(LabError):
    """The token is missing or wrong (401)."""


class NotFoundError(LabError):
    """No such session, experiment, sweep, plant or rig (404)."""


class ConflictError(LabError):
    """The lab's state does not allow it now (409): the session's status, a plant that changed, a rig that
    is not safe."""


class InvalidError(LabError):
    """The request names something wrong (422): a hyperparameter out of its range, an unknown plant or
    algorithm, a run over the lab's budgets, a malformed condition."""


class BusyError(LabError):
    """The lab is full for now (503: its queue, its heavy-read slots); ``retry_after`` seconds is its advice."""

    def __init__(
        self, message: str, *, status: int | None = None, detail: Any = None, retry_after: float = 1.0
    ):
        super().__init__(message, status=status, detail=detail)
        self.retry_after = retry_after


class StorageFullError(LabError):
    """The lab's disk is full (507): nothing more can be recorded until room is made."""


class SessionFailedError(LabError):
    """A session that was waited for ended ``failed``; ``session`` is it, ``message`` its own error."""

    def __init__(self, message: str, *, session: Any) -> None:
        super().__init__(message)
        self.session = session
