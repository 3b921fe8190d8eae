"""Camera frames as JPEG, for the wire (rig protocol) and the browser (base64 in the stream)."""

from __future__ import annotations

import base64
import io

import numpy as np


def jpeg_bytes(frame: np.ndarray, quality: int = 80) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def jpeg_base64(frame: np.ndarray | bytes) -> str:
    """A frame as base64 JPEG text: a rendered frame is encoded, a rig's JPEG is passed on as it came."""
    jpeg = frame if isinstance(frame, bytes) else jpeg_bytes(frame)
    return base64.b64encode(jpeg).decode("ascii")
