"""Compiled bilinear sampling of a distance field (planner.critics.field_lookup).

The planner samples the field ~25 000 times a plan (every rollout pose, the straight run past
its end, the carrot's sight lines). As numpy that was some 40 whole-array passes per call;
this is one loop with the same IEEE operations in the same order (numba, no fastmath), so it
returns bit-for-bit what the numpy formulation did (tests/unit/test_bilinear.py).
"""
from __future__ import annotations

import numpy as np
from agv_agent.jit_cache import kernel


@kernel(nogil=True)
def sample_edge_padded(d, h, w, ox, oy, inv_res, x, y, out):
    """out[i] = the bilinear value at world point (x[i], y[i]) of an (h, w) field given as
    `d`, its edge-padded (h + 2, w + 2) copy flattened; 0 outside the grid's half-cell border.

    Cell centres are at origin + (index + 0.5) / inv_res. Reading the four corners in the
    padded copy gives exactly what clipping each corner index into the field would."""
    stride = w + 2
    for i in range(x.shape[0]):
        u = (x[i] - ox) * inv_res - 0.5
        v = (y[i] - oy) * inv_res - 0.5
        c0 = np.floor(u)
        r0 = np.floor(v)
        if not (r0 >= -1 and r0 < h and c0 >= -1 and c0 < w):   # NaN lands here too
            out[i] = 0.0
            continue
        fu = u - c0
        fv = v - r0
        i00 = (int(r0) + 1) * stride + int(c0) + 1
        top = d[i00] * (1.0 - fu) + d[i00 + 1] * fu
        bot = d[i00 + stride] * (1.0 - fu) + d[i00 + stride + 1] * fu
        out[i] = top * (1.0 - fv) + bot * fv
