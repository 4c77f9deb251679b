"""Benchmark: the navigation cost-to-go on warehouse floors, whole floor against the window.

`agv-fleet bench nav [--agents 16,32] [--poses 48]` prints JSON, one row per floor: the median
time of a build + first carrot searching the whole floor, with the window (coarse grid
included, as at its every fifth refresh) and with the window alone (coarse grid kept), and the
regret of the window's carrot: how much longer the whole floor's exact cost-to-go says the way
through it is than the best way [m]. Prior maps (the floor plan), random free poses, each AGV's
own goal; one core, this process.
"""
from __future__ import annotations

import math
import time

import numpy as np

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner import PlannerParams
from agv_agent.planner.navigation import NavigationFunction
from agv_agent.robot import RobotParams
from agv_agent.obstacles import Bounds
from world_sim.geometry import rasterize
from world_sim.scenario import obstacles_from_tables
from world_sim.warehouse import warehouse


def add_arguments(parser) -> None:
    parser.add_argument("--agents", default="16,32", help="warehouse sizes (floors) to time")
    parser.add_argument("--poses", type=int, default=48, help="poses timed per floor")
    parser.add_argument("--seed", type=int, default=0)


def _timed(nav: NavigationFunction, field, goal, pose) -> tuple[float, np.ndarray | None]:
    t0 = time.perf_counter()
    nav.update(field, goal, 0.0, None, pose)
    carrot = nav.carrot(pose)
    return (time.perf_counter() - t0) * 1e3, carrot


def floor_row(n: int, poses: int, seed: int) -> dict:
    sc = warehouse(n, seed)
    bounds = Bounds(*sc["world"]["bounds"])
    occ, origin = rasterize(obstacles_from_tables(sc["obstacles"]), bounds, 0.05)
    field = DistanceField.from_occupancy(occ, origin, 0.05)
    params, radius = PlannerParams(), RobotParams().radius
    rng = np.random.default_rng([seed, n])
    h, w = field.dist.shape
    whole_ms, window_ms, kept_ms, regret = [], [], [], []
    while len(whole_ms) < poses:
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        if field.dist[r, c] <= radius + params.nav_clearance + 0.05:
            continue
        pose = np.array([origin[0] + (c + 0.5) * 0.05, origin[1] + (r + 0.5) * 0.05, 0.0])
        goal = tuple(sc["agents"][len(whole_ms) % len(sc["agents"])]["goal"])
        whole = NavigationFunction.from_params(params, radius, window=0.0)
        win = NavigationFunction.from_params(params, radius)
        ms, best = _timed(whole, field, goal, pose)
        whole_ms.append(ms)
        ms, carrot = _timed(win, field, goal, pose)
        window_ms.append(ms)
        # the next refresh, for a new map (a new field object), keeps the coarse grid
        newer = DistanceField(field.origin, field.resolution, field.dist, field.occupied)
        t0 = time.perf_counter()
        win.update(newer, goal, params.nav_refresh_s, None, pose)
        win.carrot(pose)
        kept_ms.append((time.perf_counter() - t0) * 1e3)
        if best is not None and carrot is not None:
            via = whole.cost[whole.cell(carrot)] + math.hypot(carrot[0] - pose[0],
                                                              carrot[1] - pose[1])
            regret.append(float(via - whole.cost[whole.cell(pose)]))
    return {"agents": n, "floor_m": [round(bounds.xmax - bounds.xmin, 1),
                                     round(bounds.ymax - bounds.ymin, 1)],
            "window_m": params.nav_window,
            "whole_ms_p50": round(float(np.median(whole_ms)), 2),
            "window_ms_p50": round(float(np.median(window_ms)), 2),
            "window_kept_coarse_ms_p50": round(float(np.median(kept_ms)), 2),
            "ratio_whole_to_window": round(float(np.median(whole_ms) / np.median(window_ms)), 2),
            "regret_m_p99": round(float(np.percentile(regret, 99)), 3) if regret else None,
            "regret_m_max": round(max(regret), 3) if regret else None,
            "poses": poses}


def run(args) -> dict:
    return {"rows": [floor_row(int(n), args.poses, args.seed)
                     for n in str(args.agents).split(",") if n]}
