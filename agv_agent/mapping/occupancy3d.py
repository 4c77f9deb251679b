"""3D log-odds occupancy map (paper eq 14), OctoMap's update rule on a sparse voxel hash.

The paper stores the map in an octree; what the planner needs from it is OctoMap's *update*
(eq 14 with clamping, free-space clearing along each ray, "a voxel hit in this scan is not also
cleared in this scan"), not the tree. Here voxels live in cubic blocks of 2^b voxels per edge,
allocated on first touch, so memory grows with the observed volume, not with the world area.
Blocks are rows of one pooled array (grown by doubling); a dict maps block index -> row, so a
scan is a handful of vectorised numpy operations whatever the number of voxels.

Voxel key (i, j, k) = floor(p / resolution): boundaries at multiples of the resolution, centres
at (key + 0.5) * resolution, as in OctoMap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_FREE, _HIT = 1, 2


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
        self._delta = np.array([0.0, self.l_miss, self.l_hit], np.float32)  # by scratch mark
        big = np.int64(1) << 40
        self.key_min = np.full(3, -big) if key_min is None else np.asarray(key_min, np.int64)
        self.key_max = np.full(3, big) if key_max is None else np.asarray(key_max, np.int64)
        # ray traversal indices in int32 when the stored box allows (half the memory traffic
        # of int64 in the hottest loop of the agent); an unbounded map keeps int64
        fits = max(np.abs(self.key_min).max(), np.abs(self.key_max).max()) < 2 ** 30
        self._kdt = np.int32 if fits else np.int64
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
        """Keys (n, 3) of every voxel each segment start[i] -> end[i] passes through.

        Exact traversal like OctoMap's computeRayKeys (Amanatides-Woo), but vectorised and
        unordered: the voxels crossed are the start voxel plus, for every voxel boundary plane
        the segment crosses, the voxel it enters there. Order does not matter for a set update.
        Unlike computeRayKeys the end voxel is included (callers override it with a hit).
        """
        parts = list(self._ray_parts(start, end))
        return np.stack([np.concatenate([p[b] for p in parts]) for b in range(3)],
                        axis=1).astype(np.int64)

    def _ray_parts(self, start, end):
        """ray_keys in up to four parts (start voxels, then the crossings of the x, y and z
        planes), each three contiguous int64 columns: cheaper to consume than one (n, 3)."""
        s = np.asarray(start, float).reshape(-1, 3) / self.resolution   # in voxel units
        e = np.asarray(end, float).reshape(-1, 3) / self.resolution
        d = e - s
        kdt = self._kdt
        k0 = np.floor(s).astype(kdt)
        k1 = np.floor(e).astype(kdt)
        yield k0[:, 0], k0[:, 1], k0[:, 2]
        for a in range(3):
            step = k1[:, a] - k0[:, a]
            n = np.abs(step)
            total = int(n.sum())
            if total == 0:
                continue
            sgn = np.sign(step)
            # The j-th boundary plane ray r crosses along axis a is first[r] + sgn[r] * j.
            # Over the flat crossing index i (j = i - offset[r]) that is A[r] + sgn[r] * i,
            # so per-ray values are expanded once with np.repeat and no j array is built.
            offset = np.cumsum(n, dtype=kdt) - n
            plane = np.repeat(k0[:, a] + (step > 0) - sgn * offset, n) \
                + np.repeat(sgn, n) * np.arange(total, dtype=kdt)
            going_down = np.repeat(step < 0, n)
            cols = [None, None, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                for b in range(3):
                    if b == a:   # exact along the crossing axis: the voxel entered
                        cols[b] = plane - going_down
                        continue
                    # the other coordinate on that plane: s_b + (plane - s_a) * d_b / d_a
                    slope = d[:, b] / d[:, a]
                    icpt = s[:, b] - s[:, a] * slope
                    cols[b] = np.floor(np.repeat(icpt, n) + plane * np.repeat(slope, n)) \
                        .astype(kdt)
            yield cols[0], cols[1], cols[2]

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
        base = (ends_keys.min(axis=0) >> self.bits) << self.bits
        nb = ((ends_keys.max(axis=0) - base) >> self.bits) + 1
        dims = nb * self.edge
        mark = np.zeros(int(np.prod(dims)), np.uint8)
        if len(starts):
            b0, b1, b2 = (self._kdt(x) for x in base)
            d1, d2 = self._kdt(dims[1]), self._kdt(dims[2])
            for kx, ky, kz in self._ray_parts(starts, stops):
                flat = ((kx - b0) * d1 + (ky - b1)) * d2 + (kz - b2)
                # clipped segments stay inside the box; guard the rounding at corners anyway
                mark[np.clip(flat, 0, len(mark) - 1)] = _FREE
        mark[self._flat(hit - base, dims)] = _HIT
        # Only the marked voxels are updated: a scan marks ~10 % of the blocks' voxels it
        # touches, so gathering those (not whole blocks) is most of this function's speed.
        idx = np.flatnonzero(mark)
        val = mark[idx]
        kz = idx % dims[2]
        rest = idx // dims[2]
        ky = rest % dims[1]
        kx = rest // dims[1]
        e, bits = self.edge, self.bits
        block = ((kx >> bits) * nb[1] + (ky >> bits)) * nb[2] + (kz >> bits)
        off = (((kx & (e - 1)) * e) + (ky & (e - 1))) * e + (kz & (e - 1))
        present = np.zeros(int(np.prod(nb)), bool)
        present[block] = True
        touched = np.flatnonzero(present)
        bi, bj, bk = np.unravel_index(touched, tuple(nb))
        row_of = np.zeros(len(present), np.int64)
        row_of[touched] = self._rows_for(np.stack([bi, bj, bk], axis=1) + (base >> bits))
        rows = row_of[block]

        lo = self._lo[rows, off]
        known = self._known[rows, off]
        was_occ = known & (lo >= self.l_occ)
        lo += self._delta[val]                                # eq 14: L += L(n | z_h)
        np.clip(lo, self.l_min, self.l_max, out=lo)
        now_occ = lo >= self.l_occ                            # every marked voxel is known now
        self._lo[rows, off] = lo
        self._known[rows, off] = True

        changed = np.flatnonzero((now_occ != was_occ) | ~known)
        keys = np.stack([kx[changed], ky[changed], kz[changed]], axis=1) + base
        occ_now, occ_was, new = now_occ[changed], was_occ[changed], ~known[changed]
        return MapChange(keys[occ_now & ~occ_was], keys[occ_was & ~occ_now], keys[new])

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
