"""``GET /api/health``: is the service up, which version, where its data lives."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from backend import __version__
from backend.api.deps import LabDep

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: str
    version: str
    database: str
    zenoh: dict[str, object]
    workers: dict[str, object]


@router.get("/health", response_model=Health)
def health(lab: LabDep) -> Health:
    return Health(
        status="ok",
        version=__version__,
        database=str(lab.settings.db_path.resolve()),
        zenoh=lab.zenoh.status(),
        workers=lab.pool.state(),
    )
