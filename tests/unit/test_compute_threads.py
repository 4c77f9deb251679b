"""The agent and world processes run OpenCV on the calling thread (agv_agent.compute_threads)."""
import cv2

from agv_agent.compute_threads import one_compute_thread


def test_one_compute_thread_makes_opencv_sequential():
    before = cv2.getNumThreads()
    try:
        one_compute_thread()
        assert cv2.getNumThreads() == 1
    finally:
        cv2.setNumThreads(before)
