"""3D log-odds occupancy map (paper eq 14), OctoMap's update rule on a sparse voxel hash.

The paper stores the map in an octree; what the planner needs from it is OctoMap's *update*
(eq 14 with clamping, free-space clearing along each ray, "a voxel hit in this scan is not also
cleared in this scan"), not the tree. Here voxels live in cubic blocks of 2^b voxels per edge,
allocated on first touch, so memory grows with the observed volume, not with the world area.
Blocks are rows of one pooled array (grown by doubling); a dict maps block index -> row. A
scan marks its voxels in a dense scratch box and updates only those (compiled loops in
raycast.py).

Voxel key (i, j, k) = floor(p / resolution): boundaries at multiples of the resolution, centres
at (key + 0.5) * resolution, as in OctoMap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agv_agent.mapping.raycast import HIT, mark_rays, touched_blocks, update_marked


def logodds(p: float) -> float:
    """Eq 14: L = log(P / (1 - P))."""
    return math.log(p / (1.0 - p))


@dataclass
class MapChange:
    """Voxels whose state changed in one scan (keys (n, 3) int64)."""

    became_occupied: np.ndarray
    became_free: np.ndarray      # was occupied, now not
    became_known: np.ndarray     # observed for the first time


class OccupancyMap3D:
    """Sparse blocked 3D log-odds grid with OctoMap's insertPointCloud semantics.

    key_min/key_max (inclusive, (3,) ints) crop the map: voxels outside are never stored (the
    map is limited to the world's bounds and a height range, like OctoMap's bounding box).
    """

    def __init__(self, resolution: float, prob_hit: float = 0.7, prob_miss: float = 0.4,
                 clamp_min: float = 0.1192, clamp_max: float = 0.971,
                 occupancy_threshold: float = 0.5, key_min=None, key_max=None,
                 block_bits: int = 4):
        self.resolution = float(resolution)
        self.l_hit = np.float32(logodds(prob_hit))
        self.l_miss = np.float32(logodds(prob_miss))
        self.l_min = np.float32(logodds(clamp_min))
        self.l_max = np.float32(logodds(clamp_max))
        self.l_occ = np.float32(logodds(occupancy_threshold))
        self._delta = np.array([0.0, self.l_miss, self.l_hit], np.float32)  # by raycast mark
        big = np.int64(1) << 40
        self.key_min = np.full(3, -big) if key_min is None else np.asarray(key_min, np.int64)
        self.key_max = np.full(3, big) if key_max is None else np.asarray(key_max, np.int64)
        self.bits = int(block_bits)
        self.edge = 1 << self.bits
        self.block_voxels = self.edge ** 3
        self._rows: dict[tuple[int, int, int], int] = {}
        self._keys = np.zeros((0, 3), np.int64)          # block index of each pool row
        self._lo = np.zeros((0, self.block_voxels), np.float32)   # log-odds
        self._known = np.zeros((0, self.block_voxels), bool)
        # in-block offsets of a block's voxels, in the row-major order of a (e, e, e) block
        e = self.edge
        ii, jj, kk = np.meshgrid(np.arange(e), np.arange(e), np.arange(e), indexing="ij")
        self._offsets = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], axis=1)

    # ---- queries -------------------------------------------------------------------------
    @property
    def n_blocks(self) -> int:
        return len(self._rows)

    def memory_bytes(self) -> int:
        return self._lo[: self.n_blocks].nbytes + self._known[: self.n_blocks].nbytes

    def key_of(self, points) -> np.ndarray:
        return np.floor(np.asarray(points, float) / self.resolution).astype(np.int64)

    def centre_of(self, keys) -> np.ndarray:
        return (np.asarray(keys, float) + 0.5) * self.resolution

    def log_odds(self, keys) -> np.ndarray:
        """Log-odds at voxel keys (n, 3); NaN where the voxel was never observed."""
        keys = np.asarray(keys, np.int64).reshape(-1, 3)
        out = np.full(len(keys), np.nan, np.float32)
        blk = keys >> self.bits
        loc = keys & (self.edge - 1)
        flat = (loc[:, 0] * self.edge + loc[:, 1]) * self.edge + loc[:, 2]
        for i, b in enumerate(map(tuple, blk.tolist())):
            row = self._rows.get(b)
            if row is not None and self._known[row, flat[i]]:
                out[i] = self._lo[row, flat[i]]
        return out

    def occupied_keys(self) -> np.ndarray:
        """Keys (n, 3) of every occupied voxel (known and log-odds >= threshold)."""
        n = self.n_blocks
        occ = self._known[:n] & (self._lo[:n] >= self.l_occ)
        rows, idx = np.nonzero(occ)
        return (self._keys[rows] << self.bits) + self._offsets[idx]

    def known_keys(self) -> np.ndarray:
        n = self.n_blocks
        rows, idx = np.nonzero(self._known[:n])
        return (self._keys[rows] << self.bits) + self._offsets[idx]

    # ---- update --------------------------------------------------------------------------
    def ray_keys(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Keys (n, 3) of every voxel each segment start[i] -> end[i] passes through, each once.

        Exact traversal like OctoMap's computeRayKeys (Amanatides-Woo), unordered: the start
        voxel plus, for every voxel boundary plane the segment crosses, the voxel it enters
        there (raycast.mark_rays). Unlike computeRayKeys the end voxel is included (callers
        override it with a hit).
        """
        e = np.asarray(end, float).reshape(-1, 3) / self.resolution
        s = np.broadcast_to(np.asarray(start, float).reshape(-1, 3) / self.resolution,
                            e.shape).copy()
        if not len(e):
            return np.zeros((0, 3), np.int64)
        ends = np.floor(np.concatenate([s, e])).astype(np.int64)
        base = ends.min(axis=0)                  # a segment's voxels lie in its ends' key box
        dims = ends.max(axis=0) - base + 1
        mark = np.zeros(int(np.prod(dims)), np.uint8)
        mark_rays(s, e, base, dims, mark)
        return np.stack(np.unravel_index(np.flatnonzero(mark), tuple(dims)), axis=1) + base

    def insert_rays(self, origin, free_ends: np.ndarray, hits: np.ndarray) -> MapChange:
        """One scan (eq 14): clear origin -> free_ends[i] for every ray, then +hit at hits.

        free_ends (N, 3): where each ray's clearing stops (a hit point, a masked point or the
        max-range point); hits (M, 3): returns that mark their voxel occupied. A voxel that
        any hit of this scan falls into is not also cleared by this scan (OctoMap's
        computeUpdate). Everything outside key_min..key_max is ignored.
        """
        origin = np.asarray(origin, float).reshape(1, 3)
        free_ends = np.asarray(free_ends, float).reshape(-1, 3)
        starts, stops = self._clip_segments(origin, free_ends)
        hit = self.key_of(np.asarray(hits, float).reshape(-1, 3))
        hit = hit[self._inside(hit)]
        if not len(starts) and not len(hit):
            return _no_change()

        # Dedupe both sets in a dense block-aligned scratch box (hit overrides free). A
        # segment's voxels lie in the key box of its end points, so those bound the scratch.
        ends_keys = np.concatenate([self.key_of(starts), self.key_of(stops), hit])
        bits = self.bits
        base = (ends_keys.min(axis=0) >> bits) << bits
        nb = ((ends_keys.max(axis=0) - base) >> bits) + 1
        dims = nb * self.edge
        mark = np.zeros(int(np.prod(dims)), np.uint8)
        mark_rays(starts / self.resolution, stops / self.resolution, base, dims, mark)
        mark[self._flat(hit - base, dims)] = HIT
        # Only the marked voxels are updated: a scan marks ~10 % of the blocks' voxels it
        # touches, so visiting those (not whole blocks) is most of this function's speed.
        touched = np.flatnonzero(touched_blocks(mark, dims, bits, nb))
        row_of = np.zeros(int(np.prod(nb)), np.int64)
        row_of[touched] = self._rows_for(np.stack(np.unravel_index(touched, tuple(nb)), axis=1)
                                         + (base >> bits))     # may grow the pool: then read it
        keys, now, was, new = update_marked(mark, dims, bits, nb, row_of, self._lo, self._known,
                                            self._delta, self.l_min, self.l_max, self.l_occ)
        keys += base
        return MapChange(keys[now & ~was], keys[was & ~now], keys[new])

    # ---- internals -----------------------------------------------------------------------
    def _clip_segments(self, origin, ends):
        """Clip segments origin -> ends to the stored box (slab method); drop those outside."""
        lo = self.key_min * self.resolution
        hi = (self.key_max + 1) * self.resolution
        o = origin.reshape(3)
        delta = ends - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t_hi = (hi - o) / delta
            t_lo = (lo - o) / delta
        exit_t = np.where(delta > 0, t_hi, np.where(delta < 0, t_lo, np.inf))
        t1 = np.minimum(exit_t.min(axis=1), 1.0)
        if np.all((o >= lo) & (o < hi)):          # the usual case: the camera is in the box
            t0 = np.zeros(len(delta))
        else:
            enter_t = np.where(delta > 0, t_lo, np.where(delta < 0, t_hi, -np.inf))
            outside = (o < lo) | (o >= hi)
            blocked = np.any((delta == 0) & outside, axis=1)
            t0 = np.where(blocked, np.inf, np.maximum(enter_t.max(axis=1), 0.0))
        ok = t0 < t1
        shrink = 1e-9  # stay strictly inside the box at the clipped ends
        t0, t1 = t0[ok] + shrink, t1[ok] - shrink
        d = delta[ok]
        return o + t0[:, None] * d, o + t1[:, None] * d

    def _inside(self, keys):
        return np.all((keys >= self.key_min) & (keys <= self.key_max), axis=1)

    @staticmethod
    def _flat(keys, dims):
        return (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]

    def _rows_for(self, bkeys: np.ndarray) -> np.ndarray:
        """Pool rows of blocks (n, 3), allocating the missing ones (zero log-odds, unknown)."""
        rows = np.empty(len(bkeys), np.int64)
        for i, b in enumerate(map(tuple, bkeys.tolist())):
            row = self._rows.get(b)
            if row is None:
                row = len(self._rows)
                if row >= len(self._lo):
                    self._grow()
                self._rows[b] = row
                self._keys[row] = b
            rows[i] = row
        return rows

    def _grow(self):
        cap = max(16, 2 * len(self._lo))
        lo = np.zeros((cap, self.block_voxels), np.float32)
        known = np.zeros((cap, self.block_voxels), bool)
        keys = np.zeros((cap, 3), np.int64)
        n = len(self._lo)
        lo[:n], known[:n], keys[:n] = self._lo, self._known, self._keys
        self._lo, self._known, self._keys = lo, known, keys


def _no_change() -> MapChange:
    z = np.zeros((0, 3), np.int64)
    return MapChange(z, z, z)
