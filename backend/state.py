"""What one running service holds: settings, the Zenoh peer, the database, the worker pool and the hub."""

from __future__ import annotations

from dataclasses import dataclass

from backend.config import Settings
from backend.rigs.directory import RigDirectory
from backend.services.estop import StopKeeper
from backend.services.hub import EventHub
from backend.services.viewer import PlantViewer
from backend.services.workers import WorkerPool
from backend.zenoh_peer import ZenohPeer
from storage import Repository


@dataclass
class LabState:
    settings: Settings
    zenoh: ZenohPeer
    repo: Repository
    hub: EventHub
    pool: WorkerPool
    token: str
    viewer: PlantViewer
    rigs: RigDirectory | None
    stops: StopKeeper | None = None
    """Every rig's latest emergency stop, kept until the rig's states confirm it (None without Zenoh)."""
