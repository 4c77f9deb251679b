"""The 2D map on the wire (`map` messages): occupancy cells as a lossless 8-bit PNG.

Cell values are nav_msgs/OccupancyGrid's, stored as uint8: 0 free, 100 occupied, 255 unknown
(-1 as int8). Row 0 is the row at the origin's y, column 0 at its x (rows = y, as in
DistanceField). The agent (encode) and the tools (decode) import this, so the format has one home.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

FREE, OCCUPIED, UNKNOWN = 0, 100, 255
# zlib level 1 and no PNG row filters: the filter search is most of the encoding time of a
# three-valued image and barely shrinks it (a 809 x 420 warehouse map: ~8x the time for ~1 %)
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1] + (
    [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE] if hasattr(cv2, "IMWRITE_PNG_FILTER")
    else [])
_LUT = np.array([UNKNOWN, UNKNOWN, FREE, OCCUPIED], np.uint8)    # by 2 * known + occupied


@dataclass(frozen=True)
class GridMap:
    """A decoded `map` message: cells (height, width) uint8, origin of cell (0, 0)'s corner."""

    cells: np.ndarray
    origin: tuple[float, float]
    resolution: float
    t: float = 0.0
    tick: int = 0
    agent: str = ""


def cells_of(occupied: np.ndarray, known: np.ndarray | None = None) -> np.ndarray:
    """Occupancy (and observed area; None = all of it) -> uint8 cells. Unknown wins over
    occupied: a cell marked occupied only because it was never seen is unknown."""
    occ = np.asarray(occupied, bool).view(np.uint8)
    if known is None:
        return _LUT[2 + occ]
    return _LUT[2 * np.asarray(known, bool).view(np.uint8) + occ]


def encode_cells(cells: np.ndarray) -> bytes:
    img = np.ascontiguousarray(cells, dtype=np.uint8)
    if img.ndim != 2:
        raise ValueError(f"map cells must be 2D, got shape {img.shape}")
    ok, buf = cv2.imencode(".png", img, PNG_PARAMS)
    if not ok:
        raise ValueError("cv2.imencode failed on a map")
    return buf.tobytes()


def decode_map(msg: dict) -> GridMap | None:
    """A validated `map` message -> GridMap, or None when its cells are not an 8-bit PNG of
    the declared width x height holding only the three cell values. Never raises."""
    try:
        data = msg["cells"]
        img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except Exception:  # noqa: BLE001 - cv2 raises cv2.error or others on garbage
        return None
    if img is None or img.dtype != np.uint8 or img.shape != (msg["height"], msg["width"]):
        return None
    if not np.isin(img, (FREE, OCCUPIED, UNKNOWN)).all():
        return None
    return GridMap(img, (float(msg["origin"][0]), float(msg["origin"][1])),
                   float(msg["resolution"]), float(msg["t"]), int(msg["tick"]), msg["id"])
