"""Compile or load the numba kernels before the fleet needs them.

The kernels (mapping/raycast.py, mapping/bilinear.py) are compiled on first use and cached in
__pycache__ (numba `cache=True`), so a machine compiles each source version once and every
process after that loads the machine code. `warm()` runs each kernel on a tiny input:
- the launcher calls it before it starts the fleet's processes, so that on a fresh checkout
  32 agents do not each compile the same kernels at once on a 2-core box;
- every agent calls it before it joins, so its first camera frame does not pay the load
  inside a control cycle.

Where no cache can be written (a read-only install, no writable HOME, `NUMBA_CACHE_DIR`
unset: a systemd service with `DynamicUser=yes` and no `CacheDirectory=`), numba refuses
`cache=True` at import. `kernel` then compiles the same kernel without a cache, with one
warning: each process pays the compile (seconds at start) but runs the same machine code.
"""
from __future__ import annotations

import functools
import time
import warnings

import numpy as np
from numba import njit

NO_CACHE_HINT = ("numba cannot write its kernel cache (no writable __pycache__, $NUMBA_CACHE_DIR "
                 "or $HOME/.cache): every process compiles the map kernels at start; point "
                 "NUMBA_CACHE_DIR at a writable folder to compile them once")


class JitCacheWarning(UserWarning):
    """The kernels are compiled without an on-disk cache."""


@functools.cache
def _warn_no_cache() -> None:
    """Once per process (Python's own once-per-location rule resets when numba touches the
    warning filters between two kernels)."""
    warnings.warn(NO_CACHE_HINT, JitCacheWarning, stacklevel=1)


def kernel(**options):
    """`numba.njit(cache=True, **options)`, or without the cache where none can be written."""

    def decorate(fn):
        try:
            return njit(cache=True, **options)(fn)
        except RuntimeError as exc:
            if "no locator available" not in str(exc):
                raise
            _warn_no_cache()
            return njit(cache=False, **options)(fn)

    return decorate


def warm() -> float:
    """Compile (first time) or load every kernel; returns the seconds it took."""
    from agv_agent.mapping.bilinear import sample_edge_padded
    from agv_agent.mapping.raycast import mark_rays, touched_blocks, update_marked

    t0 = time.perf_counter()
    one = np.zeros(1)
    sample_edge_padded(np.zeros(9, np.float32), 1, 1, 0.0, 0.0, 1.0, one, one, np.empty(1))
    dims = np.array([16, 16, 16], np.int64)
    nb = np.ones(3, np.int64)
    mark = np.zeros(16 ** 3, np.uint8)
    mark_rays(np.full((1, 3), 0.5), np.full((1, 3), 2.5), np.zeros(3, np.int64), dims, mark)
    touched_blocks(mark, dims, 4, nb)
    update_marked(mark, dims, 4, nb, np.zeros(1, np.int64),
                  np.zeros((1, 16 ** 3), np.float32), np.zeros((1, 16 ** 3), bool),
                  np.zeros(3, np.float32), np.float32(-2), np.float32(3.5), np.float32(0))
    return time.perf_counter() - t0
