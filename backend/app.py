"""The FastAPI application: API under ``/api``, the built dashboard at ``/``."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from backend import __version__
from backend.api.main import api_router
from backend.config import Settings, get_settings
from backend.state import LabState
from backend.zenoh_peer import ZenohPeer

_PLACEHOLDER = """<!doctype html><html><head><meta charset="utf-8"><title>ER Lab</title></head>
<body><h1>ER Lab</h1><p>The dashboard has not been built: run <code>make run</code>.</p></body></html>"""


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        peer = ZenohPeer(connect=settings.zenoh_connect, listen=settings.zenoh_listen)
        if settings.zenoh_enabled:
            peer.open()
        app.state.lab = LabState(settings=settings, zenoh=peer)
        try:
            yield
        finally:
            peer.close()

    app = FastAPI(title="ER Lab", version=__version__, lifespan=lifespan)
    app.include_router(api_router)

    dist = settings.frontend_dist
    if (dist / "index.html").is_file():
        app.mount("/", StaticFiles(directory=dist, html=True), name="frontend")
    else:

        @app.get("/", response_class=HTMLResponse, include_in_schema=False)
        def placeholder() -> str:
            return _PLACEHOLDER

    return app
