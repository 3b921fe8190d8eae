"""What one running service holds: settings, the Zenoh peer and, later, the database and worker pool."""

from __future__ import annotations

from dataclasses import dataclass

from backend.config import Settings
from backend.zenoh_peer import ZenohPeer


@dataclass
class LabState:
    settings: Settings
    zenoh: ZenohPeer
