"""Cross-check of the 3D log-odds map against the reference OctoMap (package octomap-python)."""
import numpy as np
import pytest

from agv_agent.mapping.occupancy3d import OccupancyMap3D
from agv_agent.mapping.pinhole import backproject
from world_sim.camera import CameraParams, DepthCamera
from agv_agent.obstacles import Bounds, Box, Cylinder

octomap = pytest.importorskip("octomap")

RES = 0.1


def leaf_voxels(tree, occupied_only):
    """Finest-level keys of the tree's leaves (pruned leaves expanded), with their log-odds."""
    out = {}
    for leaf in tree.begin_leafs():
        if occupied_only and not tree.isNodeOccupied(leaf):
            continue
        c, size = np.array(leaf.getCoordinate()), leaf.getSize()
        n = round(size / RES)
        lo = np.floor((c - size / 2) / RES + 0.5).astype(int)
        for i in range(n):
            for j in range(n):
                for k in range(n):
                    out[(lo[0] + i, lo[1] + j, lo[2] + k)] = leaf.getValue()   # log-odds
    return out


def scans():
    obstacles = [Cylinder((2.0, 0.3), 0.5, 1.0), Cylinder((1.5, -1.0), 0.3, 0.4),
                 Box((3.0, -0.5), (0.4, 1.2), 0.4, 0.6)]
    cam = DepthCamera(CameraParams())
    rng = np.random.default_rng(0)
    for i in range(12):
        pose = (0.1 * i, 0.05 * i, 0.06 * i - 0.3)
        # a passing AGV in the first frames: its voxels must be cleared the same way later
        others = np.array([[1.2, 0.2 + 0.15 * i, 0.2, 0.4]])
        depth = cam.render(pose, obstacles, Bounds(-2.0, -2.0, 6.0, 6.0), others, rng)
        yield backproject(depth, cam.intrinsics, pose)


def test_same_scans_give_the_same_occupied_voxels_as_octomap():
    tree = octomap.OcTree(RES)     # OctoMap defaults: hit 0.7, miss 0.4, clamp 0.1192/0.971
    mine = OccupancyMap3D(RES)
    assert tree.getProbHit() == pytest.approx(0.7) and tree.getProbMiss() == pytest.approx(0.4)
    for origin, points in scans():
        tree.insertPointCloud(points, origin, maxrange=-1.0, lazy_eval=False, discretize=False)
        mine.insert_rays(origin, points, points)

    ref = set(leaf_voxels(tree, occupied_only=True))
    got = set(map(tuple, mine.occupied_keys().tolist()))
    jaccard = len(ref & got) / len(ref | got)
    assert len(ref) > 500
    assert jaccard >= 0.97, jaccard

    # beyond the sets: the log-odds of every observed voxel agree
    ref_all = leaf_voxels(tree, occupied_only=False)
    keys = np.array(list(ref_all))
    ours = mine.log_odds(keys)
    theirs = np.array([ref_all[k] for k in map(tuple, keys.tolist())], np.float32)
    seen = ~np.isnan(ours)
    assert seen.mean() > 0.99          # same free-space traversal
    assert np.mean(np.abs(ours[seen] - theirs[seen]) < 1e-4) > 0.99


def test_default_parameters_are_octomaps():
    tree = octomap.OcTree(RES)
    mine = OccupancyMap3D(RES)
    assert float(mine.l_hit) == pytest.approx(tree.getProbHitLog(), abs=1e-6)
    assert float(mine.l_miss) == pytest.approx(tree.getProbMissLog(), abs=1e-6)
    assert float(mine.l_min) == pytest.approx(tree.getClampingThresMinLog(), abs=1e-4)
    assert float(mine.l_max) == pytest.approx(tree.getClampingThresMaxLog(), abs=1e-4)
    assert float(mine.l_occ) == pytest.approx(tree.getOccupancyThresLog(), abs=1e-6)
