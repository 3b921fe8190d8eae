"""Where a reproduction runs: an ER Lab server (started here, in this process, or one already running at a
URL) reached over its REST API, and the emulated rigs a real-time suite needs, as separate processes."""

from __future__ import annotations

import contextlib
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from backend.api.guarded_http import server_options
from backend.config import Settings
from backend.rigs.emulated import serve_command
from erlab import Lab, LabError


@contextlib.contextmanager
def embedded_lab(settings: Settings) -> Iterator[Lab]:
    """A lab server in a thread of this process (uvicorn on settings.host:port), stopped on exit."""
    import uvicorn

    from backend.app import create_app

    app = create_app(settings)
    server = uvicorn.Server(uvicorn.Config(app, **server_options(settings), log_level="warning"))
    thread = threading.Thread(target=server.run, name="erlab-reproduce-server", daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise LabError(f"the lab server did not start on {settings.host}:{settings.port} (port in use?)")
        time.sleep(0.05)
    port = server.servers[0].sockets[0].getsockname()[1] if settings.port == 0 else settings.port
    client = Lab(f"http://{settings.host}:{port}", app.state.token)
    try:
        yield client
    finally:
        client.close()
        server.should_exit = True
        thread.join(timeout=60)


def rig_ids(count: int, plant: str, prefix: str = "repro") -> list[str]:
    return [f"{prefix}-{plant}-{i + 1}" for i in range(count)]


@contextlib.contextmanager
def emulated_rigs(
    ids: list[str],
    plant: str,
    connect: str,
    realism: tuple[str, ...],
    client: Lab,
    logins: dict[str, Path] | None = None,
) -> Iterator[list[str]]:
    """Emulated rigs (``erlab rig serve``) connected to the lab's Zenoh endpoint, each logged in with its
    credentials file when the lab's router authenticates; their ids once the lab lists them online."""
    logins = logins or {}
    procs = [
        subprocess.Popen(
            serve_command(
                plant,
                rig_id,
                connect,
                "--seed",
                str(i),
                *realism,
                *(("--credentials", str(logins[rig_id])) if rig_id in logins else ()),
            ),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        for i, rig_id in enumerate(ids)
    ]
    try:
        deadline = time.monotonic() + 60
        while True:
            online = {p["rig"] for p in client.plants().records if p.get("kind") == "rig"}
            if set(ids) <= online:
                break
            for proc in procs:
                if proc.poll() is not None:
                    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
                    raise LabError(f"an emulated rig exited with status {proc.returncode}: {err[-500:]}")
            if time.monotonic() > deadline:
                raise LabError(f"rigs {ids} did not come online within 60 s (online: {sorted(online)})")
            time.sleep(0.2)
        yield ids
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
