"""Domain errors as HTTP answers with field-level messages."""

from __future__ import annotations

from typing import NoReturn

from fastapi import HTTPException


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
