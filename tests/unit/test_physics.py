"""World physics (eq 2-10), encoders, and collision geometry for every shape."""
import math

import numpy as np
import pytest

from agv_agent.robot import RobotParams, rollout, unicycle_step
from agv_agent.obstacles import Bounds, Box, Cylinder
from world_sim.geometry import rasterize
from world_sim.physics import Body, contacts, step_body

NOISELESS = RobotParams(motion_noise=0.0)


def _drive(body, v, w, seconds, h=0.02, rng=None):
    rng = rng or np.random.default_rng(0)
    body.cmd_v, body.cmd_w = v, w
    for _ in range(int(round(seconds / h))):
        step_body(body, h, rng)


def test_straight_line_and_acceleration_limit():
    b = Body("a", NOISELESS, 0.0, 0.0, 0.0)
    _drive(b, 0.5, 0.0, 0.2)
    assert b.v == pytest.approx(NOISELESS.acc_v * 0.2)          # eq 10: still ramping
    _drive(b, 0.5, 0.0, 5.0)
    assert b.v == pytest.approx(0.5) and abs(b.y) < 1e-12 and b.x > 2.0


def test_velocity_limits_eq9():
    b = Body("a", NOISELESS, 0.0, 0.0, 0.0)
    _drive(b, 10.0, 10.0, 5.0)
    assert b.v == pytest.approx(NOISELESS.v_max) and b.w == pytest.approx(NOISELESS.w_max)


def test_positive_omega_turns_left_and_circle_radius_eq6():
    r = NOISELESS
    b = Body("a", r, 0.0, 0.0, 0.0, v=0.4, w=0.4)
    b.cmd_v, b.cmd_w = 0.4, 0.4
    for _ in range(int(round(math.pi / 0.4 / 0.02))):           # half a turn
        step_body(b, 0.02, np.random.default_rng(0))
    # R = v / w = 1: after half a circle the AGV is 2R to the left, facing back
    assert b.x == pytest.approx(0.0, abs=0.01) and b.y == pytest.approx(2.0, abs=0.01)
    assert abs(abs(b.th) - math.pi) < 0.01


def test_encoder_ticks_eq2():
    r = NOISELESS
    b = Body("a", r, 0.0, 0.0, 0.0)
    _drive(b, 0.5, 0.0, 4.0)
    revs = b.wheel_l / (2 * math.pi * r.wheel_radius)
    assert b.encoder_ticks()[0] == math.floor(revs * r.ticks_per_rev)
    assert b.encoder_ticks()[0] == b.encoder_ticks()[1]


def test_noise_is_seeded():
    r = RobotParams(motion_noise=0.05)
    runs = []
    for _ in range(2):
        b = Body("a", r, 0.0, 0.0, 0.0)
        _drive(b, 0.5, 0.3, 3.0, rng=np.random.default_rng(42))
        runs.append(b.pose())
    assert runs[0] == runs[1]


def test_rollout_matches_eq8():
    pose = np.array([1.0, 2.0, 0.3])
    traj = rollout(pose, np.array([0.5]), np.array([0.7]), 0.1, 5)
    x, y, th = pose
    for k in range(5):
        x, y, th = unicycle_step(x, y, th, 0.5, 0.7, 0.1)
        assert traj[0, k] == pytest.approx([x, y, th])


def test_cylinder_gap():
    c = Cylinder((0.0, 0.0), 0.5)
    assert c.gap(2.0, 0.0, 0.2) == pytest.approx(1.3)
    assert c.gap(0.6, 0.0, 0.2) < 0


def test_rotated_box_gap():
    b = Box((0.0, 0.0), (2.0, 1.0), yaw=math.pi / 2)            # long side along y now
    assert b.gap(0.0, 2.0, 0.0) == pytest.approx(1.0)
    assert b.gap(2.0, 0.0, 0.0) == pytest.approx(1.5)
    assert b.gap(0.0, 0.0, 0.0) == pytest.approx(-0.5)           # inside: negative
    corner = b.corners()
    assert np.allclose(sorted(np.abs(corner[:, 0])), [0.5] * 4)


def test_bounds_gap():
    w = Bounds(0.0, 0.0, 10.0, 5.0)
    assert w.gap(1.0, 2.5, 0.2) == pytest.approx(0.8)
    assert w.gap(-1.0, 2.5, 0.2) < 0


def test_contacts_every_kind():
    r = NOISELESS
    bodies = [Body("a", r, 1.0, 1.0, 0.0), Body("b", r, 1.3, 1.0, 0.0),
              Body("c", r, 5.05, 5.0, 0.0), Body("d", r, 9.9, 8.0, 0.0)]
    found = {(c.a, c.b) for c in contacts(bodies, [Cylinder((5.5, 5.0), 0.5)],
                                          Bounds(0.0, 0.0, 10.0, 10.0))}
    assert found == {("a", "b"), ("c", "obstacle"), ("d", "wall")}


def test_rasterize_marks_the_obstacle():
    occ, origin = rasterize([Cylinder((1.0, 1.0), 0.3)], Bounds(0.0, 0.0, 2.0, 2.0), 0.1)
    assert occ.shape == (20, 20) and occ[10, 10] and not occ[0, 0]
