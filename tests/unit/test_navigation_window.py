"""The navigation function's window: on a floor larger than `window` the fine
cost-to-go covers only a window round the AGV, seeded by a coarse grid of the whole floor."""
from __future__ import annotations

import math

import numpy as np
import pytest

from agv_agent.mapping.grid import DistanceField
from agv_agent.params import ParamError, from_table
from agv_agent.planner import PlannerParams
from agv_agent.planner.navigation import NavigationFunction
from agv_agent.obstacles import Bounds
from world_sim.geometry import rasterize
from world_sim.scenario import obstacles_from_tables
from world_sim.warehouse import warehouse


def floor_of(scenario: dict) -> DistanceField:
    bounds = Bounds(*scenario["world"]["bounds"])
    occ, origin = rasterize(obstacles_from_tables(scenario["obstacles"]), bounds, 0.05)
    return DistanceField.from_occupancy(occ, origin, 0.05)


def nav(window: float) -> NavigationFunction:
    return NavigationFunction(0.2, clearance=0.1, sight_margin=0.05, window=window)


def free_poses(field: DistanceField, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    h, w = field.dist.shape
    out = []
    while len(out) < n:
        r, c = int(rng.integers(10, h - 10)), int(rng.integers(10, w - 10))
        if field.dist[r, c] > 0.35:
            out.append(np.array([field.origin[0] + (c + 0.5) * 0.05,
                                 field.origin[1] + (r + 0.5) * 0.05, 0.0]))
    return out


def test_a_floor_within_the_window_is_searched_whole_as_before():
    occ = np.zeros((240, 240), bool)          # 12 x 12 m, one rack across the middle
    occ[100:120, 40:200] = True
    fld = DistanceField.from_occupancy(occ, (0.0, 0.0), 0.05)
    a, b = nav(0.0), nav(14.0)
    pose = np.array([6.0, 2.0, 0.0])
    for n in (a, b):
        n.update(fld, (6.0, 10.0), 0.0, None, pose)
    assert not b.windowed
    assert np.array_equal(a.cost, b.cost) and np.array_equal(a.carrot(pose), b.carrot(pose))


def test_on_a_big_floor_the_grid_is_the_window_and_the_path_as_good_as_the_whole_floors():
    sc = warehouse(32, 0)                      # 21 x 40 m
    fld = floor_of(sc)
    goals = [a["goal"] for a in sc["agents"]]
    regrets = []
    for i, pose in enumerate(free_poses(fld, 24, seed=3)):
        goal = goals[i % len(goals)]
        whole, win = nav(0.0), nav(14.0)
        whole.update(fld, goal, 0.0, None, pose)
        win.update(fld, goal, 0.0, None, pose)
        assert win.windowed and win.cost.shape == (140, 140)      # not the floor's 404 x 210
        cw, cv = whole.carrot(pose), win.carrot(pose)
        assert cw is not None and cv is not None
        # what following the window's carrot costs, on the whole floor's exact cost-to-go
        via = whole.cost[whole.cell(cv)] + math.hypot(cv[0] - pose[0], cv[1] - pose[1])
        regrets.append(via - whole.cost[whole.cell(pose)])
    # where the two differ they are near-ties (round a rack block one way or the other)
    assert max(regrets) < 0.2, regrets


def test_the_window_moves_with_the_agv_before_its_path_is_cut_off():
    sc = warehouse(32, 0)
    fld = floor_of(sc)
    n = nav(14.0)
    start, goal = np.array([1.0, 2.0, 0.0]), (20.0, 38.0)
    n.update(fld, goal, 0.0, None, start)
    box, built = n.box, n.built_at
    n.update(fld, goal, 0.1, None, start + [1.0, 1.0, 0.0])   # well inside: kept
    assert n.box == box and n.built_at == built
    near = np.array([1.0, box[1] * 0.1 - 3.0, 0.0])           # 3 m below the window's top
    n.update(fld, goal, 0.2, None, near)                      # within refresh_s, same map
    assert n.box != box and n.box[0] > box[0]
    r, c = n.cell(near)
    assert np.isfinite(n.cost[r, c]) and n.carrot(near) is not None


def test_an_agv_cut_off_from_the_window_border_searches_the_whole_floor():
    sc = warehouse(32, 0)
    sc["obstacles"].append({"type": "box", "center": [10.5, 30.0], "size": [21.0, 0.6],
                            "height": 2.0})           # a wall across the floor: goal sealed off
    fld = floor_of(sc)
    n = nav(14.0)
    pose = np.array([3.0, 3.0, 0.0])
    n.update(fld, (10.0, 38.0), 0.0, None, pose)
    assert n.windowed
    assert n.carrot(pose) is None and not n.windowed   # the whole floor agrees: no way


def test_a_single_lane_through_the_window_border_leads_on():
    # a rack wall at x = 13.5-14.5 m, on the window's right border (the window is x 0-14 m for
    # an AGV at x = 3), with a 0.8 m lane through it: with radius 0.2 + clearance 0.1 only a
    # 0.2 m band of the lane is free, which the coarse 0.4 m grid must not close
    occ = np.zeros((120, 600), bool)         # 30 x 6 m
    occ[:, 270:290] = True
    lane = occ.copy()
    lane[52:68, 270:290] = False             # y 2.6-3.4 m
    pose, goal = np.array([3.0, 1.0, 0.0]), (27.0, 3.0)
    n = nav(14.0)
    n.update(DistanceField.from_occupancy(lane, (0.0, 0.0), 0.05), goal, 0.0, None, pose)
    assert n.windowed and n.box[3] * 0.1 == pytest.approx(14.0)
    c = n.carrot(pose)
    assert c is not None and c[0] > pose[0] + 2.0 and n.windowed   # on its way to the lane
    sealed = nav(14.0)
    sealed.update(DistanceField.from_occupancy(occ, (0.0, 0.0), 0.05), goal, 0.0, None, pose)
    assert sealed.carrot(pose) is None


def test_the_coarse_grid_does_not_see_through_a_thin_wall():
    """A camera map holds only the surfaces the camera saw: a rack is a one-cell wall with
    unknown (free) space behind it. Blocks open on both sides must not be joined through it,
    or the window's border seeds promise a way through and the AGV heads for a dead end."""
    occ = np.zeros((120, 600), bool)         # 30 x 6 m
    occ[64, 20:] = True                      # a wall at y = 3.2 m (a block edge), open at x < 1 m
    fld = DistanceField.from_occupancy(occ, (0.0, 0.0), 0.05)
    pose, goal = np.array([5.0, 1.5, 0.0]), (27.0, 4.5)
    n = nav(14.0)
    n.update(fld, goal, 0.0, None, pose)
    assert n.windowed
    c = n.carrot(pose)
    assert c is not None and c[0] < pose[0] - 1.0      # back to the gap, not on to x = 14
    whole = nav(0.0)
    whole.update(fld, goal, 0.0, None, pose)
    assert whole.carrot(pose)[0] < pose[0] - 1.0      # as the whole floor's search says


def test_bad_window_parameters_name_the_key():
    with pytest.raises(ParamError, match="planner"):
        from_table(PlannerParams, {"nav_window": -1.0}, "planner")
    with pytest.raises(ParamError, match="planner"):
        from_table(PlannerParams, {"nav_coarse_resolution": 0.0}, "planner")


def test_bench_nav_prints_a_row_per_floor():
    import argparse
    import json

    from agv_tools.bench import nav as bench_nav

    out = bench_nav.run(argparse.Namespace(agents="16", poses=4, seed=0))
    json.dumps(out)
    (row,) = out["rows"]
    assert row["agents"] == 16 and row["floor_m"] == [21.0, 21.2] and row["poses"] == 4
    assert row["whole_ms_p50"] > 0 and row["window_ms_p50"] > 0
    assert row["window_kept_coarse_ms_p50"] > 0 and row["regret_m_max"] < 0.2
