"""The 3D view of a plant (viser), embedded in the session page.

Public face: ``PlantViewer`` — one viser server, started on first use, and a view per viewer: each browser
tab names its own (a key in its view's URL, ``/api/viewer/ui/v/<key>/``) and gets its own scene through
viser's per-client API, so two tabs on two sessions each show their own plant (issue 29, point 8: tab 1's
pendulum became the goalkeeper when tab 2 opened one). ``show(plant, states, viewer=key)`` replays a
trajectory or a rollout at real speed in that view; no key is the shared view at ``/api/viewer/ui/``."""

from __future__ import annotations

import re
import secrets
import threading
import time
from typing import Any

import numpy as np

import plants
from backend.services.viewer._gate import SECRET_HEADER, only_with
from backend.services.viewer._view import View

__all__ = ["SECRET_HEADER", "VIEWER_HEADER", "VIEWER_KEY", "PlantViewer"]

VIEWER_HEADER = "x-erlab-viewer"
"""What the lab's relay tells viser a connection's view is (the key of its URL)."""
VIEWER_KEY = re.compile(r"[A-Za-z0-9_-]{8,64}")
"""A viewer's key: what a tab makes up for itself (unguessable enough not to meet another's by chance)."""
MAX_VIEWS = 64
"""Views kept at once: beyond, the one longest unused without a client connected is forgotten."""


class PlantViewer:
    def __init__(self, *, host: str, port: int) -> None:
        self._host = host
        self._port = port
        self._server: Any = None
        self._views: dict[str, View] = {}
        self._lock = threading.Lock()
        self.secret = secrets.token_urlsafe(32)
        """What the lab's relay adds to every request it passes to viser (``SECRET_HEADER``)."""

    def _ensure(self) -> Any:
        if self._server is None:
            import viser  # heavy: only when someone asks for the 3D view

            with only_with(self.secret):
                server = viser.ViserServer(host=self._host, port=self._port, label="ER Lab")
            # the panel holds nothing the lab uses; open it covers a third of the embedded frame (issue 19,
            # point 9): start minimized, replayed to every browser that connects later
            server.gui.main_panel.minimize()
            server.on_client_connect(self._connected)
            server.on_client_disconnect(self._gone)
            self._server = server
        return self._server

    def _key_of(self, client: Any) -> str:
        """The view a client's connection was relayed for (viser keeps each client's connection)."""
        connection = self._server._websock_server._live_connections.get(client.client_id)
        request = getattr(connection, "request", None)
        key = "" if request is None else str(request.headers.get(VIEWER_HEADER, ""))
        return key if VIEWER_KEY.fullmatch(key) else ""

    def _connected(self, client: Any) -> None:
        with self._lock:
            view = self._view(self._key_of(client))
        view.attach(client)

    def _gone(self, client: Any) -> None:
        with self._lock:
            views = list(self._views.values())
        for view in views:
            view.detach(client.client_id)

    def _view(self, key: str) -> View:
        """The view ``key`` names (made on first use; the longest unused idle one goes beyond MAX_VIEWS)."""
        view = self._views.get(key)
        if view is None:
            if len(self._views) >= MAX_VIEWS:
                idle = [v for v in self._views.values() if v.clients == 0 and v.key != key]
                if idle:
                    oldest = min(idle, key=lambda v: v.used)
                    oldest.player.stop()
                    del self._views[oldest.key]
            view = self._views[key] = View(key)
        view.used = time.monotonic()
        return view

    def info(self, viewer: str = "") -> dict[str, Any]:
        with self._lock:
            server = self._ensure()
            view = self._views.get(viewer)
            return {
                "port": server.get_port(),
                "clients": 0 if view is None else view.clients,
                "all_clients": len(server.get_clients()),
                "plant": None if view is None else view.plant,
                "playing": {} if view is None else dict(view.player.now_playing),
            }

    def pose(
        self, plant: str, state: np.ndarray, label: dict[str, Any], *, viewer: str = ""
    ) -> dict[str, Any]:
        """Set up the plant's scene in the viewer's view and hold it at ``state``: a session page shows its
        own plant from the start, before anything is played."""
        with self._lock:
            self._ensure()
            view = self._view(viewer)
            view.set_plant(plant)
            view.hold(
                np.asarray(state, dtype=np.float64), {"plant": plant, **label, "frames": 1, "seconds": 0.0}
            )
            return dict(view.player.now_playing)

    def show(
        self, plant: str, states: np.ndarray, label: dict[str, Any], *, viewer: str = ""
    ) -> dict[str, Any]:
        """Set up the plant's scene in the viewer's view and play ``states`` at the plant's real speed."""
        spec = plants.spec(plant)
        with self._lock:
            self._ensure()
            view = self._view(viewer)
            view.set_plant(plant)
            view.play(np.asarray(states, dtype=np.float64), spec.ts, {"plant": plant, **label})
            return dict(view.player.now_playing)

    def follow(self, plant: str, session_id: int, *, viewer: str = "") -> dict[str, Any]:
        """Pose the viewer's view from the live state feed of a running session (the rig, or a simulation)."""
        with self._lock:
            self._ensure()
            view = self._view(viewer)
            view.set_plant(plant)
            now = {"plant": plant, "session": session_id, "what": "live", "frames": 0, "seconds": 0.0}
            view.follow(session_id, now)
            return dict(now)

    def on_state(self, session_id: int, state: list[float]) -> None:
        """One state of the live feed (≤ 30 Hz): posed in every view that follows this session."""
        views = [v for v in list(self._views.values()) if v.following == session_id]
        for view in views:
            view.pose(np.asarray(state, dtype=np.float64))
            playing = view.player.now_playing
            playing["frames"] = int(playing.get("frames", 0)) + 1  # type: ignore[call-overload]

    def close(self) -> None:
        with self._lock:
            for view in self._views.values():
                view.player.stop()
        if self._server is not None:
            self._server.stop()
            self._server = None
