"""Keep freed heap memory in the process instead of handing it back to the kernel.

A control cycle allocates and frees a few MB of numpy temporaries (rollouts of 420 samples,
ray traversals, the sense frame). With glibc's defaults the large ones come from fresh mmap()s
and the heap top is trimmed back, so every cycle faults the same pages in again, zeroed: a
16-AGV fleet took ~2000 minor faults per agent per second and the world ~9000. With the
tunables below the pages stay mapped and reused (tens of faults a second), which measured ~6 %
less CPU per agent cycle and per world tick (`bench fleet`, N = 16). Real-time control loops
do the same for the same reason. glibc only; elsewhere this does nothing.
"""
from __future__ import annotations

import ctypes
import ctypes.util

# glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3

MMAP_THRESHOLD = 32 << 20     # blocks below this come from the heap, not their own mmap
TRIM_THRESHOLD = 128 << 20    # give free memory at the heap top back only beyond this
TOP_PAD = 16 << 20            # grow the heap in steps of this


def keep_freed_memory() -> bool:
    """Set the tunables; True when the C library took them (glibc)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return all(mallopt(param, value) == 1 for param, value in (
        (_M_MMAP_THRESHOLD, MMAP_THRESHOLD), (_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
        (_M_TOP_PAD, TOP_PAD)))
