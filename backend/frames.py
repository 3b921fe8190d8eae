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


def jpeg_base64(frame: np.ndarray) -> str:
    return base64.b64encode(jpeg_bytes(frame)).decode("ascii")
