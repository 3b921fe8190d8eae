"""What one running service holds: settings, the Zenoh peer, the database, the worker pool and the hub."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

from backend.config import Settings
from backend.rigs.directory import RigDirectory
from backend.services.compute import ComputePool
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
    compute: ComputePool | None = None
    """The processes heavy reads compute in (policy maps, rollouts)."""
    heavy: threading.BoundedSemaphore = field(default_factory=lambda: threading.BoundedSemaphore(4))
    """Slots for heavy reads (policy maps, rollouts, sample pages, exports): one more is 503, so that they
    never take every thread (and the interpreter) from health and control routes."""
