"""The rig protocol, version 1 (docs/rig-protocol.md): key expressions and byte layouts.

All binary messages are little-endian. JSON is used for the low-rate queries (info, control).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

PROTOCOL_VERSION = 1
DEFAULT_PREFIX = "erlab/rigs"

# state: version u16, flags u16, outcome u8, k u64, rig time f64 [s], n u16, then n × f64
STATE_HEADER = struct.Struct("<HHBQdH")
# action: version u16, k u64 (the state it answers), m u16, then m × f64
ACTION_HEADER = struct.Struct("<HQH")
# camera: version u16, k u64, rig time f64, JPEG length u32, then the JPEG bytes
CAMERA_HEADER = struct.Struct("<HQdI")

FLAG_ACTION_CLIPPED = 1
FLAG_VELOCITY_LIMIT = 2
FLAG_SAFE = 4
FLAG_TRIAL_RUNNING = 8
FLAG_TRIAL_ENDED = 16
FLAG_BALL_VISIBLE = 32
FLAG_WATCHDOG = 64
FLAG_RIG_OVERRUN = 128  # the rig itself woke late for this sample (its process or machine stalled)

OUTCOMES = {0: None, 1: "caught", 2: "goal", 3: "wide"}
OUTCOME_CODES = {v: k for k, v in OUTCOMES.items()}


class ProtocolError(ValueError):
    """A message that does not follow the protocol: wrong version, length or size."""


def keys(rig_id: str, prefix: str = DEFAULT_PREFIX) -> dict[str, str]:
    if not rig_id or any(c in rig_id for c in "/*$?#") or not rig_id.isprintable():
        raise ValueError(f"rig id {rig_id!r}: letters, digits, '-' or '_' only")
    base = f"{prefix}/{rig_id}"
    return {name: f"{base}/{name}" for name in ("info", "state", "action", "control", "camera", "alive")}


@dataclass(frozen=True)
class StateMessage:
    k: int
    rig_time: float
    state: np.ndarray
    flags: int
    outcome: str | None


def encode_state(
    k: int, rig_time: float, state: np.ndarray, flags: int = 0, outcome: str | None = None
) -> bytes:
    values = np.ascontiguousarray(state, dtype="<f8")
    return (
        STATE_HEADER.pack(PROTOCOL_VERSION, flags, OUTCOME_CODES[outcome], k, rig_time, values.size)
        + values.tobytes()
    )


def decode_state(data: bytes, state_dim: int | None = None) -> StateMessage:
    if len(data) < STATE_HEADER.size:
        raise ProtocolError(
            f"state message of {len(data)} bytes is shorter than its {STATE_HEADER.size}-byte header"
        )
    version, flags, outcome, k, t, n = STATE_HEADER.unpack_from(data)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"state message has protocol version {version}, expected {PROTOCOL_VERSION}")
    if len(data) != STATE_HEADER.size + 8 * n:
        raise ProtocolError(
            f"state message says {n} values but carries {(len(data) - STATE_HEADER.size) / 8:g}"
        )
    if state_dim is not None and n != state_dim:
        raise ProtocolError(f"state of size {n}, expected {state_dim}")
    if outcome not in OUTCOMES:
        raise ProtocolError(f"unknown outcome code {outcome}")
    state = np.frombuffer(data, dtype="<f8", count=n, offset=STATE_HEADER.size).astype(np.float64)
    if not np.all(np.isfinite(state)):
        raise ProtocolError(f"state contains NaN or infinite values: {state.tolist()}")
    return StateMessage(k=k, rig_time=t, state=state, flags=flags, outcome=OUTCOMES[outcome])


def encode_action(k: int, action: np.ndarray) -> bytes:
    values = np.ascontiguousarray(action, dtype="<f8")
    return ACTION_HEADER.pack(PROTOCOL_VERSION, k, values.size) + values.tobytes()


def decode_action(data: bytes, action_dim: int) -> tuple[int, np.ndarray]:
    if len(data) < ACTION_HEADER.size:
        raise ProtocolError(f"action message of {len(data)} bytes is shorter than its header")
    version, k, m = ACTION_HEADER.unpack_from(data)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"action message has protocol version {version}, expected {PROTOCOL_VERSION}")
    if m != action_dim or len(data) != ACTION_HEADER.size + 8 * m:
        raise ProtocolError(f"action of size {m}, expected {action_dim}")
    return k, np.frombuffer(data, dtype="<f8", count=m, offset=ACTION_HEADER.size).astype(np.float64)


def encode_camera(k: int, rig_time: float, jpeg: bytes) -> bytes:
    return CAMERA_HEADER.pack(PROTOCOL_VERSION, k, rig_time, len(jpeg)) + jpeg


def decode_camera(data: bytes) -> tuple[int, float, bytes]:
    version, k, t, n = CAMERA_HEADER.unpack_from(data)
    if version != PROTOCOL_VERSION or len(data) != CAMERA_HEADER.size + n:
        raise ProtocolError("malformed camera message")
    return k, t, data[CAMERA_HEADER.size :]


def encode_json(obj: Any) -> bytes:
    return json.dumps(obj).encode()


def decode_json(data: bytes) -> Any:
    try:
        return json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not JSON: {exc}") from None
