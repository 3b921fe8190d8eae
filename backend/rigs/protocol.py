"""The rig protocol, version 3 (docs/rig-protocol.md): key expressions and byte layouts.

All binary messages are little-endian. JSON is used for the low-rate queries (info, control). Version 3 adds
the rig's instance (a random u64 drawn at each rig start) to every state and action: the lab binds a session
to one instance, and a rig acts only on actions for its own. Versions 1 and 2 are still read and written, for
rigs that speak them (version 1's applied actions are unverified; version 1 and 2 twins are told apart by
their sample counters only).
"""

from __future__ import annotations

import json
import re
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

PROTOCOL_VERSION = 3
SUPPORTED_VERSIONS = (1, 2, 3)
ANY_INSTANCE_COMMANDS = frozenset({"safe", "estop", "status"})
"""Commands every instance on an id obeys whatever instance they name (version 3): making a rig safe is never
refused, a twin included. The others (prepare, start, stop, arm) name the lab's bound instance and any other
refuses them."""
INSTANCE = re.compile(r"[0-9a-f]{16}")
"""A rig instance in info and commands: the u64 of its states and actions as 16 lowercase hex digits."""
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
# v3: the rig's instance, u64, just before the value count of the state and the action headers
INSTANCE_FIELD = struct.Struct("<Q")
ACTION_HEADER_V3 = struct.Struct("<HQHQH")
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
    instance: int | None = None
    """The rig instance that sent it (version 3); None from older rigs."""


def instance_hex(instance: int) -> str:
    return f"{instance:016x}"


def parse_instance(text: object) -> int | None:
    """The u64 of an instance written as 16 lowercase hex digits; None if it is not one."""
    return int(text, 16) if isinstance(text, str) and INSTANCE.fullmatch(text) else None


def encode_state(
    k: int,
    rig_time: float,
    state: np.ndarray,
    flags: int = 0,
    outcome: str | None = None,
    applied: np.ndarray | None = None,
    *,
    version: int = PROTOCOL_VERSION,
    instance: int = 0,
) -> bytes:
    values = np.ascontiguousarray(state, dtype="<f8")
    head = STATE_HEADER.pack(version, flags, OUTCOME_CODES[outcome], k, rig_time, values.size)
    if version == 1:
        return head + values.tobytes()
    if version >= 3:
        head = head[: -COUNT.size] + INSTANCE_FIELD.pack(instance) + head[-COUNT.size :]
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
    instance, start = None, STATE_HEADER.size
    if version >= 3:
        if len(data) < STATE_HEADER.size + INSTANCE_FIELD.size:
            raise ProtocolError(f"version 3 state message of {len(data)} bytes is shorter than its header")
        (instance,) = INSTANCE_FIELD.unpack_from(data, STATE_HEADER.size - COUNT.size)
        (n,) = COUNT.unpack_from(data, STATE_HEADER.size - COUNT.size + INSTANCE_FIELD.size)
        start = STATE_HEADER.size + INSTANCE_FIELD.size
    end = start + 8 * n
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
            raise ProtocolError(
                f"version {version} state message of {len(data)} bytes has no applied-action count"
            )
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
    state = _finite("state", np.frombuffer(data, dtype="<f8", count=n, offset=start).astype(np.float64))
    return StateMessage(
        k=k,
        rig_time=t,
        state=state,
        flags=flags,
        outcome=OUTCOMES[outcome],
        applied=applied,
        version=version,
        instance=instance,
    )


def encode_action(
    k: int, action: np.ndarray, flags: int = 0, *, version: int = PROTOCOL_VERSION, instance: int = 0
) -> bytes:
    values = np.ascontiguousarray(action, dtype="<f8")
    if version == 1:
        return ACTION_HEADER_V1.pack(1, k, values.size) + values.tobytes()
    head = ACTION_HEADER.pack(version, k, flags, values.size)
    if version >= 3:
        head = head[: -COUNT.size] + INSTANCE_FIELD.pack(instance) + head[-COUNT.size :]
    return head + values.tobytes()


def decode_action(data: bytes, action_dim: int) -> tuple[int, np.ndarray, int]:
    """(k, action, flags) of an action message of any version; flags are 0 for version 1. (A version 3
    action's instance: ``action_instance``.)"""
    if len(data) < 2:
        raise ProtocolError(f"action message of {len(data)} bytes is shorter than its header")
    (version,) = COUNT.unpack_from(data)
    if version == 1:
        header, flags = ACTION_HEADER_V1, 0
        if len(data) < header.size:
            raise ProtocolError(f"action message of {len(data)} bytes is shorter than its header")
        _, k, m = header.unpack_from(data)
    elif version in (2, 3):
        header = ACTION_HEADER
        if len(data) < header.size + (INSTANCE_FIELD.size if version == 3 else 0):
            raise ProtocolError(f"action message of {len(data)} bytes is shorter than its header")
        _, k, flags, m = header.unpack_from(data)
        if version == 3:
            (m,) = COUNT.unpack_from(data, header.size - COUNT.size + INSTANCE_FIELD.size)
            header = ACTION_HEADER_V3
    else:
        raise ProtocolError(
            f"action message has protocol version {version}, expected one of {SUPPORTED_VERSIONS}"
        )
    if m != action_dim or len(data) != header.size + 8 * m:
        raise ProtocolError(f"action of size {m}, expected {action_dim}")
    u = np.frombuffer(data, dtype="<f8", count=m, offset=header.size).astype(np.float64)
    return k, _finite("action", u), flags


def state_instance(data: bytes) -> int | None:
    """The instance a version 3 state comes from, read from its header alone (None for older versions or a
    message too short to say)."""
    at = STATE_HEADER.size - COUNT.size
    if len(data) >= at + INSTANCE_FIELD.size and COUNT.unpack_from(data)[0] == 3:
        return int(INSTANCE_FIELD.unpack_from(data, at)[0])
    return None


def action_instance(data: bytes) -> int | None:
    """The instance a version 3 action is for (None for older versions or a message too short to say)."""
    if len(data) >= ACTION_HEADER_V3.size and COUNT.unpack_from(data)[0] == 3:
        return int(ACTION_HEADER_V3.unpack_from(data)[3])
    return None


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
