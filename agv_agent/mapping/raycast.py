"""Compiled inner loops of one scan's map update (OccupancyMap3D.insert_rays).

The update itself is numpy; these are its three per-voxel loops, which numpy could only do as
a dozen whole-array passes (repeat, cumsum, divmod, fancy indexing) over ~10 000 voxels a
frame. Compiled (numba, no fastmath: the same IEEE operations in the same order) they give
bit-for-bit the voxels and log-odds of the numpy code they replaced (300 recorded frames,
commit 6df7086), in under half its time (0.94 -> 0.43 ms a frame). tests/unit/test_mapping.py
checks them against dense ray sampling, plain set arithmetic and OctoMap. `nogil`: Zenoh's
receiving threads run meanwhile.

Scratch box: a dense uint8 array over the scan's block-aligned key box, flat index
((x * dims[1]) + y) * dims[2] + z of the key relative to `base`; 0 = untouched, FREE, HIT.
"""
from __future__ import annotations

import math

import numpy as np
from agv_agent.jit_cache import kernel

FREE, HIT = 1, 2


@kernel(nogil=True)
def mark_rays(s, e, base, dims, mark):
    """Mark FREE every voxel each segment s[i] -> e[i] ((n, 3), in voxel units) passes
    through, in the box at key `base`: its start voxel, and for every voxel boundary plane it
    crosses the voxel it enters there (Amanatides-Woo's set, unordered). The coordinate on
    the other two axes at a crossing is floor(icpt + plane * slope), as OctoMap's
    computeRayKeys finds it incrementally; indices are clipped into the box (rounding at its
    corners)."""
    d1, d2 = dims[1], dims[2]
    b0, b1, b2 = base[0], base[1], base[2]
    last = mark.shape[0] - 1
    k = np.empty(3, np.int64)
    for r in range(s.shape[0]):
        k0x, k0y, k0z = math.floor(s[r, 0]), math.floor(s[r, 1]), math.floor(s[r, 2])
        mark[min(max(((k0x - b0) * d1 + (k0y - b1)) * d2 + (k0z - b2), 0), last)] = FREE
        for a in range(3):
            k0a = math.floor(s[r, a])
            step = math.floor(e[r, a]) - k0a
            if step == 0:
                continue
            sgn = 1 if step > 0 else -1
            first = k0a + (1 if step > 0 else 0)
            down = 1 if step < 0 else 0
            da = e[r, a] - s[r, a]
            for j in range(abs(step)):
                plane = first + sgn * j
                for b in range(3):
                    if b == a:
                        k[b] = plane - down
                    else:
                        slope = (e[r, b] - s[r, b]) / da
                        icpt = s[r, b] - s[r, a] * slope
                        k[b] = math.floor(icpt + plane * slope)
                mark[min(max(((k[0] - b0) * d1 + (k[1] - b1)) * d2 + (k[2] - b2), 0),
                         last)] = FREE


@kernel(nogil=True)
def touched_blocks(mark, dims, bits, nb):
    """(prod(nb),) bool: the blocks of the box holding a marked voxel."""
    present = np.zeros(nb[0] * nb[1] * nb[2], np.bool_)
    d1, d2 = dims[1], dims[2]
    for i in range(mark.shape[0]):
        if mark[i]:
            z = i % d2
            rest = i // d2
            present[(((rest // d1) >> bits) * nb[1] + ((rest % d1) >> bits)) * nb[2]
                    + (z >> bits)] = True
    return present


@kernel(nogil=True)
def update_marked(mark, dims, bits, nb, row_of, lo_pool, known_pool, delta, l_min, l_max,
                  l_occ):
    """Eq 14 on every marked voxel (in flat index order): log-odds += delta[mark], clamped,
    the voxel known. Returns the changed voxels' box keys (m, 3) and, per changed voxel,
    whether it is occupied now, was occupied, and was unknown."""
    d1, d2 = dims[1], dims[2]
    e = 1 << bits
    m = e - 1
    n = 0
    for i in range(mark.shape[0]):
        if mark[i]:
            n += 1
    keys = np.empty((n, 3), np.int64)
    now = np.empty(n, np.bool_)
    was = np.empty(n, np.bool_)
    new = np.empty(n, np.bool_)
    c = 0
    for i in range(mark.shape[0]):
        v = mark[i]
        if not v:
            continue
        z = i % d2
        rest = i // d2
        y = rest % d1
        x = rest // d1
        row = row_of[((x >> bits) * nb[1] + (y >> bits)) * nb[2] + (z >> bits)]
        off = (((x & m) * e) + (y & m)) * e + (z & m)
        lo = lo_pool[row, off]
        known = known_pool[row, off]
        was_occ = known and lo >= l_occ
        lo = min(max(lo + delta[v], l_min), l_max)
        now_occ = lo >= l_occ
        lo_pool[row, off] = lo
        known_pool[row, off] = True
        if now_occ != was_occ or not known:
            keys[c, 0], keys[c, 1], keys[c, 2] = x, y, z
            now[c], was[c], new[c] = now_occ, was_occ, not known
            c += 1
    return keys[:c], now[:c], was[:c], new[:c]
