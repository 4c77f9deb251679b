"""Static scene geometry and the distance queries behind collisions and clearances.

Pure numpy. Distances are *signed surface gaps* from a disc (an AGV) to a shape: positive is
free space between them, zero is touching, negative is overlap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agv_agent.mapping.prior import Bounds


@dataclass(frozen=True)
class Cylinder:
    center: tuple[float, float]
    radius: float
    height: float = 1.0

    def gap(self, x, y, r):
        """Surface gap from discs of radius r at (x, y) to this cylinder."""
        return np.hypot(np.asarray(x) - self.center[0], np.asarray(y) - self.center[1]) \
            - self.radius - r


@dataclass(frozen=True)
class Box:
    center: tuple[float, float]
    size: tuple[float, float]     # (length along the box's x axis, width)
    yaw: float = 0.0
    height: float = 1.0

    def local(self, x, y):
        """World points -> the box frame (centre at the origin, axes along its sides)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = np.asarray(x) - self.center[0], np.asarray(y) - self.center[1]
        return c * dx + s * dy, -s * dx + c * dy

    def gap(self, x, y, r):
        """Surface gap from discs of radius r to this rotated rectangle (exact box SDF)."""
        lx, ly = self.local(x, y)
        qx = np.abs(lx) - 0.5 * self.size[0]
        qy = np.abs(ly) - 0.5 * self.size[1]
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        inside = np.minimum(np.maximum(qx, qy), 0.0)
        return outside + inside - r

    def corners(self) -> np.ndarray:
        hl, hw = 0.5 * self.size[0], 0.5 * self.size[1]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)


Obstacle = Cylinder | Box


def obstacle_gap(obstacles, x, y, r):
    """Smallest surface gap from discs (x, y, r) to any obstacle; +inf when there are none."""
    gaps = [o.gap(x, y, r) for o in obstacles]
    if not gaps:
        return np.full(np.shape(x), np.inf)
    return np.minimum.reduce(gaps)


def rasterize(obstacles, bounds: Bounds, resolution: float, inflate: float = 0.0):
    """Occupancy grid (rows = y) of the obstacles, cell centres tested against each shape.

    Returns (occupied bool (H, W), origin (xmin, ymin)). `inflate` grows shapes by that margin.
    """
    w = int(math.ceil((bounds.xmax - bounds.xmin) / resolution))
    h = int(math.ceil((bounds.ymax - bounds.ymin) / resolution))
    xs = bounds.xmin + (np.arange(w) + 0.5) * resolution
    ys = bounds.ymin + (np.arange(h) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys)
    occ = np.zeros((h, w), dtype=bool)
    # half a cell of slack so thin shapes never fall between cell centres
    slack = inflate + 0.5 * resolution
    for o in obstacles:
        occ |= o.gap(gx, gy, 0.0) <= slack
    return occ, (bounds.xmin, bounds.ymin)
