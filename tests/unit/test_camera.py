"""The world's depth camera against hand-computed depths."""
import math

import numpy as np
import pytest

from world_sim.camera import CameraParams, DepthCamera, intrinsics, render_depth
from agv_agent.obstacles import Bounds, Box, Cylinder

BIG = Bounds(-50.0, -50.0, 50.0, 50.0)


def ideal(**kw):
    """An odd-sized, noiseless camera: the centre pixel looks exactly along the optical axis."""
    base = {"width": 11, "height": 9, "hfov_deg": 60.0, "vfov_deg": 40.0, "range_max": 20.0,
            "range_min": 0.05, "mount_height": 0.3, "pitch_deg": 0.0, "depth_noise": 0.0,
            "dropout": 0.0}
    base.update(kw)
    return CameraParams(**base)


def centre(depth):
    return int(depth[depth.shape[0] // 2, depth.shape[1] // 2])


def test_wall_straight_ahead_reads_its_distance_in_every_pixel_above_the_floor():
    p = ideal()
    d = render_depth(p, (0.0, 0.0, 0.0), [], Bounds(-5.0, -5.0, 3.0, 5.0))
    intr = intrinsics(p)
    for v in range(p.height):
        yn = (v - intr["cy"]) / intr["fy"]             # > 0 looks down
        floor = 0.3 / yn if yn > 0 else math.inf      # z-depth where the ray meets z = 0
        expect = min(3.0, floor)
        assert np.all(np.abs(d[v].astype(float) - 1000 * expect) <= 1.0), (v, d[v], expect)


def test_wall_when_facing_another_direction():
    d = render_depth(ideal(), (1.0, 1.0, math.pi / 2), [], Bounds(-5.0, -5.0, 5.0, 4.0))
    assert centre(d) == 3000


def test_cylinder_centre_and_off_axis_pixels():
    p = ideal()
    cyl = Cylinder((2.0, 0.0), 0.5, 1.0)
    d = render_depth(p, (0.0, 0.0, 0.0), [cyl], BIG)
    assert centre(d) == 1500
    intr = intrinsics(p)
    row = p.height // 2
    for u in range(p.width):
        xn = (u - intr["cx"]) / intr["fx"]            # camera x is right = world -y
        # ray (1, -xn) * t hits the circle (x - 2)^2 + y^2 = 0.25 at the smaller root
        a, b, c = 1 + xn * xn, -4.0, 4.0 - 0.25
        disc = b * b - 4 * a * c
        if disc < 0:
            assert d[row, u] == 0                     # nothing else in range at camera height
            continue
        t = (-b - math.sqrt(disc)) / (2 * a)
        assert abs(int(d[row, u]) - 1000 * t) <= 1.0


def test_floor_seen_by_a_pitched_camera():
    d = render_depth(ideal(pitch_deg=30.0), (0.0, 0.0, 0.7), [], BIG)
    assert centre(d) == 600                            # 0.3 / sin(30 deg)


def test_box_front_face_rotated_corner_and_finite_height():
    p = ideal()
    box = Box((2.0, 0.0), (1.0, 1.0), 0.0, 1.0)
    assert centre(render_depth(p, (0.0, 0.0, 0.0), [box], BIG)) == 1500
    rotated = Box((2.0, 0.0), (1.0, 1.0), math.pi / 4, 1.0)
    assert centre(render_depth(p, (0.0, 0.0, 0.0), [rotated], BIG)) == round(
        1000 * (2.0 - math.sqrt(0.5)))
    low = Box((2.0, 0.0), (1.0, 1.0), 0.0, 0.2)       # below the camera: the axis passes over
    d = render_depth(p, (0.0, 0.0, 0.0), [low], BIG)
    assert centre(d) == 0
    # a ray that looks down onto the low box hits its top face at z = 0.2
    pd = ideal(pitch_deg=3.0)
    t = 0.1 / math.sin(math.radians(3.0))              # z-depth of the centre ray at z = 0.2
    assert 1.5 < t * math.cos(math.radians(3.0)) < 2.5
    assert centre(render_depth(pd, (0.0, 0.0, 0.0), [low], BIG)) == round(1000 * t)


def test_other_agvs_are_short_cylinders():
    p = ideal(pitch_deg=0.0)
    others = np.array([[2.0, 0.0, 0.2, 0.5]])
    assert centre(render_depth(p, (0.0, 0.0, 0.0), [], BIG, others)) == 1800
    short = np.array([[2.0, 0.0, 0.2, 0.2]])          # lower than the camera: not on the axis
    assert centre(render_depth(p, (0.0, 0.0, 0.0), [], BIG, short)) == 0


def test_range_gate_noise_and_dropout():
    p = ideal(range_max=2.5)
    assert centre(render_depth(p, (0.0, 0.0, 0.0), [], Bounds(-5.0, -5.0, 3.0, 5.0))) == 0
    noisy = ideal(width=64, height=32, depth_noise=0.01, dropout=0.1, range_max=10.0)
    cam = DepthCamera(noisy)
    wall = Bounds(-5.0, -5.0, 2.0, 50.0)
    frames = np.stack([cam.render((0.0, 0.0, 0.0), [], wall, rng=np.random.default_rng(s))
                       for s in range(20)]).astype(float)
    top = frames[:, :8, 20:44]                         # pixels on the wall, above the floor
    valid = top > 0
    assert 0.05 < 1.0 - valid.mean() < 0.15            # dropout ~ 10 %
    assert abs(top[valid].mean() - 2000.0) < 3.0       # unbiased
    assert 20.0 < top[valid].std() < 60.0              # sigma = k d^2 = 40 mm
    again = cam.render((0.0, 0.0, 0.0), [], wall, rng=np.random.default_rng(3))
    assert np.array_equal(again, frames[3])            # seeded


def test_output_type_and_params_validation():
    d = render_depth(CameraParams(), (0.0, 0.0, 0.0), [], BIG)
    assert d.dtype == np.uint16 and d.shape == (32, 64)
    with pytest.raises(ValueError):
        CameraParams(range_min=3.0, range_max=2.5)
    with pytest.raises(ValueError):
        CameraParams(dropout=1.5)
