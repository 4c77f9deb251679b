"""The prior map: the floor plan an AGV is given, as the distance field the planner reads.

The field holds the exact distance from each cell centre to the nearest obstacle surface or
floor edge (0 inside), from the obstacle tables of the agent's config (`type` cylinder:
center, radius; box: center, size, yaw). A rasterised plan would put the surfaces up to half
a cell out and the planner would keep another half cell diagonal for not knowing where in a
cell they are: about 6 cm of a one-lane aisle's 10, lost to the grid. Sampled exactly, the
field is off only by bilinear interpolation between cell centres (PRIOR_FIELD_ERROR).
"""
from __future__ import annotations

import math

import numpy as np

from agv_agent.mapping.grid import DistanceField
from agv_agent.obstacles import Bounds, obstacle_from_table

PRIOR_RESOLUTION = 0.05     # m
# How much nearer than the interpolated field an obstacle can be: for the distance to a point
# or a circle of radius R interpolation errs by at most res^2 / (8 R); R is at least a robot
# radius where it matters, and 0.1 of a cell bounds that with room to spare.
PRIOR_FIELD_ERROR = 0.1


def prior_field(bounds, obstacles, resolution: float = PRIOR_RESOLUTION) -> DistanceField:
    """The floor plan's distance field; outside the bounds is solid."""
    b = Bounds(*(float(v) for v in bounds))
    w = int(math.ceil((b.xmax - b.xmin) / resolution))
    h = int(math.ceil((b.ymax - b.ymin) / resolution))
    xs = b.xmin + (np.arange(w) + 0.5) * resolution
    ys = b.ymin + (np.arange(h) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys)
    d = np.maximum(b.gap(gx, gy, 0.0), 0.0)
    for table in obstacles:
        np.minimum(d, np.maximum(obstacle_from_table(table).gap(gx, gy, 0.0), 0.0), out=d)
    field = DistanceField((b.xmin, b.ymin), resolution, d.astype(np.float32), d <= 0.0)
    field.error = PRIOR_FIELD_ERROR * resolution
    return field
