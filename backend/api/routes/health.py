"""``GET /api/health``: is the service up and which version; with the token also where its data lives,
its Zenoh peer and its workers (nothing about the installation is told to whoever asks without it)."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request
from pydantic import BaseModel, Field

import plants
from backend import __version__
from backend.api.deps import LabDep
from backend.api.security import _cookies, presented_token, token_ok

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: Literal["ok", "degraded"] = Field(
        description="degraded when the lab cannot do work it has room for (with the token: problems says why)"
    )
    version: str
    problems: list[str] | None = None
    database: str | None = None
    zenoh: dict[str, object] | None = None
    workers: dict[str, object] | None = None


@router.get("/health", response_model=Health, response_model_exclude_none=True)
def health(lab: LabDep, request: Request) -> Health:
    headers = {k.lower(): v for k, v in request.headers.items()}
    # a plug-in or plant file that did not load: the lab runs without it, and says so
    problems = lab.pool.problems() + [f"plant {f.source} did not load: {f.error}" for f in plants.failures()]
    status: Literal["ok", "degraded"] = "degraded" if problems else "ok"
    if not token_ok(presented_token(headers, _cookies(headers), {}), lab.token):
        return Health(status=status, version=__version__)
    return Health(
        status=status,
        version=__version__,
        problems=problems or None,
        database=str(lab.settings.db_path.resolve()),
        zenoh=lab.zenoh.status(),
        workers=lab.pool.state(),
    )
