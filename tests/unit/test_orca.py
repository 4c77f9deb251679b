"""The ORCA planner: its (v, w) rule, its obstacle polygons, its staleness rules, and two AGVs
meeting head-on and crossing on the prior map (lockstep runs of the world's core)."""
import math

import numpy as np
import pytest
from lockstep_runs import arrival_times, cylinder, lockstep_run, min_clearance, scenario

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner import PlannerParams, make_planner
from agv_agent.planner.types import DRIVING, NeighbourState, PlanContext
from agv_agent.planner.holonomic import speed_within, track, unicycle_command
from agv_agent.planner.orca import neighbour_estimate
from agv_agent.planner.polygons import (
    bounds_polygon,
    occupancy_polygons,
    signed_area,
    table_polygons,
)
from agv_agent.planner.registry import FloorPlan
from agv_agent.robot import RobotParams
from agv_agent.obstacles import Box

ROBOT = RobotParams()


def test_the_unicycle_rule_keeps_every_limit_of_the_robot():
    rng = np.random.default_rng(7)
    robot = RobotParams(v_max=0.8, w_max=1.5, acc_v=1.0, acc_w=3.0)
    dt = 0.1
    for _ in range(2000):
        u = rng.uniform(-2.0, 2.0, 2)                    # even faster than the robot can go
        theta = rng.uniform(-math.pi, math.pi)
        v0, w0 = rng.uniform(0.0, 0.8), rng.uniform(-1.5, 1.5)
        v, w = unicycle_command(u, theta, v0, w0, robot, dt, 0.4)
        assert robot.v_min <= v <= robot.v_max and abs(w) <= robot.w_max
        assert abs(v - v0) <= robot.acc_v * dt + 1e-9 and abs(w - w0) <= robot.acc_w * dt + 1e-9
    # a whole tracked trajectory keeps them from step to step as well
    v0, w0 = 0.3, 0.0
    _, _, traj = track((0.0, 0.0, 0.0), (-0.5, 0.5), v0, w0, robot, dt, 0.4, 30)
    step = np.diff(np.vstack([[0.0, 0.0, 0.0], traj]), axis=0)
    speeds = np.hypot(step[:, 0], step[:, 1]) / dt
    assert np.all(speeds <= robot.v_max + 1e-9)
    assert np.all(np.abs(np.diff(speeds)) <= robot.acc_v * dt + 1e-9)
    assert np.all(np.abs(step[:, 2] / dt) <= robot.w_max + 1e-9)


def test_the_rule_turns_in_place_towards_a_velocity_behind_and_drives_one_ahead():
    v, w = unicycle_command((-0.5, 0.0), 0.0, 0.0, 0.0, ROBOT, 0.1, 0.4)
    assert v == 0.0 and w != 0.0                   # behind: turn first, no step sideways
    v, w = unicycle_command((0.5, 0.0), 0.0, 0.5, 0.0, ROBOT, 0.1, 0.4)
    assert v == pytest.approx(0.5) and w == pytest.approx(0.0)
    # 60 degrees off: the speed along the heading is u's projection onto it
    u = 0.6 * np.array([math.cos(1.0), math.sin(1.0)])
    v, _ = unicycle_command(u, 0.0, 0.3, 1.5, ROBOT, 0.1, 0.4)
    assert v == pytest.approx(0.6 * math.cos(1.0))     # 0.32: inside the window 0.2..0.4


def test_the_speed_along_the_heading_keeps_to_the_orca_half_planes():
    # one half-plane: x <= 0.2 (direction (0, 1) through (0.2, 0); permitted det <= 0)
    rows = [(0.0, 1.0, 0.0 * 0.0 - 1.0 * 0.2)]
    assert speed_within(rows, 0.0, 0.0, 0.8) == pytest.approx(0.2)
    assert speed_within(rows, math.pi / 2, 0.0, 0.8) == pytest.approx(0.8)   # along it: free
    assert speed_within(rows, math.pi / 3, 0.0, 0.8) == pytest.approx(0.4)   # 0.2 / cos 60
    # none keeps to x >= 0.5 and x <= 0.2: the least worst violation, in between
    rows2 = rows + [(0.0, -1.0, 0.5)]
    assert speed_within(rows2, 0.0, 0.0, 0.8) == pytest.approx(0.35)
    # a cap below the window's lowest speed (a fast AGV told to stop) is the hardest brake,
    # not an error: the in-process crossings suite crashed on it
    assert speed_within(rows2, 0.0, 0.5, 0.1) == pytest.approx(0.5)
    assert speed_within(rows2, 0.0, 0.5, math.nan) == pytest.approx(0.5)


