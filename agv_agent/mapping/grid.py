"""The 2D map the planner reads: an occupancy grid and its obstacle distance field.

Both the prior map (floor plan) and the camera map end here, so the planner sees one type.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass
class DistanceField:
    """Distance [m] from each cell centre to the nearest occupied cell (or outside the bounds).

    origin: world (x, y) of the lower-left corner of cell (0, 0); rows are y, columns are x.
    `dist` is float32 (H, W). Queries outside the grid return 0 (outside is solid).
    """

    origin: tuple[float, float]
    resolution: float
    dist: np.ndarray
    occupied: np.ndarray  # bool (H, W): the occupancy the field was built from
    # how much nearer than the (bilinear) field an obstacle surface can be [m]; None: half a
    # cell diagonal, for a field measured to occupied cells (an obstacle may fill its cell)
    error: float | None = field(default=None, compare=False)
    _edge_padded: np.ndarray | None = field(default=None, init=False, repr=False,
                                            compare=False)

    @classmethod
    def from_occupancy(cls, occupied: np.ndarray, origin, resolution: float) -> "DistanceField":
        occ = np.asarray(occupied, dtype=bool)
        # distanceTransform measures to the nearest zero pixel, so obstacles are 0, free is 1.
        # The border is padded solid so that the world's bounds count as obstacles.
        free = np.pad(~occ, 1, constant_values=False).astype(np.uint8)
        d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
        return cls(tuple(map(float, origin)), float(resolution),
                   (d * resolution).astype(np.float32), occ)

    def edge_padded(self) -> np.ndarray:
        """`dist` with one cell of its edge values around it, flattened (built once): lets a
        bilinear lookup read its four neighbours with flat `take`s and no per-corner clipping.
        A field is not modified after its first query (the camera map builds a new one)."""
        if self._edge_padded is None:
            self._edge_padded = np.pad(self.dist, 1, mode="edge").ravel()
        return self._edge_padded

    def cell_of(self, x, y):
        """World coordinates -> integer (row, col) indices (may fall outside the grid)."""
        col = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(np.int64)
        return row, col

    def distance_at(self, x, y) -> np.ndarray:
        """Nearest-cell lookup of the obstacle distance at world points (any shape)."""
        row, col = self.cell_of(x, y)
        h, w = self.dist.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out = np.zeros(np.shape(row), dtype=np.float32)
        out[inside] = self.dist[row[inside], col[inside]]
        return out

    def occupied_on_segment(self, p, q) -> bool:
        """Does the segment from p to q (world (x, y)) pass through an occupied cell? Walked
        as a 4-connected line of cells, which no 8-connected chain of occupied cells lets
        through: a wall the camera maps as a line one cell thick reads 0 only at its cells'
        centres, and samples of the field a few centimetres apart stepped over it."""
        h, w = self.occupied.shape
        r, c = self.cell_of(np.array([p[0], q[0]]), np.array([p[1], q[1]]))
        r, c = np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)
        r0, c0 = int(r.min()), int(c.min())
        mask = np.zeros((int(r.max()) - r0 + 1, int(c.max()) - c0 + 1), dtype=np.uint8)
        cv2.line(mask, (int(c[0]) - c0, int(r[0]) - r0), (int(c[1]) - c0, int(r[1]) - r0), 1,
                 1, cv2.LINE_4)
        patch = self.occupied[r0:r0 + mask.shape[0], c0:c0 + mask.shape[1]]
        return bool(np.any(patch & mask.astype(bool)))
