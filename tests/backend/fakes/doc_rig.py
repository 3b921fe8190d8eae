"""A pendulum rig written from docs/rig-protocol.md alone (issue 27: the document, the check and the lab
must not disagree again): no import from the lab, the byte layouts packed from the document's tables, the
loop its pseudo-code, a physics of its own (θ = 0 upright, θ̈ = (m g l sin θ + K u / R − (b + K²/R) θ̇)/J).

    python -m tests.backend.fakes.doc_rig ID ENDPOINT CREDENTIALS_FILE
"""

from __future__ import annotations

import json
import math
import secrets
import signal
import struct
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

TS, WATCHDOG, U_MAX = 0.005, 10, 3.0
STATE_HEADER = struct.Struct("<HHBQdQH")  # version, flags, outcome, k, rig time, instance, n
ACTION_HEADER = struct.Struct("<HQHQH")  # version, k, flags, instance, m


class DocRig:
    def __init__(self, session: zenoh.Session, rig_id: str) -> None:
        self.instance = secrets.randbits(64) | 1
        base = f"erlab/rigs/{rig_id}"
        self.info = {"protocol": 3, "rig": rig_id, "instance": f"{self.instance:016x}", "plant": "pendulum",
                     "state_dim": 2, "action_dim": 1, "ts": TS, "watchdog": WATCHDOG, "can_teleport": False,
                     "latch": True, "spec": {"name": "pendulum"}}  # fmt: skip
        self.k, self.mode, self.latched = 1, "safe", False
        self.latest, self.clipped, self.last_action_tick, self.started_at = 0.0, False, 0, 0
        self.missed = self.malformed = 0
        self.theta, self.omega = math.pi, 0.0
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.state_pub = session.declare_publisher(f"{base}/state")
        self.subs = [
            session.declare_subscriber(f"{base}/action", self.on_action),
            session.declare_queryable(f"{base}/info", lambda q: q.reply(q.key_expr, json.dumps(self.info))),
            session.declare_queryable(f"{base}/control", self.on_control),
        ]
        self.token = session.liveliness().declare_token(f"{base}/alive")

    def on_action(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        try:
            version, k_a, _flags, instance, m = ACTION_HEADER.unpack_from(data)
            values = struct.unpack_from(f"<{m}d", data, ACTION_HEADER.size)
            if (
                version != 3
                or m != 1
                or len(data) != ACTION_HEADER.size + 8 * m
                or not math.isfinite(values[0])
            ):
                raise ValueError("malformed")
        except (struct.error, ValueError):
            with self.lock:
                self.malformed += 1  # keep the last valid action
            return
        with self.lock:
            if instance != self.instance or self.latched:
                return
            self.latest = max(-U_MAX, min(U_MAX, values[0]))
            self.clipped = self.latest != values[0]
            self.last_action_tick = self.k
            if self.started_at <= k_a < self.k:
                self.missed += 1

    def on_control(self, query: zenoh.Query) -> None:
        cmd: dict[str, Any] = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
        name, named = cmd.get("cmd"), cmd.get("instance")
        with self.lock:
            error = None
            if (
                named is not None
                and named != self.info["instance"]
                and name not in ("safe", "estop", "status")
            ):
                error = f"{name}: for another instance"
            elif name in ("start", "prepare") and self.latched:
                error = f"{name}: latched by an emergency stop"
            elif name == "start":
                self.mode, self.started_at, self.last_action_tick, self.latest = (
                    "running",
                    self.k,
                    self.k,
                    0.0,
                )
            elif name in ("safe", "stop", "estop"):
                self.mode, self.latest = "safe", 0.0
                self.latched = self.latched or name == "estop"
            elif name == "arm":
                self.latched = False
            elif name not in ("prepare", "status"):
                error = f"unknown command {name!r}"
            reply = {"ok": True, "k": self.k, "mode": self.mode, "state": [self.theta, self.omega],
                     "missed": self.missed, "malformed": self.malformed, "latched": self.latched}  # fmt: skip
        if error is not None:
            query.reply_err(json.dumps({"error": error}))
        else:
            query.reply(query.key_expr, json.dumps(reply))

    def tick(self, late: bool) -> None:
        with self.lock:
            flags = 256 if self.latched else 0
            if self.mode == "running" and self.k - self.last_action_tick > WATCHDOG:
                u, self.mode, flags = 0.0, "safe", flags | 4 | 64
            elif self.mode == "running":
                u, flags = self.latest, flags | 8 | (1 if self.clipped else 0)
            else:
                u, flags = 0.0, flags | 4
            m, g, l, b, K, R, J = 0.055, 9.81, 0.042, 3e-6, 0.0536, 9.5, 1.91e-4
            for _ in range(5):  # its own physics, Euler in 5 substeps
                acc = (m * g * l * math.sin(self.theta) + K * u / R - (b + K * K / R) * self.omega) / J
                self.theta += TS / 5 * self.omega
                self.omega = max(-15 * math.pi, min(15 * math.pi, self.omega + TS / 5 * acc))
            self.theta = (self.theta + math.pi) % (2 * math.pi) - math.pi
            self.k += 1
            header = STATE_HEADER.pack(
                3, flags | (128 if late else 0), 0, self.k, time.monotonic(), self.instance, 2
            )
            message = header + struct.pack("<2d", self.theta, self.omega) + struct.pack("<Hd", 1, u)
        self.state_pub.put(message)

    def run(self) -> None:
        next_tick = time.monotonic()
        late = False
        while not self.stop.is_set():
            self.tick(late)
            next_tick += TS
            self.stop.wait(max(0.0, next_tick - time.monotonic()))
            late = time.monotonic() - next_tick > 0.1 * TS
            if late:
                next_tick = time.monotonic()  # no catching up: the grid restarts from now


def main() -> None:
    rig_id, endpoint, credentials = sys.argv[1:4]
    user, password = Path(credentials).read_text().strip().split(":", 1)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
    session = zenoh.open(conf)
    rig = DocRig(session, rig_id)
    signal.signal(signal.SIGTERM, lambda *_: rig.stop.set())
    print("ready", flush=True)
    try:
        rig.run()
    finally:
        rig.token.undeclare()
        session.close()


if __name__ == "__main__":
    main()