def test_a_nan_velocity_from_rvo2_brakes_instead_of_crashing_the_agent():
    v, w = unicycle_command((math.nan, 0.3), 0.0, 0.6, 0.2, ROBOT, 0.1, 0.4,
                            lines=[(0.0, 1.0, 0.2, 0.0)])
    assert math.isfinite(v) and math.isfinite(w)
    assert v <= 0.6 and w == pytest.approx(0.0, abs=0.3)      # braking, not turning at random


def test_floor_plan_polygons_hold_the_obstacles_and_run_counter_clockwise():
    tables = [{"type": "cylinder", "center": [1.0, 2.0], "radius": 0.5},
              {"type": "box", "center": [4.0, 1.0], "size": [2.0, 0.4], "yaw": 0.3}]
    polys = table_polygons(tables, sides=12)
    assert all(signed_area(p) > 0 for p in polys)
    assert signed_area(bounds_polygon((-1, -1, 5, 5))) < 0       # the edge: outside is solid
    a = np.linspace(0, 2 * np.pi, 200)
    circle = np.stack([1.0 + 0.5 * np.cos(a), 2.0 + 0.5 * np.sin(a)], axis=1)
    assert _inside(polys[0], circle).all()                       # circumscribed: holds the disc
    box = Box((4.0, 1.0), (2.0, 0.4), 0.3)
    assert np.allclose(sorted(map(tuple, polys[1])), sorted(map(tuple, box.corners())))


def test_map_polygons_follow_the_occupied_cells_and_leave_a_walled_room_free():
    res = 0.1
    occ = np.zeros((60, 60), bool)
    occ[10:50, 10] = occ[10:50, 49] = occ[10, 10:50] = occ[49, 10:50] = True   # a room
    occ[30:33, 30:34] = True                                                   # a crate in it
    occ[5, 55] = True                                                          # one lone cell
    polys = occupancy_polygons(occ, (0.0, 0.0), res)
    outer = [p for p in polys if signed_area(p) > 0]
    holes = [p for p in polys if signed_area(p) < 0]
    assert len(outer) == 3 and len(holes) == 1
    # solid where an odd number of contours hold a point (crate: room, hole, crate = 3), free
    # where an even number (the room's floor: its outer contour and its hole); the contours
    # run through the boundary cells' centres, within a quarter cell (the simplification)
    rows, cols = np.nonzero(occ)
    centres = np.stack([(cols + 0.5) * res, (rows + 0.5) * res], axis=1)
    assert np.all(_solid(polys, centres) | (_edge_distance(polys, centres) <= 0.25 * res + 1e-9))
    lone = [p for p in polys if np.allclose(p.mean(axis=0), (5.55, 0.55))]
    assert len(lone) == 1 and abs(signed_area(lone[0])) == pytest.approx(res * res)
    assert not _solid(polys, np.array([[2.5, 2.5], [1.5, 4.0], [5.8, 1.0]])).any()


def _edge_distance(polys, pts):
    best = np.full(len(pts), np.inf)
    for p in polys:
        for a, b in zip(p, np.roll(p, -1, axis=0), strict=True):
            ab = b - a
            t = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
            best = np.minimum(best, np.hypot(*(pts - a - t[:, None] * ab).T))
    return best


def _solid(polys, pts):
    return sum(_inside(p, pts).astype(int) for p in polys) % 2 == 1


def _inside(poly, pts):
    """Even-odd point-in-polygon."""
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), bool)
    j = len(poly) - 1
    for i in range(len(poly)):
        xi, yi, xj, yj = poly[i, 0], poly[i, 1], poly[j, 0], poly[j, 1]
        cross = ((yi > y) != (yj > y)) & (x < (xj - xi) * (y - yi) / (yj - yi + 1e-300) + xi)
        inside ^= cross
        j = i
    return inside


