"""The FastAPI application: API under ``/api``, the built dashboard at ``/``."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import secrets
import threading
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from backend import __version__
from backend.api.docs import install_api_docs
from backend.api.errors import install_handlers
from backend.api.main import api_router
from backend.api.security import SecurityHeaders, TokenMiddleware
from backend.config import Settings, get_settings
from backend.rigs.directory import RigDirectory
from backend.rigs.realtime import RealtimeScheduling
from backend.services.compute import ComputePool
from backend.services.estop import PendingStop, StopKeeper
from backend.services.hub import EventHub
from backend.services.plant_files import use_plant_dir
from backend.services.rig_control import RigSupervisor
from backend.services.viewer import PlantViewer
from backend.services.worker_process import RigLink
from backend.services.workers import WorkerPool
from backend.state import LabState
from backend.zenoh_auth import router_guard
from backend.zenoh_peer import ZenohPeer
from storage import Repository, reserve
from storage.backup import ServerLock

log = logging.getLogger("erlab")

_PLACEHOLDER = """<!doctype html><html><head><meta charset="utf-8"><title>ER Lab</title></head>
<body><h1>ER Lab</h1><p>The dashboard has not been built: run <code>make run</code>.</p></body></html>"""


def make_pool(settings: Settings, repo: Repository, hub: EventHub, link: RigLink) -> WorkerPool:
    """The local worker pool, or with ``executor: ray`` the pool that runs simulated sessions on a Ray
    cluster (imported only then: Ray is a large import)."""
    if settings.executor == "ray":
        from backend.services.ray_pool import RayPool

        return RayPool(
            settings.db_path,
            repo,
            hub,
            address=settings.ray_address or None,
            size=settings.workers,
            link=link,
            outbox_bytes=settings.ray_outbox_bytes,
        )
    return WorkerPool(settings.db_path, repo, hub, size=settings.workers, link=link)


def alarm_to(repo: Repository, pool: WorkerPool) -> Callable[[PendingStop], None]:
    """An unconfirmed emergency stop: in the session's log and on its live stream (the dashboard's alarm)."""

    def alarm(stop: PendingStop) -> None:
        if stop.session is not None:
            with contextlib.suppress(Exception):
                repo.log_event(stop.session, "error", "estop", stop.alarm or "", stop.view())
            pool.publish(stop.session, "alarm", {"alarm": stop.alarm, "rig": stop.rig, "stop": stop.view()})

    return alarm


def confirmed_to(repo: Repository, pool: WorkerPool) -> Callable[[PendingStop], None]:
    def confirmed(stop: PendingStop) -> None:
        if stop.session is not None:
            message = f"rig {stop.rig} confirmed the emergency stop after {stop.confirmed_ms:.0f} ms ({stop.sends} sends)"
            with contextlib.suppress(Exception):
                repo.log_event(
                    stop.session, "warning" if stop.alarmed else "info", "estop", message, stop.view()
                )
            pool.publish(stop.session, "alarm", {"alarm": None, "rig": stop.rig, "stop": stop.view()})

    return confirmed


def worker_endpoints(settings: Settings) -> tuple[str, ...]:
    """Where the workers (on this host) reach the rigs: the lab's own loopback endpoints when it listens on
    any (a TLS endpoint for other hosts needs certificates they do not hold), else all it listens on, else
    the deployment's router."""
    if not settings.zenoh_listen:
        return tuple(settings.zenoh_connect)
    local = [e for e in settings.zenoh_listen if "/127." in e or "/localhost:" in e or "/[::1]:" in e]
    return tuple(local or settings.zenoh_listen)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    token = settings.token or secrets.token_urlsafe(24)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        use_plant_dir(settings.data_dir)  # the lab's plant files, for it and every worker it spawns
        lock = ServerLock(settings.db_path).__enter__()  # one lab per database: a second one stops here
        repo = Repository(settings.db_path)  # a bad file stops the start here, with its name
        if not reserve.hold(settings.db_path):
            log.warning("the database's disk has little room: no reserve kept to record a full disk")
        interrupted = repo.interrupt_running()
        if interrupted:
            log.warning(
                "sessions %s were left running by a server that stopped: now interrupted", interrupted
            )
        hub = EventHub()
        hub.bind(asyncio.get_running_loop())
        # Workers reach rigs as clients of the lab's own router when it listens (the embedded default, as
        # the lab's user), else of the deployment's router with the lab's credentials (docker-compose.yml).
        guard = (
            router_guard(settings.data_dir, settings.rig_prefix)
            if settings.zenoh_enabled and settings.zenoh_listen and settings.zenoh_auth
            else None
        )
        if guard is not None:
            log.info(
                "Zenoh router: logins required (%s); rigs admitted: %s; admit one with `erlab rig add --id ID` "
                "(its credentials file goes to the rig) and restart the lab",
                guard.dictionary,
                ", ".join(guard.rigs) or "none",
            )
        elif settings.zenoh_enabled and settings.zenoh_listen:
            log.warning(
                "Zenoh router without logins (ERLAB_ZENOH_AUTH off): anyone who reaches %s can command "
                "and pose as any rig",
                ", ".join(settings.zenoh_listen),
            )
        user = guard.lab.user if guard is not None else settings.zenoh_user
        password = (
            guard.lab.password
            if guard is not None
            else settings.zenoh_password.get_secret_value()
            if settings.zenoh_password
            else None
        )
        link = RigLink(
            connect=worker_endpoints(settings),
            mode="client" if guard is not None or not settings.zenoh_listen else "peer",
            user=user,
            password=password,
            prefix=settings.rig_prefix,
            timeout=settings.rig_timeout,
            priority=settings.rig_priority,
            missed_limit=settings.rig_missed_limit,
        )
        pool = make_pool(settings, repo, hub, link)
        peer = ZenohPeer(
            connect=settings.zenoh_connect,
            listen=settings.zenoh_listen,
            multicast=settings.zenoh_multicast,
            mode=settings.zenoh_mode,
            user=None if guard is not None else settings.zenoh_user,
            password=None if guard is not None else password,
            config_file=settings.zenoh_config,
            dictionary=None if guard is None else guard.dictionary,
            access_control=None if guard is None else guard.access_control,
        )
        if settings.zenoh_enabled:
            peer.open()
            # the router carries every rig state and action: its threads run real-time like the loops' own
            RealtimeScheduling(settings.rig_priority, threads=peer.threads).enter()
        viewer = PlantViewer(
            host="127.0.0.1", port=settings.viewer_port
        )  # loopback only: reached through the lab
        pool.on_state = viewer.on_state
        rigs = RigDirectory(peer.session, settings.rig_prefix) if peer.session is not None else None
        stops = (
            None
            if rigs is None
            else StopKeeper(rigs, on_alarm=alarm_to(repo, pool), on_confirmed=confirmed_to(repo, pool))
        )
        compute = ComputePool(processes=settings.compute_processes)
        app.state.lab = LabState(
            settings=settings,
            zenoh=peer,
            repo=repo,
            hub=hub,
            pool=pool,
            token=token,
            viewer=viewer,
            rigs=rigs,
            stops=stops,
            heavy=threading.BoundedSemaphore(settings.heavy_reads),
            compute=compute,
        )
        supervisor = RigSupervisor(app.state.lab)
        try:
            yield
        finally:
            supervisor.close()
            if stops is not None:
                stops.close()
            await asyncio.to_thread(pool.shutdown)
            if rigs is not None:
                rigs.close()
            viewer.close()
            await asyncio.to_thread(compute.close)
            peer.close()
            with contextlib.suppress(Exception):  # a full or damaged disk must not stop the shutdown
                repo.checkpoint()  # erlab.db alone then holds everything (no commits left in -wal)
            repo.close()
            lock.__exit__()

    app = FastAPI(title="ER Lab", version=__version__, lifespan=lifespan, docs_url=None, redoc_url=None)
    install_handlers(app)
    install_api_docs(app)
    app.state.token = token
    app.add_middleware(TokenMiddleware, token=token, body_seconds=settings.http_body_timeout)
    app.add_middleware(SecurityHeaders)  # outermost: the token's refusals carry the headers too
    app.include_router(api_router)

    dist = settings.frontend_dist
    if (dist / "index.html").is_file():
        app.mount("/", StaticFiles(directory=dist, html=True), name="frontend")
    else:

        @app.get("/", response_class=HTMLResponse, include_in_schema=False)
        def placeholder() -> str:
            return _PLACEHOLDER

    return app
