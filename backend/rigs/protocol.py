"""The rig protocol, version 2 (docs/rig-protocol.md): key expressions and byte layouts.

All binary messages are little-endian. JSON is used for the low-rate queries (info, control). Version 1
messages are still read and written, for rigs that speak it (their applied actions are unverified).
"""

from __future__ import annotations

import json
import re
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

PROTOCOL_VERSION = 2
SUPPORTED_VERSIONS = (1, 2)
DEFAULT_PREFIX = "erlab/rigs"
RIG_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")
"""What a rig id may be: ASCII letters, digits, '-' and '_', 1 to 64 of them."""

# state: version u16, flags u16, outcome u8, k u64, rig time f64 [s], n u16, then n × f64;
# version 2 then adds m u16 and m × f64: the action the rig applied over the period that ended at k
STATE_HEADER = struct.Struct("<HHBQdH")
COUNT = struct.Struct("<H")
# action v1: version u16, k u64 (the state it answers), m u16, then m × f64
ACTION_HEADER_V1 = struct.Struct("<HQH")
# action v2: version u16, k u64, flags u16, m u16, then m × f64
ACTION_HEADER = struct.Struct("<HQHH")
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
FLAG_LATCHED = 256  # v2: an emergency stop latched the rig safe; only `arm` releases it

ACTION_DRIVE = 1  # v2 action flag: the lab is driving the rig to a start state (not part of a trial)
ACTION_EVALUATION = 2  # v2 action flag: a greedy evaluation rollout (not a learning trial)

OUTCOMES = {0: None, 1: "caught", 2: "goal", 3: "wide"}
OUTCOME_CODES = {v: k for k, v in OUTCOMES.items()}


MAX_STATE_BYTES = 4096
"""The largest state message the lab reads (a pendulum's is 49 bytes); a larger one is dropped unread."""
MAX_FRAME_BYTES = 512 * 1024
"""The largest camera frame the lab forwards (a 160 × 120 JPEG is a few kB)."""
JPEG_START, JPEG_END = b"\xff\xd8\xff", b"\xff\xd9"


def looks_like_jpeg(data: bytes) -> bool:
    """A JPEG starts with its SOI marker and ends with its EOI marker: anything else is not forwarded to a
    browser as one."""
    return len(data) >= 4 and data.startswith(JPEG_START) and data.rstrip(b"\x00").endswith(JPEG_END)


class ProtocolError(ValueError):
    """A message that does not follow the protocol: wrong version, length or size."""


def valid_id(rig_id: str) -> bool:
    return RIG_ID.fullmatch(rig_id) is not None


def keys(rig_id: str, prefix: str = DEFAULT_PREFIX) -> dict[str, str]:
    if not valid_id(rig_id):
        raise ValueError(f"rig id {rig_id!r}: 1-64 ASCII letters, digits, '-' or '_'")
    base = f"{prefix}/{rig_id}"
    return {name: f"{base}/{name}" for name in ("info", "state", "action", "control", "camera", "alive")}


@dataclass(frozen=True)
class StateMessage:
    k: int
    rig_time: float
    state: np.ndarray
    flags: int
    outcome: str | None
    applied: np.ndarray | None = None
    """What the rig applied over [k−1, k) (version 2); None from a version 1 rig."""
    version: int = PROTOCOL_VERSION


def encode_state(
    k: int,
    rig_time: float,
    state: np.ndarray,
    flags: int = 0,
    outcome: str | None = None,
    applied: np.ndarray | None = None,
    *,
    version: int = PROTOCOL_VERSION,
) -> bytes:
    values = np.ascontiguousarray(state, dtype="<f8")
    head = STATE_HEADER.pack(version, flags, OUTCOME_CODES[outcome], k, rig_time, values.size)
    if version == 1:
        return head + values.tobytes()
    u = np.ascontiguousarray(np.zeros(0) if applied is None else applied, dtype="<f8")
    return head + values.tobytes() + COUNT.pack(u.size) + u.tobytes()


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise ProtocolError(f"{name} contains NaN or infinite values: {values.tolist()}")
    return values


