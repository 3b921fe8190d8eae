"""Which rigs are online: the liveliness tokens under ``<prefix>/*/alive``, kept up to date by Zenoh."""

from __future__ import annotations

import threading
from typing import Any

import zenoh

from backend.rigs import protocol as p


class RigDirectory:
    def __init__(self, session: zenoh.Session, prefix: str = p.DEFAULT_PREFIX) -> None:
        self._session = session
        self._prefix = prefix
        self._online: set[str] = set()
        self._lock = threading.Lock()
        self._sub = session.liveliness().declare_subscriber(f"{prefix}/*/alive", self._on_token, history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:
        parts = str(sample.key_expr).split("/")
        rig_id = parts[-2] if len(parts) >= 2 else ""
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._online.add(rig_id)
            else:
                self._online.discard(rig_id)

    def online(self) -> list[str]:
        with self._lock:
            return sorted(self._online)

    def is_online(self, rig_id: str) -> bool:
        with self._lock:
            return rig_id in self._online

    def info(self, rig_id: str, timeout: float = 1.0) -> dict[str, Any] | None:
        """The rig's ``info`` reply, or None when it does not answer."""
        for reply in self._session.get(p.keys(rig_id, self._prefix)["info"], timeout=timeout):
            if reply.ok is not None:
                try:
                    answer = p.decode_json(reply.ok.payload.to_bytes())
                except p.ProtocolError:
                    return None
                return answer if isinstance(answer, dict) else None
        return None

    def command(self, rig_id: str, cmd: str, timeout: float = 1.0) -> bool:
        """Send a control command (e.g. ``safe``) straight to a rig; True when it acknowledged."""
        for reply in self._session.get(
            p.keys(rig_id, self._prefix)["control"], payload=p.encode_json({"cmd": cmd}), timeout=timeout
        ):
            return reply.ok is not None
        return False
