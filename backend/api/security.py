"""The token that guards every route but ``/api/health``, as Jupyter does it: ``Authorization: Bearer``,
or a cookie set by opening ``/?token=<token>``; plus a request-body size limit. Plain ASGI middleware, so
it costs microseconds and leaves WebSockets to check the token themselves (``presented_token``)."""

from __future__ import annotations

import asyncio
import hmac
import json
from collections.abc import Mapping
from typing import Any
from urllib.parse import parse_qs, quote

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.api.body_guard import json_body_problem

COOKIE = "erlab_token"
OPEN_PATHS = ("/api/health",)
MAX_BODY = 1_000_000
MAX_COOKIE = 8192


def token_ok(presented: str | None, token: str) -> bool:
    return presented is not None and hmac.compare_digest(presented.encode(), token.encode())


def presented_token(
    headers: Mapping[str, str], cookies: Mapping[str, str], query: Mapping[str, str]
) -> str | None:
    auth = headers.get("authorization")
    if auth and auth.lower().startswith("bearer "):
        return auth[7:].strip()
    return cookies.get(COOKIE) or query.get("token")


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}


def _cookies(headers: Mapping[str, str]) -> dict[str, str]:
    """The lab's own cookie, if the request carries it. Read by splitting on ';' — linear in the header,
    which http.cookies is not (CVE-2024-7592: quadratic in backslashes, on the event loop, before any token
    check) — and only up to MAX_COOKIE characters (the protocol already bounds all headers)."""
    raw = headers.get("cookie", "")
    if len(raw) > MAX_COOKIE:
        return {}
    for part in raw.split(";"):
        name, sep, value = part.strip().partition("=")
        if sep and name == COOKIE:
            return {COOKIE: value.strip().strip('"')}
    return {}


async def _reply(
    send: Send, status: int, body: dict[str, Any], headers: list[tuple[bytes, bytes]] | None = None
) -> None:
    payload = json.dumps(body).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(payload)).encode()),
                *(headers or []),
            ],
        }
    )
    await send({"type": "http.response.body", "body": payload})


_PAGE = """<!doctype html><html lang="en"><head><meta charset="utf-8"><title>ER Lab: {title}</title>
<style>body{{font-family:system-ui,sans-serif;max-width:40rem;margin:4rem auto;padding:0 1rem;color:#1c2230}}
code{{background:#eef1f6;padding:0 .3rem}}</style></head><body><h1>ER Lab: {title}</h1><p>{text}</p>
<p>The login URL is printed by <code>erlab serve</code> (or <code>make run</code>) when it starts, and kept in
<code>&lt;data dir&gt;/login-url</code> when it runs without a terminal.</p></body></html>"""


async def _reply_page(send: Send, status: int, title: str, text: str) -> None:
    """The same refusal as a page, for a browser (a person opening a link, not a script)."""
    payload = _PAGE.format(title=title, text=text).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"text/html; charset=utf-8"),
                (b"content-length", str(len(payload)).encode()),
            ],
        }
    )
    await send({"type": "http.response.body", "body": payload})


def safe_location(path: str) -> str | None:
    """Where the login redirect may send the browser: a path on this server, or None when the path is not
    one (``//host`` and ``/\\host`` are other servers to a browser; a control character could split the
    header)."""
    if any(ord(c) < 0x20 or ord(c) == 0x7F for c in path):
        return None
    if not path.startswith("/") or path[1:2] in ("/", "\\") or "\\" in path:
        return "/"
    return path


async def _read_limited(receive: Receive, limit: int) -> tuple[list[Message], bool]:
    """The request's body messages, read as they stream (a chunked body announces no length), and whether
    it stayed within ``limit`` bytes. Reading stops at the limit."""
    messages: list[Message] = []
    size = 0
    while True:
        message = await receive()
        messages.append(message)
        if message["type"] != "http.request":
            return messages, True
        size += len(message.get("body", b""))
        if size > limit:
            return messages, False
        if not message.get("more_body", False):
            return messages, True


