"""The camera's frames of each trajectory, kept: every sample's frame (a simulator's render or a rig's JPEG,
``camera_frame`` messages of the worker) gathered while a trajectory runs and stored when it ends, so the
session page can replay any finished trajectory (issue 29, point 10: a finished goalkeeper session showed a
blank panel)."""

from __future__ import annotations

import logging
import threading
from concurrent.futures import Future
from typing import Any

from storage import MAX_CAMERA_FRAMES, Repository, StorageError

log = logging.getLogger(__name__)


class CameraLog:
    def __init__(self, repo: Repository) -> None:
        self._repo = repo
        self._open: dict[int, tuple[int, list[dict[str, Any]]]] = {}
        self._lock = threading.Lock()

    def note(self, kind: str, session_id: int, data: dict[str, Any]) -> None:
        """One message of the session's feed: a frame joins its trajectory's; a trajectory that ended, or
        a run that stopped, has its frames stored."""
        if kind == "camera_frame":
            l = int(data["l"])
            frame = {k: data[k] for k in ("tau", "jpeg", "visible", "pixel", "theta_b")}
            with self._lock:
                current = self._open.get(session_id)
                ended = current if current is not None and current[0] != l else None
                if current is None or ended is not None:
                    current = self._open[session_id] = (l, [])
                if len(current[1]) < MAX_CAMERA_FRAMES:
                    current[1].append(frame)
            if ended is not None:  # the feed moved on before the trajectory's own message came
                self._store(session_id, *ended)
        elif kind == "trajectory" or (kind == "status" and data.get("status") != "running"):
            with self._lock:
                current = self._open.get(session_id)
                if current is None or (kind == "trajectory" and current[0] != int(data.get("l", -1))):
                    return
                del self._open[session_id]
            self._store(session_id, *current)

    def _store(self, session_id: int, l: int, frames: list[dict[str, Any]]) -> None:
        try:
            done = self._repo.add_camera_frames(session_id, l, frames)
        except StorageError as exc:  # the lab is closing: the frames go with it, the samples do not
            log.warning("camera frames of session %s, trajectory %s not kept: %s", session_id, l, exc)
            return

        def said(future: Future[None]) -> None:
            if future.exception() is not None:
                log.warning(
                    "camera frames of session %s, trajectory %s not kept: %s",
                    session_id,
                    l,
                    future.exception(),
                )

        done.add_done_callback(said)
