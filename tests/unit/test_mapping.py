"""Depth codec, back-projection, the 3D log-odds map (eq 14), eq 15 and the CameraMapper."""
import math

import cv2
import numpy as np
import pytest

from agv_agent.depth_codec import decode_depth, encode_depth
from agv_agent.mapping.camera_mapper import CameraMapper, MapParams, grid_shape
from agv_agent.mapping.flatten import FlatGrid, band_keys, oblique_project
from agv_agent.mapping.grid import DistanceField
from agv_agent.mapping.occupancy3d import MapChange, OccupancyMap3D, logodds
from agv_agent.mapping.pinhole import backproject, camera_rotation
from world_sim.camera import CameraParams, DepthCamera, intrinsics
from agv_agent.obstacles import Bounds, Cylinder
from world_sim.geometry import obstacle_gap

BOUNDS = Bounds(-2.0, -2.0, 6.0, 6.0)
EMPTY = np.zeros((0, 3))


# ---- codec ---------------------------------------------------------------------------------
def test_depth_png_round_trip_is_lossless():
    img = np.random.default_rng(0).integers(0, 65535, (32, 64), dtype=np.uint16)
    out = decode_depth(encode_depth(img))
    assert out.dtype == np.uint16 and np.array_equal(out, img)


@pytest.mark.parametrize("bad", [b"", b"garbage", bytes(range(256)) * 4, "a string", None, 3,
                                 cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes(),
                                 cv2.imencode(".png", np.zeros((4, 4, 3), np.uint16))[1].tobytes(),
                                 encode_depth(np.ones((8, 8), np.uint16))[:40]])
def test_decode_never_raises_on_bad_data(bad):
    assert decode_depth(bad) is None


# ---- back-projection ----------------------------------------------------------------------
def test_backprojection_round_trip_of_known_points():
    p = CameraParams(width=40, height=30, pitch_deg=12.0)
    intr = intrinsics(p)
    pose = (1.0, -0.5, 0.7)
    rng = np.random.default_rng(1)
    # project random camera-frame points to pixels, write their z-depth, back-project
    u = rng.integers(0, p.width, 50)
    v = rng.integers(0, p.height, 50)
    z = rng.uniform(0.3, 2.4, 50)
    depth = np.zeros((p.height, p.width), np.uint16)
    depth[v, u] = np.round(z * 1000)
    zq = depth[v, u] / 1000.0
    cam = np.stack([(u - intr["cx"]) / intr["fx"] * zq, (v - intr["cy"]) / intr["fy"] * zq, zq], 1)
    expect = cam @ camera_rotation(pose[2], p.pitch_deg).T + [pose[0], pose[1], p.mount_height]
    origin, pts = backproject(depth, intr, pose)
    assert np.allclose(origin, [1.0, -0.5, 0.3])
    order = np.lexsort((u, v))                     # backproject returns row-major pixels
    keep = np.unique(v[order] * p.width + u[order], return_index=True)[1]
    assert len(pts) == len(keep)
    assert np.allclose(pts, expect[order][keep], atol=1e-9)


def test_backprojected_render_lies_on_the_surfaces():
    p = CameraParams(depth_noise=0.0, dropout=0.0)
    cyl = Cylinder((2.0, 0.3), 0.5, 1.0)
    pose = (0.0, 0.0, 0.1)
    depth = DepthCamera(p).render(pose, [cyl], BOUNDS)
    _, pts = backproject(depth, intrinsics(p), pose)
    on_floor = np.abs(pts[:, 2]) < 2e-3
    on_cyl = np.abs(cyl.gap(pts[:, 0], pts[:, 1], 0.0)) < 3e-3
    assert on_cyl.sum() > 100 and on_floor.sum() > 100
    assert np.all(on_floor | on_cyl)


