"""The lab's Zenoh session: an in-process peer by default, or a client of configured endpoints."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from backend.rigs.realtime import process_threads

log = logging.getLogger(__name__)


@dataclass
class ZenohPeer:
    """Owns one Zenoh session for the lifetime of the service."""

    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    multicast: bool = False
    mode: str = "peer"
    user: str | None = None
    password: str | None = field(default=None, repr=False)
    """Credentials for a router that authenticates by user name and password (deploy/zenoh-router.json5)."""
    dictionary: Path | None = None
    """A router's users (``user:password`` lines): every link must log in as one of them (backend/zenoh_auth.py)."""
    access_control: dict[str, Any] | None = None
    """A router's access-control rules (Zenoh's ``access_control`` section)."""
    reconnect_ms: int | None = None
    """How often a lost link to the configured endpoints is tried again (Zenoh's default backs off from 1 s
    to 4 s). A rig sets it short, so that an emergency stop re-sent across a healed partition reaches it
    within a few tens of milliseconds (docs/rig-protocol.md)."""
    session: zenoh.Session | None = None
    error: str | None = None
    threads: list[int] = field(default_factory=list)
    """The threads the session started (its runtime: routing and delivery), for real-time scheduling."""

    config_file: Path | None = None
    """A Zenoh configuration (JSON5) to start from (TLS certificates); the fields above are laid over it."""

    def open(self) -> None:
        try:
            conf = zenoh.Config.from_file(str(self.config_file)) if self.config_file else zenoh.Config()
        except Exception as exc:  # zenoh's ZError: a file it cannot read or parse
            self.error = f"could not read the Zenoh configuration {self.config_file}: {exc}"
            log.warning(self.error)
            return
        conf.insert_json5("mode", json.dumps(self.mode))
        if self.connect:
            conf.insert_json5("connect/endpoints", json.dumps(self.connect))
            if self.reconnect_ms is not None:
                retry = {
                    "period_init_ms": self.reconnect_ms,
                    "period_max_ms": self.reconnect_ms,
                    "period_increase_factor": 1,
                }
                conf.insert_json5("connect/retry", json.dumps(retry))
        if self.listen:
            conf.insert_json5("listen/endpoints", json.dumps(self.listen))
        if self.user:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(self.user))
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(self.password or ""))
        if self.dictionary is not None:
            conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(self.dictionary)))
        if self.access_control is not None:
            conf.insert_json5("access_control", json.dumps(self.access_control))
        if not self.multicast:
            # Only the configured links: nothing is sent to multicast groups.
            conf.insert_json5("scouting/multicast/enabled", "false")
        before = set(process_threads())
        try:
            self.session = zenoh.open(conf)
            self.threads = sorted(set(process_threads()) - before)
        except Exception as exc:  # zenoh raises its own ZError; the service must still start
            self.error = f"could not open Zenoh peer: {exc}"
            log.warning(self.error)

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None

    def status(self) -> dict[str, object]:
        if self.session is None:
            return {"state": "closed" if self.error is None else "error", "error": self.error}
        return {
            "state": "open",
            "zid": str(self.session.info.zid()),
            "connect": self.connect,
            "listen": self.listen,
            "authenticated": self.dictionary is not None or self.user is not None,
        }
