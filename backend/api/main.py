"""The ``/api`` router: every resource router is included here, each with the error answers it can give
declared (so the OpenAPI document tells clients and fuzzers the truth), and a last route that answers an
unknown method with 405 and the methods the path does take, an unknown path with 404."""

import re
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from backend.api.routes import (
    algorithms,
    bulk,
    camera,
    experiments,
    health,
    plants,
    results,
    rigs,
    run_table,
    sessions,
    stream,
    sweeps,
    viewer,
    viewer_proxy,
)
from backend.api.schemas import ErrorOut

ERRORS: dict[int | str, dict[str, Any]] = {
    400: {"model": ErrorOut, "description": "a body that cannot be parsed"},
    401: {"model": ErrorOut, "description": "missing or wrong token"},
    404: {"model": ErrorOut, "description": "no such resource"},
    409: {"model": ErrorOut, "description": "not allowed in the resource's present state"},
    408: {"model": ErrorOut, "description": "headers or body not sent within their deadline"},
    413: {"model": ErrorOut, "description": "request body over 1 000 000 bytes"},
    431: {"model": ErrorOut, "description": "request headers over their size or count bound"},
    503: {
        "model": ErrorOut,
        "description": "busy: every heavy-read slot, or this client's connections, taken; see Retry-After",
    },
}

api_router = APIRouter(prefix="/api")
api_router.include_router(health.router)
for module in (
    plants,
    rigs,
    algorithms,
    run_table,
    sessions,
    camera,
    results,
    experiments,
    sweeps,
    bulk,
    stream,
    viewer,
    viewer_proxy,
):
    api_router.include_router(module.router, responses=ERRORS)
api_router.include_router(run_table.groups_router, responses=ERRORS)

_METHODS = ["GET", "POST", "PUT", "PATCH", "DELETE", "HEAD", "OPTIONS"]


def _allowed_methods(openapi: dict[str, Any], path: str) -> set[str]:
    """The methods the OpenAPI document lists for every path template that matches ``path``."""
    allowed: set[str] = set()
    for template, operations in openapi.get("paths", {}).items():
        pattern = "^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(template)) + "$"
        if re.match(pattern, path):
            allowed |= {m.upper() for m in operations if m.upper() in _METHODS}
    if "GET" in allowed:
        allowed.add("HEAD")
    return allowed


@api_router.api_route("/{rest:path}", methods=_METHODS, include_in_schema=False)
def no_such_route(request: Request, rest: str) -> JSONResponse:
    """Reached only when no route took the request: 405 with ``Allow`` when the path exists for other
    methods (Starlette would name only the first route's), else 404."""
    allowed = _allowed_methods(request.app.openapi(), request.url.path)
    if allowed:
        return JSONResponse(
            {"detail": f"{request.method} is not allowed here; allowed: {', '.join(sorted(allowed))}"},
            status_code=405,
            headers={"Allow": ", ".join(sorted(allowed))},
        )
    return JSONResponse({"detail": f"no API route {request.url.path}"}, status_code=404)
