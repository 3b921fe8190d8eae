"""The HTTP layer: the token, typed errors from the lab's answers, retries only where a request is safe to
repeat, and the WebSocket streams."""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import httpx

from erlab._errors import (
    BusyError,
    ConflictError,
    InvalidError,
    LabError,
    NotFoundError,
    StorageFullError,
    UnauthorizedError,
    UnreachableError,
)

DEFAULT_URL = "http://127.0.0.1:8000"
RETRIES = 3
"""Attempts of a request that is safe to repeat (a GET) when the lab is unreachable for a moment or busy."""


def find_token(token: str | None, url: str) -> str | None:
    """The token to present: the one given, else ``ERLAB_TOKEN``, else the login URL a local lab wrote in
    its data dir (``$ERLAB_DATA_DIR`` or ./var: ``login-url``) when ``url`` is on this host."""
    if token:
        return token
    if os.environ.get("ERLAB_TOKEN"):
        return os.environ["ERLAB_TOKEN"]
    host = urlsplit(url).hostname or ""
    if host not in ("127.0.0.1", "localhost", "::1"):
        return None
    login = Path(os.environ.get("ERLAB_DATA_DIR", "var")) / "login-url"
    with contextlib.suppress(OSError):
        found = parse_qs(urlsplit(login.read_text(encoding="utf-8").strip()).query).get("token")
        if found:
            return found[0]
    return None


def _message(response: httpx.Response) -> tuple[str, Any]:
    """The lab's own words for a refusal: its ``detail`` (a 422's problems joined), else the body."""
    try:
        body = response.json()
    except ValueError:
        return response.text[:500] or response.reason_phrase, None
    detail = body.get("detail") if isinstance(body, dict) else body
    if isinstance(detail, list):
        parts = [str(d.get("msg", d)) if isinstance(d, dict) else str(d) for d in detail]
        return "; ".join(parts), detail
    return str(detail), detail


def raise_for(response: httpx.Response) -> None:
    """The typed error of a refused answer (nothing for a 2xx)."""
    code = response.status_code
    if code < 400:
        return
    message, detail = _message(response)
    where = f"{response.request.method} {response.request.url.path}: {message}"
    if code == 401:
        raise UnauthorizedError(where, status=code, detail=detail)
    if code == 404:
        raise NotFoundError(where, status=code, detail=detail)
    if code == 409:
        raise ConflictError(where, status=code, detail=detail)
    if code in (400, 413, 422):
        raise InvalidError(where, status=code, detail=detail)
    if code == 503:
        retry = response.headers.get("retry-after", "1")
        raise BusyError(
            where, status=code, detail=detail, retry_after=float(retry) if retry.isdigit() else 1.0
        )
    if code == 507:
        raise StorageFullError(where, status=code, detail=detail)
    raise LabError(where, status=code, detail=detail)


class Transport:
    """One lab's HTTP API with its token."""

    def __init__(self, url: str, token: str | None, *, timeout: float) -> None:
        self.url = url.rstrip("/")
        self.token = find_token(token, self.url)
        headers = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)

    def request(
        self, method: str, path: str, *, params: dict[str, Any] | None = None, body: Any = None
    ) -> Any:
        """The answer's JSON (None for 204). A GET is tried again when the lab was unreachable for a moment
        or busy; a request that changes something is sent once."""
        safe = method == "GET"
        params = {k: v for k, v in (params or {}).items() if v is not None}
        for attempt in range(RETRIES if safe else 1):
            try:
                response = self._http.request(method, path, params=params or None, json=body)
            except httpx.TransportError as exc:
                if attempt + 1 < (RETRIES if safe else 1):
                    time.sleep(0.5 * (attempt + 1))
                    continue
                raise UnreachableError(f"no lab answers at {self.url}: {exc}") from None
            try:
                raise_for(response)
            except BusyError as exc:
                if safe and attempt + 1 < RETRIES:
                    time.sleep(min(exc.retry_after, 5.0))
                    continue
                raise
            if response.status_code == 204 or not response.content:
                return None
            if response.headers.get("content-type", "").startswith("application/json"):
                return response.json()
            return response.content
        raise AssertionError("unreachable")  # pragma: no cover

    def get(self, path: str, **params: Any) -> Any:
        return self.request("GET", path, params=params)

    def post(self, path: str, body: Any = None) -> Any:
        return self.request("POST", path, body=body if body is not None else {})

    def stream(self, path: str, *, timeout: float) -> Iterator[dict[str, Any] | None]:
        """The messages of a WebSocket stream of the lab; None each ``timeout`` seconds without one (the
        caller checks what it waits for by a read then)."""
        from websockets.exceptions import ConnectionClosed, InvalidStatus
        from websockets.sync.client import connect

        ws_url = self.url.replace("http://", "ws://", 1).replace("https://", "wss://", 1) + path
        headers = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        try:
            ws = connect(ws_url, additional_headers=headers, open_timeout=10)
        except (OSError, InvalidStatus) as exc:
            raise UnreachableError(f"no lab stream at {ws_url}: {exc}") from None
        with ws:
            while True:
                try:
                    text = ws.recv(timeout=timeout)
                except TimeoutError:
                    yield None
                    continue
                except ConnectionClosed as closed:
                    code = closed.rcvd.code if closed.rcvd is not None else None
                    reason = closed.rcvd.reason if closed.rcvd is not None else ""
                    if code == 4401:
                        raise UnauthorizedError(f"stream {path}: {reason}", status=401) from None
                    if code == 4404:
                        raise NotFoundError(f"stream {path}: {reason}", status=404) from None
                    return
                yield json.loads(text)

    def close(self) -> None:
        self._http.close()
