"""The token that guards every route but ``/api/health``, as Jupyter does it: ``Authorization: Bearer``,
or a cookie set by opening ``/?token=<token>``; plus a request-body size limit."""

from __future__ import annotations

import hmac

from starlette.middleware.base import BaseHTTPMiddleware, RequestResponseEndpoint
from starlette.requests import Request
from starlette.responses import JSONResponse, RedirectResponse, Response
from starlette.types import ASGIApp

COOKIE = "erlab_token"
OPEN_PATHS = ("/api/health",)
MAX_BODY = 1_000_000


def token_ok(presented: str | None, token: str) -> bool:
    return presented is not None and hmac.compare_digest(presented.encode(), token.encode())


def presented_token(
    request_headers: dict[str, str] | object, cookies: dict[str, str], query: dict[str, str]
) -> str | None:
    auth = getattr(request_headers, "get", lambda _k, _d=None: None)("authorization")
    if auth and auth.lower().startswith("bearer "):
        return str(auth[7:].strip())
    return cookies.get(COOKIE) or query.get("token")


class TokenMiddleware(BaseHTTPMiddleware):
    def __init__(self, app: ASGIApp, token: str) -> None:
        super().__init__(app)
        self.token = token

    async def dispatch(self, request: Request, call_next: RequestResponseEndpoint) -> Response:
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > MAX_BODY:
            return JSONResponse({"detail": f"request body over {MAX_BODY} bytes"}, status_code=413)
        path = request.url.path
        if path in OPEN_PATHS:
            return await call_next(request)
        query_token = request.query_params.get("token")
        if not path.startswith("/api") and query_token is not None:
            if not token_ok(query_token, self.token):
                return JSONResponse({"detail": "wrong token"}, status_code=401)
            response = RedirectResponse(url=path, status_code=303)
            response.set_cookie(COOKIE, self.token, httponly=True, samesite="strict")
            return response
        if not token_ok(presented_token(request.headers, dict(request.cookies), {}), self.token):
            if not path.startswith("/api"):
                return JSONResponse(
                    {"detail": "open the login URL printed at start (/?token=…)"}, status_code=401
                )
            return JSONResponse(
                {"detail": "missing or wrong token"}, status_code=401, headers={"WWW-Authenticate": "Bearer"}
            )
        return await call_next(request)
