"""The 3D view of a plant (viser), embedded in the session page.

Public face: ``PlantViewer`` — started on first use, one scene at a time, shared by every browser that
connects; ``show(plant, states)`` replays a trajectory or a rollout at real speed."""

from __future__ import annotations

import secrets
import threading
from typing import Any

import numpy as np

import plants
from backend.services.viewer._gate import SECRET_HEADER, only_with
from backend.services.viewer._player import Player
from backend.services.viewer._scenes import CAMERAS, SCENES, Pose

__all__ = ["SECRET_HEADER", "PlantViewer"]


class PlantViewer:
    def __init__(self, *, host: str, port: int) -> None:
        self._host = host
        self._port = port
        self._server: Any = None
        self._plant: str | None = None
        self._pose: Pose | None = None
        self._player = Player()
        self._lock = threading.Lock()
        self._following: int | None = None
        self.secret = secrets.token_urlsafe(32)
        """What the lab's relay adds to every request it passes to viser (``SECRET_HEADER``)."""

    def _ensure(self) -> Any:
        if self._server is None:
            import viser  # heavy: only when someone asks for the 3D view

            with only_with(self.secret):
                self._server = viser.ViserServer(host=self._host, port=self._port, label="ER Lab")
            # the panel holds nothing the lab uses; open it covers a third of the embedded frame (issue 19,
            # point 9): start minimized, replayed to every browser that connects later
            self._server.gui.main_panel.minimize()
        return self._server

    def info(self) -> dict[str, Any]:
        with self._lock:
            server = self._ensure()
            return {
                "port": server.get_port(),
                "clients": len(server.get_clients()),
                "plant": self._plant,
                "playing": self._player.now_playing,
            }

    def _scene_for(self, plant: str) -> Pose:
        server = self._ensure()
        if self._plant != plant or self._pose is None:
            server.scene.reset()
            server.scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, section_size=0.5)
            self._pose = SCENES[plant](server.scene)
            position, look_at = CAMERAS[plant]
            server.initial_camera.position = position
            server.initial_camera.look_at = look_at
            for client in server.get_clients().values():
                client.camera.position = position
                client.camera.look_at = look_at
            self._plant = plant
        return self._pose

    def pose(self, plant: str, state: np.ndarray, label: dict[str, Any]) -> dict[str, Any]:
        """Set up the plant's scene and hold it at ``state``: a session page shows its own plant from the
        start, before anything is played."""
        with self._lock:
            self._player.stop()
            self._following = None
            self._scene_for(plant)(np.asarray(state, dtype=np.float64))
            self._player.now_playing = {"plant": plant, **label, "frames": 1, "seconds": 0.0}
            return dict(self._player.now_playing)

    def show(self, plant: str, states: np.ndarray, label: dict[str, Any]) -> dict[str, Any]:
        """Set up the plant's scene and play ``states`` at the plant's real speed."""
        spec = plants.spec(plant)
        with self._lock:
            self._following = None
            pose = self._scene_for(plant)
            pose(states[0])
            self._player.play(
                np.asarray(states, dtype=np.float64),
                spec.ts,
                pose,
                self._server.atomic,
                {"plant": plant, **label},
            )
            return dict(self._player.now_playing)

    def follow(self, plant: str, session_id: int) -> dict[str, Any]:
        """Pose the scene from the live state feed of a running session (the rig, or a simulation)."""
        with self._lock:
            self._player.stop()
            self._scene_for(plant)
            self._following = session_id
            self._player.now_playing = {
                "plant": plant,
                "session": session_id,
                "what": "live",
                "frames": 0,
                "seconds": 0.0,
            }
            return dict(self._player.now_playing)

    def on_state(self, session_id: int, state: list[float]) -> None:
        """One state of the live feed (≤ 30 Hz); ignored unless this session is followed."""
        if self._following != session_id or self._pose is None or self._server is None:
            return
        with self._server.atomic():
            self._pose(np.asarray(state, dtype=np.float64))
        self._player.now_playing["frames"] = int(self._player.now_playing.get("frames", 0)) + 1  # type: ignore[call-overload]

    def close(self) -> None:
        self._player.stop()
        if self._server is not None:
            self._server.stop()
            self._server = None
