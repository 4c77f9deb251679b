"""16-bit depth images on the wire: lossless PNG, millimetres, 0 = no return.

Both the world (encode) and the agents (decode) import this, so the format has one home.
"""
from __future__ import annotations

import cv2
import numpy as np

# PNG zlib level: 1 is ~3x faster than the default 3 and the images are tiny either way.
PNG_COMPRESSION = 1


def encode_depth(depth_mm: np.ndarray) -> bytes:
    """uint16 (H, W) depth in mm -> PNG bytes."""
    img = np.ascontiguousarray(depth_mm, dtype=np.uint16)
    if img.ndim != 2:
        raise ValueError(f"depth image must be 2D, got shape {img.shape}")
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:
        raise ValueError("cv2.imencode failed on a depth image")
    return buf.tobytes()


def decode_depth(data) -> np.ndarray | None:
    """PNG bytes -> uint16 (H, W), or None for anything that is not a 16-bit single-channel PNG.

    Never raises on bad input: the caller drops the frame and counts it.
    """
    try:
        if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) < 8:
            return None
        img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except Exception:  # noqa: BLE001 - cv2 raises cv2.error or others on garbage
        return None
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        return None
    return img
