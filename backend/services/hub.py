"""Fan-out of live events from the worker pool to WebSocket subscribers, thread-safe into asyncio."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections import defaultdict
from typing import Any


class EventHub:
    """Subscribers per topic (``session:<id>``, ``experiment:<id>``); publish from any thread."""

    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._subs: dict[str, set[asyncio.Queue[dict[str, Any]]]] = defaultdict(set)
        self._lock = threading.Lock()

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def subscribe(self, topic: str) -> asyncio.Queue[dict[str, Any]]:
        queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(maxsize=10_000)
        with self._lock:
            self._subs[topic].add(queue)
        return queue

    def unsubscribe(self, topic: str, queue: asyncio.Queue[dict[str, Any]]) -> None:
        with self._lock:
            self._subs[topic].discard(queue)

    def publish(self, topic: str, message: dict[str, Any]) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        with self._lock:
            queues = list(self._subs.get(topic, ()))
        for queue in queues:
            loop.call_soon_threadsafe(_offer, queue, message)


def _offer(queue: asyncio.Queue[dict[str, Any]], message: dict[str, Any]) -> None:
    # a subscriber that does not read loses live deltas; it can re-sync with ?since=
    with contextlib.suppress(asyncio.QueueFull):
        queue.put_nowait(message)
