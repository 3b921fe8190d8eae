"""What runs on a Ray node for one simulated session: Algorithm 1 step by step, exactly as a local worker
runs it, but nothing is written there. Each step is encoded here into the storage layout (its trajectory
and samples, evaluations, the snapshot after it: ``storage.steps``) and waits in the actor's bounded outbox
(``ingest.StepOutbox``) until the lab drains it (``drain``) and commits it to its SQLite file, the one
writer; no node needs the file, nor a network file system to reach it. A lab that falls behind makes the
session wait for room before its next step (backpressure: the node's memory stays bounded).

The actor is threaded (``max_concurrency``): ``run`` holds one thread for the whole session while the lab's
``drain``, ``pause`` and ``stop`` calls take the others.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from typing import Any

from backend.recording import SessionJob, add_event_rows, build_session, node_refusal, snapshot_record
from backend.services.ingest import (
    DRAIN_GATHER,
    SNAPSHOT_EVERY_SECONDS,
    SNAPSHOT_EVERY_STEPS,
    Drained,
    SessionStep,
    StepOutbox,
)
from backend.services.worker_process import StateFeed, summarize
from learners import LearningSession
from learners.events import Event
from storage.steps import StepRows, snapshot_row


class SessionActor:
    def __init__(self, outbox_bytes: int | None = None) -> None:
        self._outbox = StepOutbox() if outbox_bytes is None else StepOutbox(limit_bytes=outbox_bytes)
        self._pause = threading.Event()
        self._stop = threading.Event()

    # --- what the lab calls ------------------------------------------------------------------------
    def where(self, plant: str, algorithm: str, config: dict[str, Any]) -> dict[str, Any]:
        """The node, host and process this session runs in, the machine and code it runs on, and the kernels
        its learning runs (for the status, the dashboard and the session's provenance)."""
        import ray

        import plants
        from backend.services.provenance import here
        from learners.kernels import compute_backend

        return {
            "executor": "ray",
            "node": ray.get_runtime_context().get_node_id(),
            **here(),
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "backend": compute_backend(algorithm, config, plants.spec(plant)),
        }

    def reset(self) -> None:
        """Ready for the next session (an actor runs the sessions of the lab one after another)."""
        self._outbox.reset()
        self._pause.clear()
        self._stop.clear()

    def pause(self) -> None:
        self._pause.set()

    def stop(self) -> None:
        self._stop.set()

    def drain(self, wait: float, gather: float = DRAIN_GATHER) -> Drained:
        """The steps made since the last drain (bounded: ``StepOutbox.drain``)."""
        return self._outbox.drain(wait, gather)

    def run(self, job: SessionJob) -> tuple[str, str | None]:
        """Run or resume the session until it finishes, or pause/stop is asked (checked between steps).
        Returns (final status, error)."""
        try:
            refused = node_refusal(job, socket.gethostname())
            if refused is not None:
                return "failed", refused
            session = build_session(
                job,
                observer=StateFeed(job.session_id, self),
                progress=lambda fraction: self._outbox.put_message(
                    "stage_progress", {"l": session.l, "fraction": fraction}
                ),
            )
            snapshotted = (session.l, time.monotonic())
            while not session.done:
                if self._stop.is_set() or self._pause.is_set():
                    if session.l != snapshotted[0]:  # what ran since the last snapshot is kept
                        self._outbox.put_step(self._snapshot_step(session, SessionStep(StepRows(session.l))))
                    return ("stopped" if self._stop.is_set() else "paused"), None
                step = SessionStep(StepRows(session.l + 1))

                def record(event: Event, step: SessionStep = step) -> None:
                    add_event_rows(step.rows, event)
                    step.notices.append((event.kind, summarize(event)))

                session.step(record)
                step.rows.l = session.l
                if (
                    session.done
                    or self._stop.is_set()
                    or self._pause.is_set()
                    or session.l - snapshotted[0] >= SNAPSHOT_EVERY_STEPS
                    or time.monotonic() - snapshotted[1] >= SNAPSHOT_EVERY_SECONDS
                ):
                    self._snapshot_step(session, step)
                    snapshotted = (session.l, time.monotonic())
                self._outbox.put_step(step)  # waits while the lab is behind
            return "finished", None
        except Exception as exc:  # a failing session says why, as a local worker does
            return "failed", f"{type(exc).__name__}: {exc}"
        finally:
            self._outbox.end()

    @staticmethod
    def _snapshot_step(session: LearningSession, step: SessionStep) -> SessionStep:
        snapshot = snapshot_record(session)
        step.rows.snapshot = snapshot_row(snapshot)
        step.notices.append(("snapshot", {"l": snapshot.l, "interaction_time": snapshot.interaction_time}))
        return step

    def put(self, message: tuple[str, int, dict[str, Any]]) -> None:
        """A wire message of the state feed, as a local worker's queue takes it."""
        kind, _session_id, data = message
        self._outbox.put_message(kind, data)
