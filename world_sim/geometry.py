"""The world's queries on the static scene: the nearest obstacle gap and the occupancy grid.

Pure numpy. The shapes themselves (`Bounds`, `Cylinder`, `Box`) are agv_agent.obstacles: the
agent rebuilds its prior map from the same model.
"""
from __future__ import annotations

import math

import numpy as np

from agv_agent.obstacles import Bounds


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