def decode_state(data: bytes, state_dim: int | None = None, action_dim: int | None = None) -> StateMessage:
    if len(data) > MAX_STATE_BYTES:
        raise ProtocolError(f"state message of {len(data)} bytes, more than {MAX_STATE_BYTES}")
    if len(data) < STATE_HEADER.size:
        raise ProtocolError(
            f"state message of {len(data)} bytes is shorter than its {STATE_HEADER.size}-byte header"
        )
    version, flags, outcome, k, t, n = STATE_HEADER.unpack_from(data)
    if version not in SUPPORTED_VERSIONS:
        raise ProtocolError(
            f"state message has protocol version {version}, expected one of {SUPPORTED_VERSIONS}"
        )
    end = STATE_HEADER.size + 8 * n
    if state_dim is not None and n != state_dim:
        raise ProtocolError(f"state of size {n}, expected {state_dim}")
    if outcome not in OUTCOMES:
        raise ProtocolError(f"unknown outcome code {outcome}")
    applied = None
    if version == 1:
        if len(data) != end:
            raise ProtocolError(
                f"state message says {n} values but carries {(len(data) - STATE_HEADER.size) / 8:g}"
            )
    else:
        if len(data) < end + COUNT.size:
            raise ProtocolError(f"version 2 state message of {len(data)} bytes has no applied-action count")
        (m,) = COUNT.unpack_from(data, end)
        if len(data) != end + COUNT.size + 8 * m:
            raise ProtocolError(
                f"state message says {n} state and {m} action values but is {len(data)} bytes"
            )
        if action_dim is not None and m != action_dim:
            raise ProtocolError(f"applied action of size {m}, expected {action_dim}")
        applied = _finite(
            "applied action",
            np.frombuffer(data, dtype="<f8", count=m, offset=end + COUNT.size).astype(np.float64),
        )
    state = _finite(
        "state", np.frombuffer(data, dtype="<f8", count=n, offset=STATE_HEADER.size).astype(np.float64)
    )
    return StateMessage(
        k=k, rig_time=t, state=state, flags=flags, outcome=OUTCOMES[outcome], applied=applied, version=version
    )


def encode_action(k: int, action: np.ndarray, flags: int = 0, *, version: int = PROTOCOL_VERSION) -> bytes:
    values = np.ascontiguousarray(action, dtype="<f8")
    if version == 1:
        return ACTION_HEADER_V1.pack(1, k, values.size) + values.tobytes()
    return ACTION_HEADER.pack(version, k, flags, values.size) + values.tobytes()


def decode_action(data: bytes, action_dim: int) -> tuple[int, np.ndarray, int]:
    """(k, action, flags) of an action message of either version; flags are 0 for version 1."""
    if len(data) < 2:
        raise ProtocolError(f"action message of {len(data)} bytes is shorter than its header")
    (version,) = COUNT.unpack_from(data)
    if version == 1:
        header, flags = ACTION_HEADER_V1, 0
        if len(data) < header.size:
            raise ProtocolError(f"action message of {len(data)} bytes is shorter than its header")
        _, k, m = header.unpack_from(data)
    elif version == 2:
        header = ACTION_HEADER
        if len(data) < header.size:
            raise ProtocolError(f"action message of {len(data)} bytes is shorter than its header")
        _, k, flags, m = header.unpack_from(data)
    else:
        raise ProtocolError(
            f"action message has protocol version {version}, expected one of {SUPPORTED_VERSIONS}"
        )
    if m != action_dim or len(data) != header.size + 8 * m:
        raise ProtocolError(f"action of size {m}, expected {action_dim}")
    u = np.frombuffer(data, dtype="<f8", count=m, offset=header.size).astype(np.float64)
    return k, _finite("action", u), flags


def encode_camera(k: int, rig_time: float, jpeg: bytes, *, version: int = PROTOCOL_VERSION) -> bytes:
    return CAMERA_HEADER.pack(version, k, rig_time, len(jpeg)) + jpeg


def decode_camera(data: bytes) -> tuple[int, float, bytes]:
    if len(data) < CAMERA_HEADER.size:
        raise ProtocolError("camera message shorter than its header")
    if len(data) > CAMERA_HEADER.size + MAX_FRAME_BYTES:
        raise ProtocolError(f"camera frame of {len(data)} bytes, more than {MAX_FRAME_BYTES}")
    version, k, t, n = CAMERA_HEADER.unpack_from(data)
    if version not in SUPPORTED_VERSIONS or len(data) != CAMERA_HEADER.size + n:
        raise ProtocolError("malformed camera message")
    jpeg = data[CAMERA_HEADER.size :]
    if not looks_like_jpeg(jpeg):
        raise ProtocolError("camera frame is not a JPEG")
    return k, t, jpeg


def encode_json(obj: Any) -> bytes:
    return json.dumps(obj).encode()


def decode_json(data: bytes) -> Any:
    try:
        return json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not JSON: {exc}") from None
