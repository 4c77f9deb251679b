"""The heap tunables take on glibc, and then a cycle's temporaries stop faulting pages in."""
import resource
import sys

import numpy as np
import pytest

from agv_agent.heap import keep_freed_memory


def _cycle():
    # the shape of a planner cycle's temporaries: a few MB allocated and freed
    a = np.ones((420, 30, 3))
    b = np.sqrt(a) + a
    return float(b.sum())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_freed_memory_is_kept_and_reused():
    assert keep_freed_memory()
    for _ in range(5):      # warm the heap
        _cycle()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        _cycle()
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    # without the tunables each cycle maps its ~0.6 MB arrays afresh: ~300 faults a cycle
    assert faults < 200, faults
