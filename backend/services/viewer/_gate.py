"""viser's port answers only the lab's relay: every HTTP request and WebSocket handshake must carry a
secret header the relay adds (backend/api/routes/viewer_proxy.py). viser has no authentication of its own,
and its loopback port served the scene, and took commands, from any process of the host.

viser builds its server with ``websockets.asyncio.server.serve`` inside its own thread; while one
``ViserServer`` starts, that function is wrapped so its ``process_request`` checks the header first. The
test that reaches the port directly (tests/backend/test_http_limits.py) fails if a viser upgrade changes
how it serves."""

from __future__ import annotations

import contextlib
import hmac
import http
import threading
from collections.abc import Callable, Iterator
from typing import Any

import websockets.asyncio.server

SECRET_HEADER = "x-erlab-viewer-secret"
_starting = threading.Lock()  # one server at a time starts under the wrapper


@contextlib.contextmanager
def only_with(secret: str) -> Iterator[None]:
    """While a ``ViserServer`` is made inside this block, it refuses any request without ``secret``."""
    with _starting:
        original = websockets.asyncio.server.serve

        def serve(*args: Any, process_request: Callable[..., Any] | None = None, **kwargs: Any) -> Any:
            def gate(connection: Any, request: Any) -> Any:
                presented = request.headers.get(SECRET_HEADER, "")
                if not hmac.compare_digest(presented.encode(), secret.encode()):
                    return connection.respond(
                        http.HTTPStatus.FORBIDDEN, "the 3D view is reached through the lab only\n"
                    )
                return None if process_request is None else process_request(connection, request)

            return original(*args, process_request=gate, **kwargs)

        websockets.asyncio.server.serve = serve  # type: ignore[misc, assignment]
        try:
            yield
        finally:
            websockets.asyncio.server.serve = original  # type: ignore[misc]