# ---- 3D map (eq 14) -----------------------------------------------------------------------
def test_log_odds_update_and_clamping_use_octomap_values():
    m = OccupancyMap3D(0.1)
    p = np.array([[1.05, 0.05, 0.25]])
    key = m.key_of(p)
    assert np.isnan(m.log_odds(key)[0])                      # unknown (P = 0.5 prior)
    m.insert_rays([0.05, 0.05, 0.25], p, p)
    assert m.log_odds(key)[0] == pytest.approx(logodds(0.7), abs=1e-6)
    for _ in range(20):
        m.insert_rays([0.05, 0.05, 0.25], p, p)
    assert m.log_odds(key)[0] == pytest.approx(logodds(0.971), abs=1e-6)   # clamped
    behind = np.array([[2.05, 0.05, 0.25]])
    m.insert_rays([0.05, 0.05, 0.25], behind, EMPTY)                      # pass through
    assert m.log_odds(key)[0] == pytest.approx(logodds(0.971) + logodds(0.4), abs=1e-6)
    for _ in range(30):
        m.insert_rays([0.05, 0.05, 0.25], behind, EMPTY)
    assert m.log_odds(key)[0] == pytest.approx(logodds(0.1192), abs=1e-6)
    assert len(m.occupied_keys()) == 0


def test_a_voxel_hit_in_a_scan_is_not_cleared_by_that_scan():
    m = OccupancyMap3D(0.1)
    near = np.array([[1.05, 0.05, 0.25]])
    far = np.array([[2.05, 0.05, 0.25]])
    # one ray ends in the voxel, another passes through it
    m.insert_rays([0.05, 0.05, 0.25], np.concatenate([near, far]), near)
    assert m.log_odds(m.key_of(near))[0] == pytest.approx(logodds(0.7), abs=1e-6)
    assert m.log_odds(m.key_of([[0.55, 0.05, 0.25]]))[0] == pytest.approx(logodds(0.4), abs=1e-6)


def test_ray_traversal_matches_dense_sampling():
    m = OccupancyMap3D(0.1)
    rng = np.random.default_rng(2)
    s = rng.uniform(-1, 1, (60, 3))
    e = s + rng.uniform(-1, 1, (60, 3))

    def code(k):                                    # one int per key, for fast set algebra
        k = np.asarray(k) + 1000
        return (k[..., 0] * 4096 + k[..., 1]) * 4096 + k[..., 2]

    got = np.unique(code(m.ray_keys(s, e)))
    t = np.linspace(0.0, 1.0, 100001)[None, :, None]  # fine enough for the corners a ray clips
    dense = np.unique(code(np.floor((s[:, None] + t * (e - s)[:, None]) / 0.1).astype(np.int64)))
    assert np.array_equal(got, dense)


def test_the_stored_box_crops_rays_even_from_outside_it():
    # only z >= 0.5 is stored; the ray starts below, at the camera, and climbs into the box
    m = OccupancyMap3D(0.1, key_min=(-100, -100, 5), key_max=(100, 100, 20))
    s, e = np.array([0.01, 0.02, 0.3]), np.array([[2.03, 0.41, 0.93]])
    m.insert_rays(s, e, e)
    t = np.linspace(0.0, 1.0, 100001)[:, None]
    dense = set(map(tuple, np.floor((s + t * (e[0] - s)) / 0.1).astype(int).tolist()))
    assert set(map(tuple, m.known_keys().tolist())) == {k for k in dense if k[2] >= 5}
    assert set(map(tuple, m.occupied_keys().tolist())) == {(20, 4, 9)}
    m.insert_rays(s, np.array([[1.0, 0.0, 0.1]]), EMPTY)        # never enters the box
    assert len(m.known_keys()) == len({k for k in dense if k[2] >= 5})


def test_memory_grows_with_observed_volume_not_world_area():
    p = CameraParams(depth_noise=0.0, dropout=0.0)
    cam = DepthCamera(p)
    obstacles = [Cylinder((2.0, 0.0), 0.5, 1.0)]
    counts = []
    for bounds in (BOUNDS, Bounds(-500.0, -500.0, 500.0, 500.0)):
        depth = cam.render((0.0, 0.0, 0.0), obstacles, bounds)
        mapper = CameraMapper(MapParams(field_resolution=0.5), bounds)
        mapper.update(depth, cam.intrinsics, (0.0, 0.0, 0.0))
        counts.append(mapper.map.n_blocks)
    assert counts[0] == counts[1] <= 40          # ~0.8 m blocks around a 2.5 m view


