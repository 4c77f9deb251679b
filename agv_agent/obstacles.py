"""The floor's static shapes: its edges, cylinders and boxes, and their tables in a config.

One model for both sides of the wire: the scenario loader builds these shapes, the world sends
them to each agent as tables (`obstacle_table`), and the agent rebuilds them
(`obstacle_from_table`) for its prior map. Distances are *signed surface gaps* from a disc
(an AGV) to a shape: positive is free space between them, zero is touching, negative is
overlap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bounds:
    """The floor's edges; outside them is solid."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float

    def gap(self, x, y, r):
        """Surface gap from discs (x, y, r) to the walls."""
        x, y = np.asarray(x), np.asarray(y)
        return np.minimum.reduce([x - self.xmin, self.xmax - x, y - self.ymin, self.ymax - y]) - r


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


def obstacle_table(o: Obstacle) -> dict:
    """An obstacle as the config and the `start` event carry it."""
    if isinstance(o, Cylinder):
        return {"type": "cylinder", "center": list(o.center), "radius": o.radius,
                "height": o.height}
    return {"type": "box", "center": list(o.center), "size": list(o.size), "yaw": o.yaw,
            "height": o.height}


def obstacle_from_table(t: dict) -> Obstacle:
    """The shape of one table of `obstacle_table` (already checked by the scenario loader, which
    made it; world_sim.scenario.obstacles_from_tables checks tables of unknown origin)."""
    height = float(t.get("height", 1.0))
    center = (float(t["center"][0]), float(t["center"][1]))
    if t["type"] == "cylinder":
        return Cylinder(center, float(t["radius"]), height)
    return Box(center, (float(t["size"][0]), float(t["size"][1])), float(t.get("yaw", 0.0)),
               height)
