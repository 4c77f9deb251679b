"""Wheel odometry (eq 2-8) and the localisation-fix blend."""
import math

import numpy as np
import pytest

from agv_agent.odometry import Odometry
from agv_agent.robot import RobotParams, wrap_angle

ROBOT = RobotParams()


def ticks_for(metres):
    return round(metres / ROBOT.metres_per_tick())


def test_straight_line_and_turn_in_place_from_cumulative_ticks():
    odo = Odometry(ROBOT, (1.0, 2.0, 0.5))
    odo.update(100, 100)                                  # the first counts are the reference
    assert np.allclose(odo.pose, [1.0, 2.0, 0.5])
    n = ticks_for(1.0)
    odo.update(100 + n, 100 + n)
    assert np.allclose(odo.pose, [1.0 + math.cos(0.5), 2.0 + math.sin(0.5), 0.5], atol=1e-4)
    v, w = odo.velocity
    assert v == pytest.approx(1.0 / 0.1, rel=1e-3) and w == 0.0
    # right wheel forward, left back: counter-clockwise (positive omega, eq 5 / eq 8)
    arc = 0.25 * math.pi * ROBOT.wheel_base               # a quarter turn: L/2 * pi/2 each
    m = ticks_for(arc)
    odo.update(100 + n - m, 100 + n + m, dt=2.0)
    assert odo.pose[2] == pytest.approx(0.5 + math.pi / 2, abs=1e-3)
    assert odo.velocity[1] == pytest.approx(math.pi / 4, rel=1e-3)
    assert np.allclose(odo.pose[:2], [1.0 + math.cos(0.5), 2.0 + math.sin(0.5)], atol=1e-6)


def test_arc_is_integrated_accurately():
    odo = Odometry(ROBOT, (0.0, 0.0, 0.0))
    odo.update(0, 0)
    # constant (v, w) for exactly one turn: a full circle of radius ~1 back to the start
    steps, dt = 126, 0.1
    v, w = 0.5, 2 * math.pi / (steps * dt)
    vl, vr = ROBOT.wheel_speeds(v, w)
    for k in range(1, steps + 1):
        odo.update(ticks_for(vl * dt * k), ticks_for(vr * dt * k))
    assert np.hypot(*odo.pose[:2]) < 0.01


def simulate(fix_every, seconds, seed=0):
    """A robot whose wheels slip: the encoders overstate the left wheel by 2 % and are noisy,
    so dead reckoning drifts. Returns the position errors over time."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    true = np.array([0.0, 0.0, 0.0])
    enc = np.zeros(2)
    odo = Odometry(ROBOT, true.copy(), dt)
    odo.update(0, 0)
    errors = []
    for k in range(int(seconds / dt)):
        v, w = 0.5, 0.4 * math.sin(0.05 * k)
        vl, vr = ROBOT.wheel_speeds(v, w)
        # the ground truth moves with the real wheel speeds
        dth = (vr - vl) / ROBOT.wheel_base * dt
        true += [v * dt * math.cos(true[2] + dth / 2), v * dt * math.sin(true[2] + dth / 2), dth]
        # the encoders see slip and calibration error
        enc += [vl * dt * 1.02 + rng.normal(0, 0.002), vr * dt + rng.normal(0, 0.002)]
        odo.update(ticks_for(enc[0]), ticks_for(enc[1]))
        if fix_every and k % fix_every == 0:
            fix = true + rng.normal(0, [0.02, 0.02, 0.01])
            odo.fuse(fix, 0.3)
        errors.append(np.hypot(*(odo.pose[:2] - true[:2])))
    return np.array(errors), wrap_angle(odo.pose[2] - true[2])


def test_drift_grows_without_fix_and_stays_bounded_with_it():
    free, _ = simulate(fix_every=0, seconds=60)
    assert free[-1] > 1.0                          # dead reckoning wanders off
    assert free[-1] > 5 * free[len(free) // 6]     # and it keeps growing
    fused, dth = simulate(fix_every=5, seconds=60)
    assert fused.max() < 0.25
    assert fused[-100:].mean() < 0.15 and abs(dth) < 0.1


def test_fuse_weights_and_wraps_the_heading_and_ignores_bad_fixes():
    odo = Odometry(ROBOT, (0.0, 0.0, math.pi - 0.1))
    odo.fuse((1.0, -1.0, -math.pi + 0.1), 0.5)     # 0.2 rad apart across the +-pi seam
    assert np.allclose(odo.pose[:2], [0.5, -0.5])
    assert abs(wrap_angle(odo.pose[2] - math.pi)) < 1e-9
    odo.fuse((float("nan"), 0.0, 0.0), 1.0)
    assert np.allclose(odo.pose[:2], [0.5, -0.5])
    odo.fuse((3.0, 3.0, 0.0), 1.0)
    assert np.allclose(odo.pose, [3.0, 3.0, 0.0])