# ---- eq 15 -----------------------------------------------------------------------------------
def test_oblique_projection_values():
    p = np.array([[1.0, 2.0, 0.5], [-1.0, 0.0, 0.2]])
    assert np.allclose(oblique_project(p, 90.0, 37.0), p[:, :2])          # orthogonal
    assert np.allclose(oblique_project(p, 45.0, 0.0), [[0.5, 2.0], [-1.2, 0.0]])
    assert np.allclose(oblique_project(p, 45.0, 90.0), [[1.0, 1.5], [-1.0, -0.2]])
    # sigma1 = 60, sigma2 = 30: L = z cot 60
    L = 0.5 / math.tan(math.radians(60.0))
    assert np.allclose(oblique_project(p[:1], 60.0, 30.0),
                       [[1.0 - L * math.cos(math.radians(30)),
                         2.0 - L * math.sin(math.radians(30))]])


def test_flat_grid_projects_band_voxels_onto_known_cells():
    assert band_keys(0.1, 0.1, 0.5) == (1, 4)
    keys = np.array([[10, 20, 2],       # centre (1.05, 2.05, 0.25): in the band
                     [30, 30, 0],       # floor voxel: below the band
                     [40, 40, 7]])      # 0.75 m: above the band
    change = MapChange(keys, np.zeros((0, 3), int), keys)
    ortho = FlatGrid((0.0, 0.0), (50, 50), 0.1, 0.1, (0.1, 0.5), 90.0, 0.0)
    assert ortho.apply(change) == (True, True)
    assert list(zip(*np.nonzero(ortho.occupied()), strict=True)) == [(20, 10)]
    oblique = FlatGrid((0.0, 0.0), (50, 50), 0.1, 0.1, (0.1, 0.5), 60.0, 0.0)
    oblique.apply(change)                # x' = 1.05 - 0.25 cot 60 = 0.906 -> column 9
    assert list(zip(*np.nonzero(oblique.occupied()), strict=True)) == [(20, 9)]
    # finer cells: the voxel's 0.1 m square covers 2 x 2 cells of 0.05 m
    fine = FlatGrid((0.0, 0.0), (100, 100), 0.05, 0.1, (0.1, 0.5), 90.0, 0.0)
    fine.apply(change)
    assert sorted(zip(*np.nonzero(fine.occupied()), strict=True)) == \
        [(40, 20), (40, 21), (41, 20), (41, 21)]
    # an occupied voxel going free removes it again
    assert fine.apply(MapChange(np.zeros((0, 3), int), keys[:1], np.zeros((0, 3), int))) \
        == (True, False)
    assert not fine.occupied().any()
    assert fine.occupied(unknown_is_occupied=True).sum() == 100 * 100 - 4


def test_oblique_projection_along_y():
    g = FlatGrid((0.0, 0.0), (50, 50), 0.1, 0.1, (0.1, 0.5), 60.0, 90.0)
    keys = np.array([[10, 20, 3]])       # centre (1.05, 2.05, 0.35): y' = 2.05 - 0.202 -> row 18
    g.apply(MapChange(keys, np.zeros((0, 3), int), keys))
    assert list(zip(*np.nonzero(g.occupied()), strict=True)) == [(18, 10)]


# ---- the pipeline ----------------------------------------------------------------------------
def drive(mapper, cam, obstacles, poses, others=None, neighbours=None, seed=0):
    rng = np.random.default_rng(seed)
    for pose in poses:
        depth = decode_depth(encode_depth(cam.render(pose, obstacles, BOUNDS, others, rng)))
        assert mapper.update(depth, cam.intrinsics, pose, neighbours)


def test_mapper_sees_an_obstacle_and_only_real_obstacles():
    cam = DepthCamera(CameraParams())
    obstacles = [Cylinder((2.0, 0.0), 0.5, 1.0), Cylinder((1.5, 1.5), 0.3, 0.3)]
    mapper = CameraMapper(MapParams(), BOUNDS)
    poses = [(x, 0.0, 0.3 * math.sin(x)) for x in np.linspace(-1.0, 0.5, 10)]
    drive(mapper, cam, obstacles, poses)
    occ = mapper.occupancy()
    assert occ.shape == grid_shape(BOUNDS, 0.05)
    r, c = np.nonzero(occ)
    x, y = BOUNDS.xmin + (c + 0.5) * 0.05, BOUNDS.ymin + (r + 0.5) * 0.05
    gaps = np.minimum(obstacle_gap(obstacles, x, y, 0.0), BOUNDS.gap(x, y, 0.0))
    assert np.all(gaps < 0.1)                    # every occupied cell is on an obstacle/wall
    assert (obstacles[0].gap(x, y, 0.0) < 0.1).sum() > 20
    f = mapper.field()
    assert f is mapper.field()                   # cached until the next update
    d = float(f.distance_at(np.array([1.0]), np.array([0.0]))[0])
    assert 0.35 < d < 0.6                        # ~0.5 m from the cylinder's face


