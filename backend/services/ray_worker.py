"""What runs on a Ray node for one simulated session: Algorithm 1 step by step, exactly as a local worker
runs it, but nothing is written there. Every event, snapshot and state message waits in the actor's outbox
until the lab drains it (``drain``) and commits it to its SQLite file, the one writer; no node needs the
file, nor a network file system to reach it.

The actor is threaded (``max_concurrency``): ``run`` holds one thread for the whole session while the lab's
``drain``, ``pause`` and ``stop`` calls take the others.
"""

from __future__ import annotations

import os
import socket
import threading
from typing import Any

from backend.recording import SessionJob, build_session, snapshot_record
from backend.services.worker_process import StateFeed

DRAIN_GATHER = 0.25
"""Seconds a drain collects items after the first: each call costs the session's node some CPU."""
Item = tuple[str, Any]
"""('event', an ``learners.events`` event) | ('snapshot', a ``storage.Snapshot``) | (wire kind, message)."""


class SessionActor:
    def __init__(self) -> None:
        self._items: list[Item] = []
        self._ready = threading.Condition()
        self._pause = threading.Event()
        self._stop = threading.Event()
        self._ended = False

    # --- what the lab calls ------------------------------------------------------------------------
    def where(self) -> dict[str, Any]:
        """The node, host and process this session runs in (for the status and the dashboard)."""
        import ray

        return {
            "executor": "ray",
            "node": ray.get_runtime_context().get_node_id(),
            "host": socket.gethostname(),
            "pid": os.getpid(),
        }

    def reset(self) -> None:
        """Ready for the next session (an actor runs the sessions of the lab one after another)."""
        with self._ready:
            self._items = []
            self._ended = False
        self._pause.clear()
        self._stop.clear()

    def pause(self) -> None:
        self._pause.set()

    def stop(self) -> None:
        self._stop.set()

    def drain(self, wait: float, gather: float = DRAIN_GATHER) -> list[Item]:
        """Everything produced since the last drain: waits up to ``wait`` seconds for the first item, then
        ``gather`` seconds for more (or the end of the run), so that a session costs a few calls a second
        however many events it makes."""
        with self._ready:
            if not self._items:
                self._ready.wait(wait)
            if self._items and not self._ended:
                self._ready.wait_for(lambda: self._ended, gather)
            items, self._items = self._items, []
        return items

    def run(self, job: SessionJob) -> tuple[str, str | None]:
        """Run or resume the session until it finishes, or pause/stop is asked (checked between steps).
        Returns (final status, error)."""
        try:
            session = build_session(
                job,
                observer=StateFeed(job.session_id, self),
                progress=lambda fraction: self.put(
                    ("stage_progress", job.session_id, {"l": session.l, "fraction": fraction})
                ),
            )
            while not session.done:
                if self._stop.is_set():
                    return "stopped", None
                if self._pause.is_set():
                    return "paused", None
                session.step(lambda event: self._push(("event", event)))
                self._push(("snapshot", snapshot_record(session)))
            return "finished", None
        except Exception as exc:  # a failing session says why, as a local worker does
            return "failed", f"{type(exc).__name__}: {exc}"
        finally:
            with self._ready:
                self._ended = True
                self._ready.notify_all()

    # --- the outbox --------------------------------------------------------------------------------
    def put(self, message: tuple[str, int, dict[str, Any]]) -> None:
        """A wire message (the state feed, stage progress), as a local worker's queue takes it."""
        kind, _session_id, data = message
        self._push((kind, data))

    def _push(self, item: Item) -> None:
        with self._ready:
            self._items.append(item)
            self._ready.notify()
