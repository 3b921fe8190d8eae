"""The HTTP server's protocol with bounds on what a client can make it hold before a request is even
authenticated: header size and count, the time to send the headers, and connections per client address.

uvicorn's own httptools protocol, with these checks in its parser callbacks: a client that sends its
headers slowly (or nothing at all), too many or too large headers, or opens connection after connection is
answered and cut off at once, without reaching the app (and so without costing the event loop more than a
callback). The body's own deadline is the token middleware's (it reads every body before the app does).
"""

from __future__ import annotations

import asyncio
import json
from collections import Counter
from dataclasses import dataclass
from typing import Any, ClassVar

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from backend.config import Settings


@dataclass(frozen=True)
class HttpLimits:
    """What one client may hold of the server (Settings' http_* fields)."""

    header_seconds: float = 10.0
    """From a connection's opening (or the end of its previous request) to its request's last header."""
    max_header_bytes: int = 32 * 1024
    """The request line and headers together."""
    max_headers: int = 100
    connections_per_client: int = 128
    """Open connections from one client address at once; more are answered 503 and closed."""


class _RefusedError(Exception):
    """Raised in a parser callback to stop parsing a request the limits refuse."""


_REASONS = {408: b"Request Timeout", 431: b"Request Header Fields Too Large", 503: b"Service Unavailable"}


class GuardedHttpProtocol(HttpToolsProtocol):
    limits: ClassVar[HttpLimits] = HttpLimits()
    """Set once by ``erlab serve`` before the server starts (uvicorn makes the protocol from its config)."""
    open_per_client: ClassVar[Counter[str]] = Counter()

    _host: str | None = None
    _header_timer: asyncio.TimerHandle | None = None
    _refusal: tuple[int, str] | None = None
    _header_bytes = 0
    _header_count = 0

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        host = self.client[0] if self.client else "unknown"
        self._host = host
        self.open_per_client[host] += 1
        if self.open_per_client[host] > self.limits.connections_per_client:
            self._refuse(503, f"more than {self.limits.connections_per_client} connections from {host}")
            return
        self._arm_header_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._release()
        super().connection_lost(exc)

    def handle_websocket_upgrade(self) -> None:
        # the connection becomes the WebSocket protocol's (which never tells this one it closed)
        self._release()
        super().handle_websocket_upgrade()

    def _release(self) -> None:
        if self._host is not None:
            self.open_per_client[self._host] -= 1
            if self.open_per_client[self._host] <= 0:
                del self.open_per_client[self._host]
            self._host = None
        self._cancel_header_timer()

    def data_received(self, data: bytes) -> None:
        if self._refusal is not None:
            return  # answered and closing: nothing more is read
        super().data_received(data)

    # --- parser callbacks ----------------------------------------------------------------------------
    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._header_bytes = self._header_count = 0
        self._arm_header_timer()

    def on_url(self, url: bytes) -> None:
        self._count(len(url), 0)
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._count(len(name) + len(value) + 4, 1)
        super().on_header(name, value)

    def on_headers_complete(self) -> None:
        self._cancel_header_timer()
        super().on_headers_complete()

    def send_400_response(self, msg: str) -> None:
        # a callback's _RefusedError reaches uvicorn as a parser error: answer with the refusal instead
        if self._refusal is not None:
            self._write_refusal(*self._refusal)
        else:
            super().send_400_response(msg)

    # --- limits --------------------------------------------------------------------------------------
    def _count(self, size: int, headers: int) -> None:
        self._header_bytes += size
        self._header_count += headers
        if self._header_bytes > self.limits.max_header_bytes:
            self._refusal = (431, f"request line and headers over {self.limits.max_header_bytes} bytes")
            raise _RefusedError
        if self._header_count > self.limits.max_headers:
            self._refusal = (431, f"more than {self.limits.max_headers} request headers")
            raise _RefusedError

    def _arm_header_timer(self) -> None:
        self._cancel_header_timer()
        self._header_timer = self.loop.call_later(self.limits.header_seconds, self._headers_too_slow)

    def _cancel_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        if self.cycle is not None and not self.cycle.response_complete:
            return  # a request is being answered (its headers came in time)
        if self._header_count == 0 and self._header_bytes == 0 and self.cycle is not None:
            self.transport.close()  # idle between requests: uvicorn's keep-alive closes these anyway
            return
        self._refuse(408, f"request headers not complete within {self.limits.header_seconds:g} s")

    def _refuse(self, status: int, detail: str) -> None:
        self._refusal = (status, detail)
        self._write_refusal(status, detail)

    def _write_refusal(self, status: int, detail: str) -> None:
        self._cancel_header_timer()
        body = json.dumps({"detail": detail}).encode()
        head = [
            b"HTTP/1.1 %d %s\r\n" % (status, _REASONS[status]),
            b"content-type: application/json\r\n",
            b"content-length: %d\r\n" % len(body),
            b"connection: close\r\n",
        ]
        if status == 503:
            head.append(b"retry-after: 1\r\n")
        if not self.transport.is_closing():
            self.transport.write(b"".join(head) + b"\r\n" + body)
            self.transport.close()


def server_options(settings: Settings) -> dict[str, Any]:
    """uvicorn's options for the lab's server: this protocol, with the settings' limits."""
    GuardedHttpProtocol.limits = HttpLimits(
        header_seconds=settings.http_header_timeout,
        max_header_bytes=settings.http_max_header_bytes,
        max_headers=settings.http_max_headers,
        connections_per_client=settings.http_max_connections_per_client,
    )
    return {"http": GuardedHttpProtocol, "host": settings.host, "port": settings.port}
