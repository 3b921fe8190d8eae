"""The ``/api`` router: every resource router is included here."""

from fastapi import APIRouter

from backend.api.routes import (
    algorithms,
    experiments,
    health,
    plants,
    results,
    rigs,
    sessions,
    stream,
    viewer,
)

api_router = APIRouter(prefix="/api")
api_router.include_router(health.router)
api_router.include_router(plants.router)
api_router.include_router(rigs.router)
api_router.include_router(algorithms.router)
api_router.include_router(sessions.router)
api_router.include_router(results.router)
api_router.include_router(experiments.router)
api_router.include_router(stream.router)
api_router.include_router(viewer.router)
