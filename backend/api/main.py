"""The ``/api`` router: every resource router is included here."""

from fastapi import APIRouter

from backend.api.routes import health, plants

api_router = APIRouter(prefix="/api")
api_router.include_router(health.router)
api_router.include_router(plants.router)
