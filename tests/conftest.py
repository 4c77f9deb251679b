"""Shared test setup: headless plotting, and the paths of the project's console script."""
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))


def pytest_sessionstart(session):
    # compile the numba kernels (agv_agent/jit_cache.py) once, here, before the first test
    # starts agent processes that would otherwise each compile them at once on a fresh clone
    from agv_agent.jit_cache import warm

    warm()
