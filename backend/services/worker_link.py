"""The link between the server and one worker process, built so that neither side's death can hold up the
other.

- **A channel of its own** (``Outbox`` → a one-way pipe → ``read_channel``): a worker killed in the middle
  of a message breaks only its own pipe; the server's reader of that pipe sees the end of it and stops, and
  no lock is shared between workers (the one multiprocessing queue that all workers shared before could be
  left locked by a killed writer, and every other worker then waited for it forever).
- **Bound to the server's life** (``bind_to_server``): on Linux the kernel sends the worker a signal when
  the server's launcher thread ends (``PR_SET_PDEATHSIG``), and everywhere a lifeline pipe whose write end
  only the server holds reads as ended the moment the server is gone, whatever killed it; the worker then
  leaves within ``ORPHAN_EXIT_SECONDS``, after making its rig safe if it drives one.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

log = logging.getLogger(__name__)

Message = tuple[str, int, dict[str, Any]]
STATE_BACKLOG = 64
"""State-feed messages kept while the server reads slowly; older ones are dropped (a live view needs only
the latest). Every other message (events, statuses) is kept."""
ORPHAN_EXIT_SECONDS = 2.0
"""How long a worker whose server is gone may take to leave (time to make a rig safe)."""
EXIT_ORPHANED = 70
"""The exit code of a worker that left because its server was gone."""
_PR_SET_PDEATHSIG = 1


class Outbox:
    """What a worker sends the server, through its own pipe: ``put`` never blocks the caller (a rig's
    control loop calls it), a sender thread writes in order. ``on_broken`` is called when the pipe has no
    reader any more (the server is gone)."""

    def __init__(self, conn: Connection, on_broken: Callable[[], None] | None = None) -> None:
        self._conn = conn
        self._on_broken = on_broken
        self._items: deque[Message] = deque()
        self._states = 0
        self._ready = threading.Condition()
        self._closing = False
        self._thread = threading.Thread(target=self._send_loop, name="erlab-outbox", daemon=True)
        self._thread.start()

    def put(self, message: Message) -> None:
        with self._ready:
            if message[0] == "state":
                if self._states >= STATE_BACKLOG:
                    return  # the server reads slowly: a live frame more or less does not matter
                self._states += 1
            self._items.append(message)
            self._ready.notify()

    def _send_loop(self) -> None:
        while True:
            with self._ready:
                self._ready.wait_for(lambda: self._items or self._closing)
                if not self._items:
                    return
                message = self._items.popleft()
                if message[0] == "state":
                    self._states -= 1
            try:
                self._conn.send(message)
            except (OSError, ValueError):  # no reader: the server is gone
                if self._on_broken is not None:
                    self._on_broken()
                return

    def close(self, timeout: float = ORPHAN_EXIT_SECONDS) -> None:
        """Send what is queued (for at most ``timeout`` seconds: a server that does not read is gone or
        stuck, and the worker must still end), then close the pipe."""
        with self._ready:
            self._closing = True
            self._ready.notify()
        self._thread.join(timeout)
        with contextlib.suppress(OSError):
            self._conn.close()


def read_channel(conn: Connection, deliver: Callable[[Message], None]) -> None:
    """The server's reader of one worker's pipe: hands each message on until the pipe ends (the worker
    exited, or was killed — mid-message too) or carries something that is not a message."""
    try:
        while True:
            message = conn.recv()
            if not (isinstance(message, tuple) and len(message) == 3):
                log.warning("a worker sent %r, not a message: its channel is closed", type(message))
                return
            deliver(message)
    except (EOFError, OSError):
        return
    except Exception:  # a message cut short by a killed writer may not unpickle
        log.warning("a worker's channel ended with a damaged message", exc_info=True)
        return
    finally:
        with contextlib.suppress(OSError):
            conn.close()


def bind_to_server(
    server_pid: int,
    lifeline: Connection,
    *,
    death_signal: int | None,
    on_orphaned: Callable[[], None] = lambda: None,
) -> None:
    """Make this worker end when its server does. ``death_signal``: what the kernel sends when the server
    dies (Linux; None for a worker that must first make its rig safe, which the lifeline gives it time
    for). The lifeline's watcher calls ``on_orphaned`` and leaves the process with ``EXIT_ORPHANED``."""
    if death_signal is not None and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(death_signal), 0, 0, 0)
    if os.getppid() != server_pid:  # the server died before the death signal was set
        os._exit(EXIT_ORPHANED)

    def watch() -> None:
        # the server never sends: this returns (raising EOFError) only with the end of the pipe; whatever
        # else ends it, the worker leaves all the same
        with contextlib.suppress(Exception):
            lifeline.recv()
        deadline = time.monotonic() + ORPHAN_EXIT_SECONDS
        done = threading.Thread(target=on_orphaned, name="erlab-orphaned", daemon=True)
        done.start()
        done.join(max(0.0, deadline - time.monotonic()))
        os._exit(EXIT_ORPHANED)

    threading.Thread(target=watch, name="erlab-lifeline", daemon=True).start()


def default_death_signal(source: str) -> int | None:
    """A simulated session has nothing to undo (its writes are transactions): killed at once. A rig
    session gets no death signal; its lifeline watcher first makes the rig safe."""
    return None if source.startswith("rig:") else int(signal.SIGKILL)
