"""Plays a sequence of plant states into a scene at real speed, in its own thread."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

MAX_FPS = 50.0


class Player:
    def __init__(self) -> None:
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()
        self.now_playing: dict[str, object] = {}

    def play(
        self,
        states: np.ndarray,
        ts: float,
        pose: Callable[[np.ndarray], None],
        atomic: Callable[[], object],
        label: dict[str, object],
    ) -> None:
        """Stop what plays and play ``states`` (one per sample of length ``ts``) at real speed."""
        self.stop()
        self._cancel = cancel = threading.Event()
        stride = max(1, round((1.0 / MAX_FPS) / ts))  # viser sends ≤ 60 updates/s; skip samples beyond that
        frames = states[::stride]
        period = stride * ts
        self.now_playing = {**label, "frames": int(frames.shape[0]), "seconds": float(states.shape[0] * ts)}

        def run() -> None:
            start = time.monotonic()
            for i, x in enumerate(frames):
                if cancel.is_set():
                    return
                with atomic():  # type: ignore[attr-defined]
                    pose(x)
                delay = start + (i + 1) * period - time.monotonic()
                if delay > 0:
                    cancel.wait(delay)

        self._thread = threading.Thread(target=run, name="erlab-viewer-player", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._cancel.set()
        if self._thread is not None:
            self._thread.join(2)
        self._thread = None