def test_ghost_of_a_moving_agv_is_cleared_after_it_left():
    cam = DepthCamera(CameraParams())
    mapper = CameraMapper(MapParams(), BOUNDS)
    pose = (0.0, 0.0, 0.0)
    other = np.array([[1.2, 0.0, 0.2, 0.4]])
    drive(mapper, cam, [], [pose] * 3, others=other)        # radio lost: no masking
    x = np.array([1.2 - 0.2])
    assert mapper.field().distance_at(x, np.array([0.0]))[0] < 0.06     # the ghost is there
    assert mapper.occupancy().sum() > 10
    # it moved away: 3 hits (L = 2.54) need 7 misses of -0.405 to fall below P = 0.5
    drive(mapper, cam, [], [pose] * 6, others=np.array([[1.2, 3.5, 0.2, 0.4]]))
    assert mapper.occupancy().sum() > 0
    drive(mapper, cam, [], [pose] * 1, others=np.array([[1.2, 3.5, 0.2, 0.4]]))
    assert mapper.occupancy().sum() == 0
    assert mapper.field().distance_at(x, np.array([0.0]))[0] > 1.0


def test_neighbour_masking_leaves_no_ghost():
    cam = DepthCamera(CameraParams())
    mapper = CameraMapper(MapParams(), BOUNDS)
    other = np.array([[1.2, 0.0, 0.2, 0.4]])
    drive(mapper, cam, [Cylinder((2.5, 0.8), 0.3, 1.0)], [(0.0, 0.0, 0.0)] * 3, others=other,
          neighbours=np.array([[1.2, 0.0, 0.2]]))
    occ = mapper.occupancy()
    r, c = np.nonzero(occ)
    x, y = BOUNDS.xmin + (c + 0.5) * 0.05, BOUNDS.ymin + (r + 0.5) * 0.05
    assert len(r) > 0 and np.all(np.hypot(x - 1.2, y) > 0.4)   # the cylinder, not the AGV
    assert mapper.masked_points > 0


def test_bad_frames_are_refused_and_counted():
    cam = DepthCamera(CameraParams())
    mapper = CameraMapper(MapParams(), BOUNDS)
    good = cam.render((0.0, 0.0, 0.0), [], BOUNDS)
    assert not mapper.update(good[:, :10], cam.intrinsics, (0.0, 0.0, 0.0))
    assert not mapper.update(good, {**cam.intrinsics, "fx": float("nan")}, (0.0, 0.0, 0.0))
    assert not mapper.update(good, {"fx": 1.0}, (0.0, 0.0, 0.0))
    assert not mapper.update(good, cam.intrinsics, (0.0, float("inf"), 0.0))
    assert not mapper.update(good, cam.intrinsics, (0.0, 0.0))
    assert mapper.rejected == 5 and mapper.frames == 0


def test_prior_map_is_merged_and_params_validate():
    shape = grid_shape(BOUNDS, 0.05)
    prior = np.zeros(shape, bool)
    prior[10, 10] = True
    mapper = CameraMapper(MapParams(), BOUNDS, prior_occupied=prior)
    assert mapper.field().occupied[10, 10]
    with pytest.raises(ValueError):
        CameraMapper(MapParams(), BOUNDS, prior_occupied=np.zeros((3, 3), bool))
    with pytest.raises(ValueError):
        MapParams(unknown_policy="maybe")
    with pytest.raises(ValueError):
        MapParams(band_min=0.6, band_max=0.5)


