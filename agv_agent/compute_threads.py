"""Run OpenCV on the calling thread only: no intra-op worker threads.

OpenCV splits a distance transform over a pool of worker threads (one per core). In a fleet
of one process per robot on a few cores that buys nothing: the cores are already shared by
the other processes, and every call wakes the pool's threads and waits for them to be
scheduled. On the 2-core box a full-floor transform took 37 context switches for ~the same
CPU (3.1 ms pooled, 3.4 ms sequential), and a 16-AGV fleet's agents switched threads ~2000
times a second each (with zenoh-python's per-subscriber threads; `bench fleet` reports it).
numpy's BLAS pool is left alone: no hot-path array is large enough for it to split.
"""
from __future__ import annotations

import cv2


def one_compute_thread() -> None:
    cv2.setNumThreads(1)   # 1: sequential, and OpenCV's pool is not started
