"""Media of a session: the camera frames of each trajectory, as the live view showed them."""

from __future__ import annotations

import json
import sqlite3
import zlib
from concurrent.futures import Future
from typing import Any

from storage._base import RepositoryBase

MAX_CAMERA_FRAMES = 2000
"""Frames kept of one trajectory (30 a second: over a minute of a trial; a goalkeeper shot lasts ~1 s)."""


class MediaStore(RepositoryBase):
    def add_camera_frames(self, session_id: int, l: int, frames: list[dict[str, Any]]) -> Future[None]:
        """Keep trajectory l's frames (each ``{tau, jpeg, visible, pixel, theta_b}``, the JPEG base64): the
        server's own write, queued (the caller, the pool's monitor, must not wait for the disk). A session
        deleted meanwhile, or one trajectory's frames written twice, leaves the stored ones as they are."""
        kept = frames[:MAX_CAMERA_FRAMES]
        blob = zlib.compress(json.dumps(kept, separators=(",", ":")).encode(), 6)

        def job(c: sqlite3.Connection) -> None:
            c.execute(
                "INSERT OR IGNORE INTO camera_frames (session_id, l, frames, count) "
                "SELECT id, ?, ?, ? FROM sessions WHERE id = ?",
                (l, blob, len(kept), session_id),
            )

        return self._writer.submit(job)

    def camera_frames(self, session_id: int, l: int) -> list[dict[str, Any]] | None:
        """Trajectory l's frames, or None when none were kept."""
        rows = self._read("SELECT frames FROM camera_frames WHERE session_id = ? AND l = ?", (session_id, l))
        if not rows:
            return None
        frames: list[dict[str, Any]] = json.loads(zlib.decompress(rows[0][0]))
        return frames

    def camera_trajectories(self, session_id: int) -> list[tuple[int, int]]:
        """(trajectory, frames kept) of each trajectory with frames, in order."""
        rows = self._read("SELECT l, count FROM camera_frames WHERE session_id = ? ORDER BY l", (session_id,))
        return [(int(l), int(n)) for l, n in rows]
