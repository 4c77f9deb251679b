"""3D voxels -> the 2D planning grid by the paper's oblique projection (eq 15), kept incrementally.

Eq 15 as printed reads `y' = y - L sin(s2) = z - z cot(s1) sin(s2)`: the middle expression and
figure 1 show the intended `y - z cot(s1) sin(s2)`; the `z` on the right is a typo. With
s1 = 90 deg, cot(s1) = 0 and eq 15 is the orthogonal projection (x', y') = (x, y).

Only voxels whose centre height lies in the band [band_min, band_max] are projected (the paper's
"voxel points within a certain range from the ground"): the floor and everything above the
robot are left out. A 2D cell is occupied when at least one occupied band voxel projects into
it; the grid keeps that count per cell and updates it only for voxels whose state changed, so
the cost of a scan does not grow with the map.
"""
from __future__ import annotations

import math

import numpy as np

from agv_agent.mapping.occupancy3d import MapChange


def oblique_project(points: np.ndarray, sigma1_deg: float, sigma2_deg: float) -> np.ndarray:
    """Eq 15: (x, y, z) -> (x', y') = (x - z cot(s1) cos(s2), y - z cot(s1) sin(s2))."""
    p = np.asarray(points, float).reshape(-1, 3)
    s1 = math.radians(sigma1_deg)
    cot = 0.0 if abs(math.cos(s1)) < 1e-12 else math.cos(s1) / math.sin(s1)
    s2 = math.radians(sigma2_deg)
    length = p[:, 2] * cot                                   # L = z cot(s1)
    return np.stack([p[:, 0] - length * math.cos(s2), p[:, 1] - length * math.sin(s2)], axis=1)


def band_keys(resolution: float, band_min: float, band_max: float) -> tuple[int, int]:
    """Inclusive range of voxel z keys whose centre (k + 0.5) * res lies in the band."""
    return (math.ceil(band_min / resolution - 0.5 - 1e-9),
            math.floor(band_max / resolution - 0.5 + 1e-9))


class FlatGrid:
    """Counts of occupied / observed band voxels per 2D cell (rows = y, like DistanceField).

    Each voxel covers a square of `voxel_resolution` on the ground after projection; it is
    splatted onto every cell whose centre falls inside that square (one cell when the cells are
    coarser than the voxels).
    """

    def __init__(self, origin, shape, cell: float, voxel_resolution: float,
                 band: tuple[float, float], sigma1_deg: float = 90.0, sigma2_deg: float = 0.0):
        self.origin = (float(origin[0]), float(origin[1]))
        self.shape = tuple(int(s) for s in shape)
        self.cell = float(cell)
        self.voxel = float(voxel_resolution)
        self.k_lo, self.k_hi = band_keys(voxel_resolution, *band)
        self.sigma1_deg, self.sigma2_deg = float(sigma1_deg), float(sigma2_deg)
        self.occupied_count = np.zeros(self.shape, np.int32)
        self.known_count = np.zeros(self.shape, np.int32)
        self.splat = max(1, round(self.voxel / self.cell))
        # bounding boxes [row0, row1, col0, col1] (inclusive) of the cells whose occupied /
        # known counts changed since the consumer last called take_dirty(); None = none
        self.dirty_occupied: list | None = None
        self.dirty_known: list | None = None

    def cells_of(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the cells that band voxels `keys` project onto (inside the grid)."""
        keys = np.asarray(keys, np.int64).reshape(-1, 3)
        keys = keys[(keys[:, 2] >= self.k_lo) & (keys[:, 2] <= self.k_hi)]
        xy = oblique_project((keys + 0.5) * self.voxel, self.sigma1_deg, self.sigma2_deg)
        rel = (xy - np.asarray(self.origin)) / self.cell
        if self.splat == 1:
            first = np.floor(rel).astype(np.int64)
        else:   # cells whose centre lies in [x' - voxel/2, x' + voxel/2)
            first = np.ceil(rel - 0.5 * self.splat - 0.5).astype(np.int64)
        off = np.arange(self.splat)
        cols = (first[:, 0:1, None] + off[None, None, :]).repeat(self.splat, axis=1)
        rows = (first[:, 1:2, None] + off[None, :, None]).repeat(self.splat, axis=2)
        cols, rows = cols.ravel(), rows.ravel()
        h, w = self.shape
        ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        return rows[ok], cols[ok]

    def apply(self, change: MapChange) -> tuple[bool, bool]:
        """Fold one scan's voxel changes into the counts.

        Returns (occupancy changed, observed area changed) for the cells in the grid."""
        changed = [False, False]
        for keys, grid, step, which in ((change.became_occupied, self.occupied_count, 1, 0),
                                        (change.became_free, self.occupied_count, -1, 0),
                                        (change.became_known, self.known_count, 1, 1)):
            if len(keys):
                r, c = self.cells_of(keys)
                if len(r):
                    np.add.at(grid, (r, c), step)
                    changed[which] = True
                    box = [int(r.min()), int(r.max()), int(c.min()), int(c.max())]
                    if which == 0:
                        self.dirty_occupied = _union(self.dirty_occupied, box)
                    else:
                        self.dirty_known = _union(self.dirty_known, box)
        return changed[0], changed[1]

    def take_dirty(self, include_known: bool) -> list | None:
        """The changed-cell box since the last call (known changes too if asked); resets."""
        box = self.dirty_occupied
        if include_known:
            box = _union(box, self.dirty_known) if self.dirty_known is not None else box
        self.dirty_occupied = self.dirty_known = None
        return box

    def occupied(self, unknown_is_occupied: bool = False) -> np.ndarray:
        occ = self.occupied_count > 0
        if unknown_is_occupied:
            occ |= self.known_count == 0
        return occ


def _union(a, b):
    if a is None:
        return list(b)
    return [min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])]
