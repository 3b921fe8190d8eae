"""``GET /api/health``: is the service up and which version; with the token also where its data lives,
its Zenoh peer and its workers (nothing about the installation is told to whoever asks without it)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from pydantic import BaseModel

from backend import __version__
from backend.api.deps import LabDep
from backend.api.security import _cookies, presented_token, token_ok

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: str
    version: str
    database: str | None = None
    zenoh: dict[str, object] | None = None
    workers: dict[str, object] | None = None


@router.get("/health", response_model=Health, response_model_exclude_none=True)
def health(lab: LabDep, request: Request) -> Health:
    headers = {k.lower(): v for k, v in request.headers.items()}
    if not token_ok(presented_token(headers, _cookies(headers), {}), lab.token):
        return Health(status="ok", version=__version__)
    return Health(
        status="ok",
        version=__version__,
        database=str(lab.settings.db_path.resolve()),
        zenoh=lab.zenoh.status(),
        workers=lab.pool.state(),
    )
