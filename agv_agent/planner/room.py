"""Where to make room for a higher-priority AGV: the nearest free place out of its way.

The give-way rules (priority.py) send an AGV that is in a higher one's way to a place the
higher one's way does not touch. This search finds it on the AGV's own map: a Dijkstra over
the free cells round it, from its own cell, that does not drive through the higher AGV, to
the cheapest cell that is
  - free with room to spare (clearance >= radius + margin),
  - off the higher AGV's way (at least both radii + gap from the polyline it drives next),
  - not taken by another neighbour.
Because it searches every place the AGV can reach within `reach`, it fails only where there
is truly none (the AGV is shut in); the rules then hold it and let the higher one go round.
Pure: a distance field and positions in, a point out.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.sparse.csgraph import dijkstra

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner.critics import field_lookup


def polyline_distance(px: np.ndarray, py: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance from points (any shape) to a polyline (K, 2); inf for an empty line. All
    segments at once, points in blocks: the crossing rule asks this of every higher AGV's
    way every cycle, and a Python loop over the segments cost a millisecond a call."""
    px, py = np.asarray(px, dtype=float), np.asarray(py, dtype=float)
    line = np.asarray(line, dtype=float).reshape(-1, 2)
    if len(line) == 0:
        return np.full(px.shape, np.inf)
    if len(line) == 1:
        return np.hypot(px - line[0, 0], py - line[0, 1])
    a, ab = line[:-1], np.diff(line, axis=0)                 # (M, 2) segment starts, runs
    denom = (ab[:, None, :] @ ab[:, :, None])[:, 0, 0]    # as `ab @ ab`, to the last bit
    short = denom < 1e-12
    safe = np.where(short, 1.0, denom)
    x, y = px.ravel(), py.ravel()
    out = np.empty(x.shape)
    step = max(1, 4096 // len(a))             # blocks of points: small temporaries
    for s in range(0, len(x), step):
        rx = x[s:s + step, None] - a[:, 0]
        ry = y[s:s + step, None] - a[:, 1]
        t = np.where(short, 0.0, np.clip((rx * ab[:, 0] + ry * ab[:, 1]) / safe, 0.0, 1.0))
        out[s:s + step] = np.hypot(x[s:s + step, None] - (a[:, 0] + t * ab[:, 0]),
                                   y[s:s + step, None] - (a[:, 1] + t * ab[:, 1])).min(axis=1)
    return out.reshape(px.shape)


def room_target(field: DistanceField, me, r_me: float, other, r_other: float, way,
                others=(), margin: float = 0.1, gap: float = 0.1, reach: float = 8.0,
                res: float = 0.1) -> np.ndarray | None:
    """The nearest point, by driving distance from `me` and not through `other`, that is off
    `way` (the polyline `other` drives next) by r_me + r_other + gap, has clearance
    r_me + margin, and keeps clear of `others` (M, 3) discs; None when there is none."""
    from agv_agent.planner.navigation import _grid_graph   # the nav grid's graph builder

    mx, my = float(me[0]), float(me[1])
    n = int(math.ceil(reach / res))
    xs = mx + (np.arange(-n, n + 1)) * res
    ys = my + (np.arange(-n, n + 1)) * res
    gx, gy = np.meshgrid(xs, ys)
    clear = field_lookup(field, gx, gy)
    need = r_me + margin
    body = np.hypot(gx - other[0], gy - other[1]) < r_me + r_other + 0.5 * margin
    free = (clear > r_me + 0.5 * margin) & ~body
    c = n                                            # my cell is the window's centre
    free[c, c] = True
    graph = _grid_graph(free, np.ones_like(clear), res)
    cost = dijkstra(graph, directed=True, indices=c * free.shape[1] + c).reshape(free.shape)
    ok = np.isfinite(cost) & (clear >= need)
    ok &= polyline_distance(gx, gy, way) >= r_me + r_other + gap
    for ox, oy, orad in np.asarray(others, dtype=float).reshape(-1, 3):
        ok &= np.hypot(gx - ox, gy - oy) >= r_me + orad + gap
    if not ok.any():
        return None
    k = int(np.argmin(np.where(ok, cost, np.inf)))
    return np.array([gx.flat[k], gy.flat[k]])
