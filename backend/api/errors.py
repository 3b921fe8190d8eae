"""Domain errors as HTTP answers with field-level messages."""

from __future__ import annotations

import logging
from typing import NoReturn

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import JSONResponse

from backend.services.compute import ComputeLostError
from storage import (
    DatabaseBusyError,
    DiskFullError,
    FencedError,
    NotADatabaseError,
    NotFoundError,
    ReadOnlyError,
    StorageError,
)

log = logging.getLogger(__name__)


def invalid(field: tuple[str, ...], message: str) -> NoReturn:
    """422 in FastAPI's own validation-error shape, so clients handle one format."""
    raise HTTPException(
        status_code=422, detail=[{"loc": ["body", *field], "msg": message, "type": "value_error"}]
    )


def invalid_all(problems: list[tuple[tuple[str, ...], str]]) -> NoReturn:
    """422 listing every field that is wrong (a form marks them all at once)."""
    raise HTTPException(
        status_code=422,
        detail=[
            {"loc": ["body", *field], "msg": message, "type": "value_error"} for field, message in problems
        ],
    )


def invalid_query(message: str) -> NoReturn:
    """422 for a query parameter whose value its type allows but the resource does not."""
    raise HTTPException(status_code=422, detail=[{"loc": ["query"], "msg": message, "type": "value_error"}])


def not_found(message: str) -> NoReturn:
    raise HTTPException(status_code=404, detail=message)


def conflict(message: str) -> NoReturn:
    raise HTTPException(status_code=409, detail=message)


# A storage error that reaches a route's caller: what it means for the request, never a bare 500. (A
# session deleted between a route's existence check and its action is NotFoundError: 404.)
_STORAGE_ANSWERS: list[tuple[type[StorageError], int, dict[str, str]]] = [
    (NotFoundError, 404, {}),
    (FencedError, 409, {}),
    (DatabaseBusyError, 503, {"Retry-After": "1"}),
    (DiskFullError, 507, {}),
    (ReadOnlyError, 507, {}),
    (NotADatabaseError, 503, {}),
]


def install_handlers(app: FastAPI) -> None:
    """Storage errors as the answers they mean; anything else a 500 that says nothing of the input (its
    cause is in the log)."""

    async def storage_error(request: Request, exc: Exception) -> JSONResponse:
        for kind, status, headers in _STORAGE_ANSWERS:
            if isinstance(exc, kind):
                return JSONResponse({"detail": str(exc)}, status_code=status, headers=headers)
        log.error("storage error on %s %s: %s", request.method, request.url.path, exc)
        return JSONResponse({"detail": f"storage error: {exc}"}, status_code=503)

    async def compute_lost(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": "1"})

    async def unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unexpected error on %s %s", request.method, request.url.path)
        return JSONResponse(
            {"detail": f"internal error ({type(exc).__name__}); the lab's log has it"}, status_code=500
        )

    app.add_exception_handler(StorageError, storage_error)
    app.add_exception_handler(ComputeLostError, compute_lost)
    app.add_exception_handler(Exception, unexpected)
