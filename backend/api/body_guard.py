"""What a JSON body may hold before any route sees it: JSON as RFC 8259 defines it (no NaN or Infinity,
which Python's parser accepts, and no number it reads as infinity, such as 1e400), strings that are Unicode
(no lone surrogate, which SQLite cannot store and a response cannot echo), integers within 64 bits
(SQLite's, and every id's). A body outside these is refused with a 422 that names the problem and never
repeats the input."""

from __future__ import annotations

import json
import math
from typing import Any

INT64 = 2**63 - 1


class _BodyError(ValueError):
    def __init__(self, message: str, loc: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.loc = loc


def _constant(name: str) -> Any:
    raise _BodyError(f"{name} is not a JSON number (RFC 8259): send a finite number, or null")


def _walk(value: Any, loc: tuple[str, ...], where: str) -> None:
    """``loc``: the object keys down to the value (a field, as validation errors name it); ``where`` the
    same with list indices, for the message."""
    if isinstance(value, str):
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            raise _BodyError(
                f"{where or 'the body'} holds a lone UTF-16 surrogate, not a Unicode string", loc
            ) from None
    elif isinstance(value, bool):
        return
    elif isinstance(value, float):
        if not math.isfinite(value):  # 1e400: a JSON number, read as infinity
            raise _BodyError(f"{where or 'the body'}: a number beyond a 64-bit float's range", loc)
    elif isinstance(value, int):
        if not -INT64 - 1 <= value <= INT64:
            raise _BodyError(f"{where or 'the body'}: an integer beyond 64 bits", loc)
    elif isinstance(value, dict):
        for key, item in value.items():
            _walk(key, loc, where)
            _walk(item, (*loc, str(key)), f"{where}.{key}" if where else str(key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _walk(item, loc, f"{where}[{i}]")


def json_body_problem(body: bytes) -> tuple[tuple[str, ...], str] | None:
    """Where in the body (its keys) and why this JSON body is refused, or None (a body that is not JSON at
    all is left to the route's own validation, which says so)."""
    try:
        value = json.loads(body, parse_constant=_constant)
    except _BodyError as exc:
        return (), str(exc)
    except (ValueError, RecursionError):
        return None
    try:
        _walk(value, (), "")
    except _BodyError as exc:
        return exc.loc, str(exc)
    except RecursionError:
        return (), "the body nests too deeply"
    return None