def test_windowed_field_update_equals_a_full_rebuild():
    cam = DepthCamera(CameraParams())
    obstacles = [Cylinder((2.0, 0.0), 0.5, 1.0), Cylinder((0.5, 2.5), 0.3, 0.6)]
    mapper = CameraMapper(MapParams(field_max_distance=1.0), BOUNDS)
    rng = np.random.default_rng(4)
    full = None
    for k in range(12):
        pose = (-1.0 + 0.15 * k, 0.1 * k, 0.25 * k)
        others = np.array([[pose[0] + 1.0, pose[1] + 0.2 * (k % 3), 0.2, 0.4]])  # ghosts come
        depth = cam.render(pose, obstacles, BOUNDS, others, rng)             # and go
        mapper.update(depth, cam.intrinsics, pose)
        f = mapper.field()
        full = DistanceField.from_occupancy(mapper.occupancy(), f.origin, f.resolution)
        assert np.array_equal(f.occupied, full.occupied)
        assert np.allclose(f.dist, np.minimum(full.dist, 1.0), atol=1e-5)
    assert full.occupied.sum() > 50 and (full.dist > 1.0).any()


def test_a_segment_across_a_wall_one_cell_thick_meets_it_wherever_it_crosses():
    # a diagonal wall as the camera maps it: an 8-connected chain of single cells, through
    # whose touching corners the field's samples (0 only at cell centres) slip
    occ = np.zeros((40, 40), bool)
    occ[np.arange(40), np.arange(40)] = True
    f = DistanceField.from_occupancy(occ, (0.0, 0.0), 0.05)
    assert f.occupied_on_segment((1.5, 0.5), (0.5, 1.5))         # across the chain
    assert f.occupied_on_segment((0.52, 0.48), (0.48, 0.52))     # through a touching corner
    assert not f.occupied_on_segment((0.6, 0.2), (1.8, 1.4))     # beside it, parallel
    assert not f.occupied_on_segment((0.3, 0.1), (0.3, 0.1))     # one free point


def test_unknown_policy_occupied_blocks_unseen_ground_only():
    cam = DepthCamera(CameraParams(dropout=0.0))
    mapper = CameraMapper(MapParams(unknown_policy="occupied"), BOUNDS)
    drive(mapper, cam, [], [(0.0, 0.0, 0.0)] * 2)
    f = mapper.field()
    seen = f.occupied[mapper.flat.known_count > 0]
    assert seen.size > 500 and not seen.any()          # the observed floor band is free
    assert f.occupied[f.cell_of(-1.0, 0.0)]            # behind the camera: unknown, blocked
    assert not f.occupied[f.cell_of(1.5, 0.0)]         # ahead: seen free


def test_a_scan_updates_exactly_the_voxels_its_rays_cross_and_its_hits_fall_in():
    """insert_rays (compiled, raycast.py) against the set arithmetic it implements: every
    voxel a ray crosses gets one miss, every voxel a hit falls in one hit and no miss."""
    rng = np.random.default_rng(5)
    m = OccupancyMap3D(0.1, key_min=(-40, -40, 0), key_max=(40, 40, 9))
    expected: dict = {}
    for _ in range(4):
        origin = rng.uniform(-0.5, 0.5, 3) + [0, 0, 0.4]
        ends = origin + rng.uniform(-2.5, 2.5, (200, 3))
        hits = ends[:120]
        ch = m.insert_rays(origin, ends, hits)
        crossed = {tuple(k) for k in m.ray_keys(origin, ends).tolist()
                   if all(-40 <= k[i] <= 40 for i in range(2)) and 0 <= k[2] <= 9}
        hit = {tuple(k) for k in m.key_of(hits).tolist()
               if all(-40 <= k[i] <= 40 for i in range(2)) and 0 <= k[2] <= 9}
        was_known = set(expected)
        for k in crossed - hit:
            expected[k] = min(max(expected.get(k, 0.0) + logodds(0.4), logodds(0.1192)),
                              logodds(0.971))
        for k in hit:
            expected[k] = min(expected.get(k, 0.0) + logodds(0.7), logodds(0.971))
        assert {tuple(k) for k in ch.became_known.tolist()} == set(expected) - was_known
    keys = np.array(sorted(expected))
    assert set(map(tuple, m.known_keys().tolist())) == set(expected)
    assert np.allclose(m.log_odds(keys), [expected[tuple(k)] for k in keys.tolist()], atol=1e-5)
