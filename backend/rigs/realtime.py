"""Real-time scheduling for the processes that close a control loop: the rig and the lab's worker during a
trial. Both sleep between samples, so a real-time policy (SCHED_FIFO) costs the machine nothing, and it keeps a
busy core — a learner's update stage, a test run, the dashboard — from delaying a 5 ms deadline.

The policy is per thread on Linux, and Zenoh delivers samples on its own threads, so every thread of the
process is switched, not just the caller. Without the privilege (not root, no CAP_SYS_NICE, or a container
that withholds it) nothing changes and ``enter`` says so: the loop still runs, with the scheduler's normal
latencies.
"""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)

DEFAULT_PRIORITY = 50
"""SCHED_FIFO priority (1–99): above ordinary work, below the kernel's own real-time threads (99)."""


def process_threads() -> list[int]:
    """Thread ids of this process (Linux /proc)."""
    try:
        return sorted(int(t.name) for t in Path(f"/proc/{os.getpid()}/task").iterdir())
    except OSError:
        return [0]


class RealtimeScheduling:
    """Switch this process's threads — or only ``threads``, e.g. a Zenoh router's — to SCHED_FIFO (``enter``)
    and back to normal (``leave``)."""

    def __init__(self, priority: int = DEFAULT_PRIORITY, threads: list[int] | None = None) -> None:
        if not 0 <= priority <= 99:
            raise ValueError(f"real-time priority: 0 (off) … 99, got {priority}")
        self.priority = priority
        self.threads = threads
        self.active = False
        self._warned = False

    def enter(self) -> bool:
        """True when every thread now runs under SCHED_FIFO at ``priority``."""
        if self.priority == 0 or not hasattr(os, "sched_setscheduler"):
            return False
        try:
            for tid in self._targets():
                with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(self.priority))
        except PermissionError:
            if not self._warned:
                log.warning(
                    "no permission for real-time scheduling: the control loop runs at normal priority"
                )
                self._warned = True
            return False
        self.active = True
        return True

    def _targets(self) -> list[int]:
        return process_threads() if self.threads is None else self.threads

    def leave(self) -> None:
        if not self.active:
            return
        for tid in self._targets():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        self.active = False