def test_stale_neighbours_are_moved_on_then_grown_as_the_dwa_treats_them():
    nb = NeighbourState("b", (0.0, 0.0, 0.0), 0.5, 0.0, (0, 0, 0, 0), 0.2, 1, DRIVING,
                      (5.0, 0.0), age_s=0.4)
    x, y, vx, vy, r = neighbour_estimate(nb, stale_after_s=0.5, v_max=0.8)
    assert (x, y, vx, vy, r) == pytest.approx((0.2, 0.0, 0.5, 0.0, 0.2))
    old = NeighbourState("b", (0.0, 0.0, 0.0), 0.5, 0.0, (0, 0, 0, 0), 0.2, 1, DRIVING,
                       (5.0, 0.0), age_s=1.5)
    x, y, vx, vy, r = neighbour_estimate(old, stale_after_s=0.5, v_max=0.8)
    assert (x, vx, vy) == pytest.approx((0.25, 0.0, 0.0)) and r == pytest.approx(0.2 + 0.8)
    # past stale_forget_s the state counts for nothing: the plan is the one without it
    field = DistanceField.from_occupancy(np.zeros((80, 140), bool), (-1.0, -2.0), 0.05)
    ghost = NeighbourState("b", (1.0, 0.0, math.pi), 0.0, 0.0, (0, 0, 0, 0), 0.2, 1,
                           DRIVING, (0.0, 0.0), age_s=3.5)
    plans = []
    for nbs in ([], [ghost]):
        planner = make_planner("orca", PlannerParams(), ROBOT,
                               FloorPlan((-1.0, -2.0, 6.0, 2.0), (), "prior"))
        plans.append(planner.plan(PlanContext(
            pose=np.array([0.0, 0.0, 0.0]), v=0.3, w=0.0, goal=np.array([5.0, 0.0]),
            field=field, neighbours=nbs)))
    assert (plans[0].v, plans[0].w) == (plans[1].v, plans[1].w)


def _two_agvs(start_a, goal_a, start_b, goal_b, obstacles=(), **tables) -> dict:
    return scenario("two", obstacles, [(start_a, goal_a, 2), (start_b, goal_b, 1)], **tables)


def test_orca_passes_head_on_without_touching_on_the_prior_map():
    # face to face on one line between two pillars' rows: each must give way sideways
    s = lockstep_run(_two_agvs((1.0, 5.0), (9.0, 5.0), (9.0, 5.0), (1.0, 5.0),
                               [cylinder(5.0, 6.6, 0.5), cylinder(5.0, 3.4, 0.5)]), "orca")
    assert s["success"], s
    assert s["min_separation_m"] > 0.05 and min_clearance(s) > 0.0
    assert max(arrival_times(s).values()) < 20.0     # 8 m at 0.8 m/s plus the detour
    # and through the paper's corridor of pillars
    s = lockstep_run("paper-corridor", "orca")
    assert s["success"] and s["min_separation_m"] > 0.05, s


def test_orca_crosses_without_touching_on_the_prior_map():
    # perpendicular paths through one point, agv1 half a metre later there
    s = lockstep_run(_two_agvs((0.5, 5.0), (9.0, 5.0), (5.0, 1.0), (5.0, 9.0)), "orca")
    assert s["success"] and s["min_separation_m"] > 0.05, s
    assert max(arrival_times(s).values()) < 14.0
    s = lockstep_run("paper-crossroad", "orca")
    assert s["success"] and s["min_separation_m"] > 0.05 and min_clearance(s) > 0.0, s


def test_a_mirror_symmetric_crossing_stalls_orca_side_by_side_without_touching():
    """ORCA's known failure, named in docs/planner-plugins.md: arriving at a crossing at the
    same instant on mirror-image paths, both AGVs turn the same way off their lines and come
    to rest side by side, each one's half-plane holding the other. They keep their gap all
    the while. Without wheel slip and localisation noise, which can break the symmetry."""
    s = lockstep_run(_two_agvs((1.0, 5.0), (9.0, 5.0), (5.0, 1.0), (5.0, 9.0),
                               robot={"motion_noise": 0.0}, localisation={"rate_hz": 0.0}),
                     "orca")
    assert not s["collisions"] and s["min_separation_m"] > 0.05
    assert arrival_times(s) == {"agv1": None, "agv2": None}


def test_an_orca_run_is_the_same_whatever_ran_before_it_in_the_process():
    """Lockstep runs are deterministic, ORCA's too. One RVO2 simulator kept from cycle to
    cycle (its agents cleared) made the plans depend on the process's history: in an eval's
    worker the same crossing touched or did not, depending on the runs before it."""
    from world_sim.crossings import CASES

    cross, corridor = CASES["cross"][0](0), CASES["corridor"][0](3)
    first = lockstep_run(cross, "orca")
    lockstep_run(corridor, "orca")
    again = lockstep_run(cross, "orca")
    keys = ("makespan_s", "collisions", "min_separation_m", "agents")
    assert {k: first[k] for k in keys} == {k: again[k] for k in keys}
    assert first["success"] and not first["collisions"]