class TokenMiddleware:
    def __init__(self, app: ASGIApp, token: str, body_seconds: float = 30.0) -> None:
        self.app = app
        self.token = token
        self.body_seconds = body_seconds
        """A body not complete within this many seconds is refused (408): a slow sender holds nothing."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        length = headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > MAX_BODY:
            await _reply(send, 413, {"detail": f"request body over {MAX_BODY} bytes"})
            return
        body = b""
        if scope.get("method") in ("POST", "PUT", "PATCH", "DELETE") and length != "0":
            # every body is read here first, within its deadline, counted as it streams (a chunked one
            # announces no length); the app then gets what was read
            try:
                async with asyncio.timeout(self.body_seconds):
                    messages, within = await _read_limited(receive, MAX_BODY)
            except TimeoutError:
                await _reply(
                    send,
                    408,
                    {"detail": f"request body not complete within {self.body_seconds:g} s"},
                    [(b"connection", b"close")],
                )
                return
            body = b"".join(m.get("body", b"") for m in messages)
            if not within:
                await _reply(
                    send, 413, {"detail": f"request body over {MAX_BODY} bytes"}, [(b"connection", b"close")]
                )
                return
            pending = iter(messages)

            async def replay() -> Message:
                return next(pending, None) or await receive()

            receive = replay
        path: str = scope["path"]
        if path in OPEN_PATHS:
            await self.app(scope, receive, send)
            return
        query = {k: v[0] for k, v in parse_qs(scope.get("query_string", b"").decode("latin-1")).items()}
        browser = "text/html" in headers.get("accept", "")
        if not path.startswith("/api") and "token" in query:
            if not token_ok(query["token"], self.token):
                if browser:
                    await _reply_page(
                        send,
                        401,
                        "wrong token",
                        "This link's token is not the lab's: it may be from an earlier start.",
                    )
                else:
                    await _reply(send, 401, {"detail": "wrong token"})
                return
            location = safe_location(path)
            if location is None:
                await _reply(send, 400, {"detail": "the path holds control characters"})
                return
            cookie = f"{COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/"
            await send(
                {
                    "type": "http.response.start",
                    "status": 303,
                    "headers": [
                        (b"location", quote(location, safe="/-._~!$&'()*+,;=:@%").encode("ascii")),
                        (b"set-cookie", cookie.encode()),
                        (b"content-length", b"0"),
                    ],
                }
            )
            await send({"type": "http.response.body", "body": b""})
            return
        if not token_ok(presented_token(headers, _cookies(headers), {}), self.token):
            if not path.startswith("/api") and browser:
                await _reply_page(send, 401, "log in", "Open the login URL printed at start (/?token=…).")
            elif not path.startswith("/api"):
                await _reply(send, 401, {"detail": "open the login URL printed at start (/?token=…)"})
            else:
                await _reply(
                    send, 401, {"detail": "missing or wrong token"}, [(b"www-authenticate", b"Bearer")]
                )
            return
        if body and "json" in headers.get("content-type", "application/json"):
            refused = json_body_problem(body)
            if refused is not None:
                loc, problem = refused
                detail = [{"loc": ["body", *loc], "msg": problem, "type": "value_error"}]
                await _reply(send, 422, {"detail": detail})
                return
        await self.app(scope, receive, send)


DASHBOARD_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
    "connect-src 'self'; frame-src 'self'; worker-src 'self' blob:; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors 'self'"
)
"""The dashboard's page and the API's answers: only this server's own scripts, connections and frames."""
DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; worker-src 'self' blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors 'self'"
)
"""Swagger UI and ReDoc (backend/api/docs.py): their pages start them by inline scripts; nothing may come
from anywhere but the lab."""


FOREIGN_PAGES = ("/api/viewer/ui",)
"""Pages made by others (viser's client) keep their own needs: framing stays limited."""
API_DOCS = ("/docs", "/redoc")


class SecurityHeaders:
    """Headers on every HTTP answer: no framing by other sites (``frame-ancestors``, X-Frame-Options), no
    content-type sniffing, no Referer (a login URL's token must not leak to a link's target), and the
    dashboard's content security policy."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        if path.startswith(FOREIGN_PAGES):
            csp = "frame-ancestors 'self'"
        else:
            csp = DOCS_CSP if path in API_DOCS else DASHBOARD_CSP
        extra = [
            (b"x-content-type-options", b"nosniff"),
            (b"x-frame-options", b"SAMEORIGIN"),
            (b"referrer-policy", b"no-referrer"),
            (b"content-security-policy", csp.encode()),
        ]

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        await self.app(scope, receive, with_headers)
