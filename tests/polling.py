"""Waiting for a condition instead of sleeping: the one polling helper the tests share."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

import httpx

T = TypeVar("T")


def poll_until(fn: Callable[[], T | None], timeout: float, what: str, interval: float = 0.02) -> T:
    """Call ``fn`` until it returns something truthy and return that; fail naming ``what`` after
    ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what} (last: {value!r})")
        time.sleep(interval)


def wait_status(
    client: httpx.Client, sid: int, statuses: tuple[str, ...], timeout: float = 120
) -> dict[str, Any]:
    """Wait until session ``sid`` is in one of ``statuses``; its body then."""

    def check() -> dict[str, Any] | None:
        body: dict[str, Any] = client.get(f"/api/sessions/{sid}").json()
        return body if body["status"] in statuses else None

    return poll_until(check, timeout, f"session {sid} in {statuses}", 0.05)


def wait_trajectories(client: httpx.Client, sid: int, n: int, timeout: float = 60) -> dict[str, Any]:
    """Wait until the session has stored at least ``n`` trajectories; its body then."""

    def check() -> dict[str, Any] | None:
        body: dict[str, Any] = client.get(f"/api/sessions/{sid}").json()
        return body if body["progress"]["trajectories"] >= n else None

    return poll_until(check, timeout, f"session {sid} with {n} trajectories", 0.05)
