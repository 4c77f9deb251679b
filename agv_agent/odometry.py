"""Wheel odometry (eq 2-8) with a simple localisation-fix blend.

Encoders give CUMULATIVE tick counts; each update integrates the change since the last one:
eq 2 (wheel travel = 2*pi*r * revolutions), eq 3/5 (body translation and rotation, positive
rotation counter-clockwise as in RobotParams.body_twist) and eq 8 with the heading taken at the
middle of the step, which is exact for straight lines and second-order accurate on arcs.

The fix (a noisy absolute pose, standing in for the paper's visual SLAM) is blended in with a
complementary filter: pose += weight * (fix - pose), heading difference wrapped. A filter needs
no covariance bookkeeping and, with a fix every few cycles, bounds the drift to about
(fix noise) + (drift between fixes) / weight; a weight of 1 resets the pose to the fix.
"""
from __future__ import annotations

import math

import numpy as np

from agv_agent.robot import RobotParams, wrap_angle


class Odometry:
    def __init__(self, robot: RobotParams, pose0, dt: float = 0.1):
        """pose0: (x, y, theta) at the first update; dt: default time between updates [s]."""
        self.robot = robot
        self.dt = float(dt)
        self._pose = np.array(pose0, dtype=float).reshape(3)
        self._ticks: tuple[int, int] | None = None   # the first update sets the reference
        self._v = 0.0
        self._w = 0.0

    @property
    def pose(self) -> np.ndarray:
        return self._pose.copy()

    @property
    def velocity(self) -> tuple[float, float]:
        """(v, omega) over the last update."""
        return self._v, self._w

    def update(self, ticks_l: int, ticks_r: int, dt: float | None = None) -> np.ndarray:
        """Integrate the motion since the previous cumulative counts; returns the new pose."""
        ticks = (int(ticks_l), int(ticks_r))
        if self._ticks is None:
            self._ticks = ticks
            return self.pose
        mpt = self.robot.metres_per_tick()                     # eq 2
        s_l = (ticks[0] - self._ticks[0]) * mpt
        s_r = (ticks[1] - self._ticks[1]) * mpt
        self._ticks = ticks
        ds, dth = self.robot.body_twist(s_l, s_r)              # eq 3, 5 (distances, not rates)
        th_mid = self._pose[2] + 0.5 * dth
        self._pose[0] += ds * math.cos(th_mid)                 # eq 8, midpoint heading
        self._pose[1] += ds * math.sin(th_mid)
        self._pose[2] = wrap_angle(self._pose[2] + dth)
        step = self.dt if dt is None else float(dt)
        if step > 0.0:
            self._v, self._w = ds / step, dth / step
        return self.pose

    def fuse(self, fix, weight: float) -> np.ndarray:
        """Blend an absolute pose fix (x, y, theta) in with weight in [0, 1]."""
        fix = np.asarray(fix, dtype=float).reshape(-1)
        if fix.shape != (3,) or not np.all(np.isfinite(fix)):
            return self.pose                                   # a bad fix is ignored
        k = min(max(float(weight), 0.0), 1.0)
        self._pose[:2] += k * (fix[:2] - self._pose[:2])
        self._pose[2] = wrap_angle(self._pose[2] + k * wrap_angle(fix[2] - self._pose[2]))
        return self.pose

    def reset(self, pose) -> None:
        self._pose = np.array(pose, dtype=float).reshape(3)
