"""All lab settings in one place, each overridable by an ``ERLAB_*`` environment variable."""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def _physical_memory() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError):
        return 8 << 30


class Settings(BaseSettings):
    """Settings of one lab process. Environment variables win over defaults; CLI flags win over both."""

    model_config = SettingsConfigDict(env_prefix="ERLAB_", extra="ignore")

    data_dir: Path = Field(default=Path("./var"), description="Directory for the database and artifacts.")
    db: Path | None = Field(
        default=None, description="SQLite database file; defaults to <data_dir>/erlab.db."
    )
    host: str = Field(default="127.0.0.1", description="Interface the HTTP server binds.")
    port: int = Field(default=8000, ge=0, le=65535, description="HTTP port (0 picks a free one).")
    token: str | None = Field(default=None, description="API token; generated at start when unset.")
    zenoh_connect: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="Zenoh endpoints to connect to."
    )
    zenoh_listen: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:7447"],
        description="Zenoh endpoints to listen on (loopback by default).",
    )
    zenoh_mode: str = Field(
        default="router",
        pattern="^(router|peer|client)$",
        description="Mode of the lab's Zenoh session: a router by default, so rigs and workers that connect to it reach each other.",
    )
    zenoh_multicast: bool = Field(
        default=False, description="Zenoh multicast scouting (off: only configured links)."
    )
    zenoh_user: str | None = Field(
        default=None,
        description="User name for a Zenoh router that authenticates (deploy/zenoh-router.json5); also the workers'.",
    )
    zenoh_password: SecretStr | None = Field(default=None, description="Its password.")
    zenoh_auth: bool = Field(
        default=True,
        description="The lab's own router (when it listens) admits only logged-in users: the lab's and each "
        "admitted rig's credentials, generated under <data_dir>/zenoh (`erlab rig add --id ID`), with access control "
        "letting only the lab command a rig and only a rig publish its own state. Off: anyone who reaches the "
        "endpoint can command and pose as any rig (a closed bench network only).",
    )
    zenoh_config: Path | None = Field(
        default=None,
        description="A Zenoh configuration file (JSON5) the lab's session starts from, its own settings laid "
        "over it: TLS certificates for rigs on other hosts (docs/rig-protocol.md, Connecting).",
    )
    zenoh_enabled: bool = Field(default=True, description="Open the in-process Zenoh peer at start.")
    viewer_port: int = Field(
        default=8081, ge=0, le=65535, description="Port of the viser 3D view (the next free one if taken)."
    )
    viewer_url: str | None = Field(
        default=None,
        description="The 3D view's address as browsers reach it (default /api/viewer/ui/, served through the "
        "lab behind its token; the request's Host header is never used, a client could set it to anything).",
    )
    rig_prefix: str = Field(default="erlab/rigs", description="Key-expression prefix of the rigs.")
    rig_timeout: float = Field(
        default=1.0, gt=0, le=60, description="Seconds without a rig state before the rig counts as offline."
    )
    rig_priority: int = Field(
        default=50,
        ge=0,
        le=99,
        description="SCHED_FIFO priority of a worker's control loop during a rig trial (0: normal scheduling).",
    )
    rig_missed_limit: float = Field(
        default=0.05,
        ge=0,
        le=1,
        description="Fraction of a rig trial's samples whose deadline may be missed before the session pauses "
        "(this host's own vCPU stalls cause 1-5 misses per 12 000).",
    )
    log_level: str = Field(
        default="info",
        pattern="^(debug|info|warning|error|critical)$",
        description="Level of the lab's log lines (lifecycle events, access lines).",
    )
    workers: int | None = Field(
        default=None, ge=1, le=256, description="Learner worker processes (default: CPU count)."
    )
    executor: Literal["local", "ray"] = Field(
        default="local",
        description="Where simulated sessions run: 'local' worker processes, or a 'ray' cluster (rig sessions "
        "always run on the lab's local workers).",
    )
    ray_address: str = Field(
        default="",
        description="With executor 'ray': the cluster to join, by its Ray Client address ('ray://host:10001'); "
        "empty starts a local Ray instance on loopback. A driver address ('auto', 'host:6379') is refused: "
        "Ray ends a driver process when the node it attaches to goes, so the lab would die with the head.",
    )
    ray_outbox_bytes: int = Field(
        default=2 * 2**20,
        ge=64 * 1024,
        le=1 << 30,
        description="With executor 'ray': bytes of steps a session's outbox on its node holds before the session "
        "waits for the lab to commit them (backpressure: the node's memory stays bounded; nothing is dropped).",
    )
    http_header_timeout: float = Field(
        default=10.0,
        gt=0,
        le=300,
        description="Seconds a client has to send a request's line and headers (from its connection, or the "
        "end of its previous request); then 408 and the connection closed.",
    )
    http_body_timeout: float = Field(
        default=30.0, gt=0, le=3600, description="Seconds a client has to send a request's body; then 408."
    )
    http_max_header_bytes: int = Field(
        default=32 * 1024, ge=1024, le=1 << 20, description="Request line and headers, bytes; more is 431."
    )
    http_max_headers: int = Field(default=100, ge=10, le=10_000, description="Request headers; more is 431.")
    http_max_connections_per_client: int = Field(
        default=128,
        ge=1,
        le=100_000,
        description="Connections open at once from one client address; more are answered 503 and closed.",
    )
    session_memory_budget: int = Field(
        default_factory=lambda: _physical_memory() // 2,
        ge=1 << 20,
        description="Bytes of memory one session's worker may need (its samples, replay stages, θ), estimated "
        "at creation; a larger session is refused with 422 (default: half the host's memory).",
    )
    heavy_reads: int = Field(
        default=4,
        ge=1,
        le=256,
        description="Heavy reads (policy maps, rollouts, sample pages, exports) answered at once; one more is "
        "503 with Retry-After, so health and control routes stay fast beside them.",
    )
    max_queued_sessions: int = Field(
        default=10_000,
        ge=1,
        le=10**7,
        description="Sessions the lab's queue holds at most: an experiment or sweep that would queue more is "
        "refused with 422 at creation, a start or resume beyond it is 503 with Retry-After.",
    )
    max_sweep_sessions: int = Field(
        default=2000,
        ge=1,
        le=10**6,
        description="Sessions one sweep may create (points × runs); a larger one is refused with 422.",
    )
    compute_processes: int = Field(
        default_factory=lambda: min(4, os.cpu_count() or 1),
        ge=1,
        le=64,
        description="Processes that compute policy maps and rollouts, away from the API's interpreter (default: "
        "the cores, at most 4).",
    )
    frontend_dist: Path = Field(
        default=Path(__file__).resolve().parent.parent / "frontend" / "dist",
        description="Built dashboard served at '/'.",
    )

    @field_validator("ray_address")
    @classmethod
    def _ray_client_only(cls, value: str) -> str:
        value = value.strip()
        if value and not value.startswith("ray://"):
            raise ValueError(
                f"{value!r} would join the Ray cluster as a driver attached to one of its nodes, and Ray ends "
                "a driver when that node's raylet goes (a head loss ends the lab at once, its sessions left "
                "'running'); give the cluster's Ray Client address instead, ray://<head>:10001 "
                "(the head runs it by default: `ray start --head` listens on 10001)"
            )
        return value

    @field_validator("zenoh_connect", "zenoh_listen", mode="before")
    @classmethod
    def _split_endpoints(cls, value: object) -> object:
        # Environment variables arrive as one string; accept "a,b" as well as a JSON list.
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [part.strip() for part in text.split(",") if part.strip()]
        return value

    @property
    def db_path(self) -> Path:
        return self.db if self.db is not None else self.data_dir / "erlab.db"


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
