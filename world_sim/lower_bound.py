"""The lower bound of a run: each AGV's shortest any-angle path on the floor plan.

An AGV of radius r drives its centre through the free space: the bounds shrunk by r, minus
every obstacle grown by r. The shortest path through a polygonal free space bends only at its
vertices, so it is found exactly on the visibility graph of those vertices (Dijkstra).

Why it is a strict bound:
- Shapely's buffer puts its vertices on the grown shape's boundary, so each polygon is
  inscribed in the true grown obstacle: the free space used here contains the true one, and
  a path through it can only be shorter.
- A segment counts as free when it lies in the free space grown by 1e-7 m, so rounding never
  drops a tangent edge the true path uses.
- The AGV arrives when its centre is within the goal tolerance: the bound subtracts it.
- Time = length / v_max: no acceleration, no turning, no waiting.
"""
from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agv_agent.obstacles import Bounds, Box, Cylinder

ARC_SEGMENTS = 4       # shapely quad_segs: segments per quarter circle of a grown obstacle
                       #   (a pillar of 0.7 m grown radius loses <= 1.4 cm of its radius)
_SLACK = 1e-7          # m: the free space is grown by this much for the segment test


def free_space(obstacles, bounds: Bounds, radius: float):
    """Where the centre of an AGV of `radius` may be (a shapely geometry, maybe empty)."""
    inner = shapely.box(bounds.xmin + radius, bounds.ymin + radius,
                        bounds.xmax - radius, bounds.ymax - radius)
    grown = [_shape(o).buffer(radius, quad_segs=ARC_SEGMENTS) for o in obstacles]
    if not grown:
        return inner
    return inner.difference(shapely.union_all(grown))


def _shape(o):
    if isinstance(o, Cylinder):
        return shapely.Point(*o.center).buffer(o.radius, quad_segs=ARC_SEGMENTS)
    if isinstance(o, Box):
        return shapely.Polygon(o.corners())
    raise TypeError(f"unknown obstacle {o!r}")


class FloorGraph:
    """The visibility graph of one free space, built once and queried for many AGVs."""

    def __init__(self, free):
        self.free = free
        self.test_area = free.buffer(_SLACK, quad_segs=1)
        shapely.prepare(self.test_area)
        pts, prev, nxt = [], [], []
        polys = getattr(free, "geoms", [free])
        for poly in polys:
            if poly.is_empty:
                continue
            for ring in [poly.exterior, *poly.interiors]:
                c = np.asarray(ring.coords)[:-1]      # closed ring: last == first
                if len(c) < 3:
                    continue
                pts.append(c)
                prev.append(np.roll(c, 1, axis=0))
                nxt.append(np.roll(c, -1, axis=0))
        if pts:
            self.vertices = np.concatenate(pts)
            self._prev, self._next = np.concatenate(prev), np.concatenate(nxt)
        else:
            self.vertices = self._prev = self._next = np.zeros((0, 2))
        self._edges, self._lengths = self._visible_pairs()

    def _tangent(self, u: np.ndarray, v: np.ndarray, u_prev, u_next) -> np.ndarray:
        """Whether the line u -> v leaves both ring neighbours of u on one side: a shortest
        path can bend at u only along such lines."""
        d = v - u
        a = d[..., 0] * (u_prev[..., 1] - u[..., 1]) - d[..., 1] * (u_prev[..., 0] - u[..., 0])
        b = d[..., 0] * (u_next[..., 1] - u[..., 1]) - d[..., 1] * (u_next[..., 0] - u[..., 0])
        return a * b >= -1e-12

    def _visible_pairs(self):
        n = len(self.vertices)
        if n < 2:
            return np.zeros((0, 2), int), np.zeros(0)
        i, j = np.triu_indices(n, k=1)
        V, P, N = self.vertices, self._prev, self._next
        keep = self._tangent(V[i], V[j], P[i], N[i]) & self._tangent(V[j], V[i], P[j], N[j])
        i, j = i[keep], j[keep]
        ok = self._free_segments(V[i], V[j])
        i, j = i[ok], j[ok]
        return np.stack([i, j], axis=1), np.hypot(*(V[j] - V[i]).T)

    def _free_segments(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if len(a) == 0:
            return np.zeros(0, bool)
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        return shapely.covers(self.test_area, lines)

    def shortest(self, start, goal) -> float:
        """Length of the shortest free path from start to goal [m]; inf when none exists."""
        s, g = np.asarray(start[:2], float), np.asarray(goal[:2], float)
        if not (self.test_area.covers(shapely.Point(*s))
                and self.test_area.covers(shapely.Point(*g))):
            return math.inf
        if self._free_segments(s[None], g[None])[0]:
            return float(np.hypot(*(g - s)))
        n = len(self.vertices)
        V = self.vertices
        ends = np.stack([s, g])
        # start and goal join every vertex they see (no tangency needed at a path's ends)
        rows, cols, w = [self._edges[:, 0]], [self._edges[:, 1]], [self._lengths]
        for k, p in enumerate(ends):
            cand = np.flatnonzero(self._tangent(V, p[None], self._prev, self._next))
            ok = self._free_segments(np.repeat(p[None], len(cand), axis=0), V[cand])
            idx = cand[ok]
            rows.append(np.full(len(idx), n + k))
            cols.append(idx)
            w.append(np.hypot(*(V[idx] - p).T))
        r, c, ww = (np.concatenate(x) for x in (rows, cols, w))
        graph = csr_matrix((np.maximum(ww, 1e-12), (r, c)), shape=(n + 2, n + 2))
        dist = dijkstra(graph, directed=False, indices=n)
        return float(dist[n + 1])


class LowerBound:
    """Per-AGV lower bounds on one floor; graphs cached by robot radius."""

    def __init__(self, obstacles, bounds: Bounds):
        self.obstacles = list(obstacles)
        self.bounds = bounds
        self._graphs: dict[float, FloorGraph] = {}

    def path_length(self, start, goal, radius: float) -> float:
        key = round(float(radius), 9)
        if key not in self._graphs:
            self._graphs[key] = FloorGraph(free_space(self.obstacles, self.bounds, key))
        return self._graphs[key].shortest(start, goal)

    def time_s(self, start, goal, radius: float, v_max: float, goal_tolerance: float) -> float:
        """The AGV's lower-bound travel time [s]: (shortest path - goal tolerance) / v_max."""
        length = self.path_length(start, goal, radius)
        return max(0.0, length - goal_tolerance) / v_max
