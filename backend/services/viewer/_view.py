"""One viewer's 3D view: the plant its browser tab shows, the state it holds, what plays into it, and the
viser clients that show it (a tab that reloads or reconnects comes back as a new client of the same view).
Each client gets its own scene (viser's per-client ``client.scene``): what one tab plays never reaches
another."""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Any

import numpy as np

import plants
from backend.services.viewer._player import Player
from backend.services.viewer._scenes import CAMERAS, GENERIC_CAMERA, SCENES, Pose, generic


def build_scene(client: Any, plant: str) -> Pose:
    """Set up ``plant``'s scene in one client's own scene, framed by its own camera."""
    client.scene.reset()
    client.scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, section_size=0.5)
    if plant in SCENES:
        pose = SCENES[plant](client.scene)
        position, look_at = CAMERAS[plant]
    else:  # a plant the lab did not ship: its state on rails, never a KeyError
        spec = plants.spec(plant)
        pose = generic(spec.state_low, spec.state_high)(client.scene)
        position, look_at = GENERIC_CAMERA
    client.camera.position = position
    client.camera.look_at = look_at
    return pose


class View:
    def __init__(self, key: str) -> None:
        self.key = key
        self.plant: str | None = None
        self.state: np.ndarray | None = None
        self.following: int | None = None
        self.player = Player()
        self.used = time.monotonic()
        self._clients: dict[int, tuple[Any, Pose | None]] = {}
        self._lock = threading.Lock()  # the clients and their poses (the player's thread poses too)

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def attach(self, client: Any) -> None:
        """A client of this view connected: its scene is the view's plant, held at the view's state."""
        with self._lock:
            pose = build_scene(client, self.plant) if self.plant is not None else None
            self._clients[client.client_id] = (client, pose)
            if pose is not None and self.state is not None:
                pose(self.state)

    def detach(self, client_id: int) -> None:
        with self._lock:
            self._clients.pop(client_id, None)

    def set_plant(self, plant: str) -> None:
        """Every client's scene becomes ``plant``'s (nothing happens when it is already)."""
        self.used = time.monotonic()
        if plant == self.plant:
            return
        with self._lock:
            self.plant, self.state = plant, None
            for client_id, (client, _) in list(self._clients.items()):
                self._clients[client_id] = (client, build_scene(client, plant))

    def pose(self, state: np.ndarray) -> None:
        """Every client of the view shows ``state`` (one update each)."""
        with self._lock:
            self.state = state
            for client, pose in self._clients.values():
                if pose is not None:
                    with client.atomic():
                        pose(state)

    def play(self, states: np.ndarray, ts: float, label: dict[str, Any]) -> None:
        self.following = None
        self.pose(states[0])
        # each client's pose is one atomic update already (``pose``): the player batches nothing more
        self.player.play(states, ts, self.pose, contextlib.nullcontext, label)

    def hold(self, state: np.ndarray, now_playing: dict[str, Any]) -> None:
        self.player.stop()
        self.following = None
        self.pose(state)
        self.player.now_playing = now_playing

    def follow(self, session_id: int, now_playing: dict[str, Any]) -> None:
        self.player.stop()
        self.following = session_id
        self.player.now_playing = now_playing
