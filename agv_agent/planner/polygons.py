"""Static obstacles as polygons, for planners that take them (ORCA): from the floor plan's
obstacle tables, or from the occupied cells of an AGV's own 2D map. Pure geometry.

Every polygon is an (N, 2) array of world points, counter-clockwise (RVO2's convention: the
inside is solid); `bounds_polygon` is clockwise (the inside is free, the outside solid).
"""
from __future__ import annotations

import math

import cv2
import numpy as np


def signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def counter_clockwise(poly: np.ndarray) -> np.ndarray:
    return poly[::-1].copy() if signed_area(poly) < 0 else poly


def disc_polygon(x: float, y: float, r: float, sides: int) -> np.ndarray:
    """The regular polygon circumscribing a disc: it contains the disc (vertices at
    r / cos(pi / sides)), so keeping clear of it keeps clear of the disc."""
    a = 2.0 * math.pi * np.arange(sides) / sides
    rv = r / math.cos(math.pi / sides)
    return np.stack([x + rv * np.cos(a), y + rv * np.sin(a)], axis=1)


def box_polygon(center, size, yaw: float) -> np.ndarray:
    hl, hw = 0.5 * size[0], 0.5 * size[1]
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(center, dtype=float)


def bounds_polygon(bounds) -> np.ndarray:
    """The world's edge, clockwise: outside is solid."""
    x0, y0, x1, y1 = bounds
    return np.array([[x0, y0], [x0, y1], [x1, y1], [x1, y0]], dtype=float)


def table_polygons(tables, sides: int = 16) -> list[np.ndarray]:
    """The floor plan's obstacles (config tables: cylinder center/radius, box center/size/yaw)
    as counter-clockwise polygons."""
    out = []
    for t in tables:
        if t["type"] == "cylinder":
            out.append(disc_polygon(t["center"][0], t["center"][1], t["radius"], sides))
        elif t["type"] == "box":
            out.append(counter_clockwise(box_polygon(t["center"], t["size"],
                                                     t.get("yaw", 0.0))))
        else:
            raise ValueError(f"obstacle type {t['type']!r}: expected cylinder or box")
    return out


def occupancy_polygons(occupied: np.ndarray, origin, resolution: float,
                       tolerance: float | None = None) -> list[np.ndarray]:
    """The contours of the occupied cells (rows are y) as polygons through the centres of
    their boundary cells: outer boundaries counter-clockwise, the boundaries of free holes
    inside occupied regions (a room walled all round) clockwise. A contour runs half a cell
    inside the occupied cells' edge, which lies up to half a cell beyond the obstacle itself
    (the map marks a cell its surface enters), so it is the obstacle's surface within half a
    cell; the planner's safety margin covers that. (Grown by a cell instead, the contours of
    the 1 m arms of crossroad-single-lane left an AGV of radius 0.4 and its 5 cm margin no
    room, and it never left its start.) A lone cell or a one-cell line becomes a point or a
    segment: it is kept as the rectangle its cells cover. Simplified to within `tolerance` [m]
    (default a quarter cell)."""
    occ = np.ascontiguousarray(occupied, dtype=np.uint8)
    if not occ.any():
        return []
    contours, hierarchy = cv2.findContours(occ, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    eps = (0.25 * resolution if tolerance is None else tolerance) / resolution
    out = []
    for c, (_, _, _, parent) in zip(contours, hierarchy[0], strict=True):
        pts = cv2.approxPolyDP(c, eps, True).reshape(-1, 2).astype(float)
        if len(pts) < 3 or abs(signed_area(pts)) < 0.5:
            (cx, cy), (w, h), angle = cv2.minAreaRect(c)     # grown by a cell: its cells' extent
            pts = cv2.boxPoints(((cx, cy), (w + 1.0, h + 1.0), angle)).astype(float)
        pts = counter_clockwise(np.stack([origin[0] + (pts[:, 0] + 0.5) * resolution,
                                          origin[1] + (pts[:, 1] + 0.5) * resolution], axis=1))
        out.append(pts if parent < 0 else pts[::-1].copy())
    return out
