"""Benchmark: time one planner cycle (plan()) on a representative paper-random context.

`agv-fleet bench planner [--neighbours N] [--cycles C] [--kind NAME]` prints JSON
with p50_ms / p99_ms over the cycles (one core, this process), samples, steps and neighbours.
"""
from __future__ import annotations

import math
import time

import numpy as np

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner import PlannerParams, make_planner
from agv_agent.planner.types import DRIVING, NeighbourState, PlanContext
from agv_agent.planner.registry import FloorPlan
from agv_agent.planner.window import dynamic_window
from agv_agent.robot import RobotParams
from agv_agent.obstacles import Bounds, Cylinder
from world_sim.geometry import rasterize

PILLARS = [(0, 2), (2, 4), (2, 5), (4, 2), (5, 4), (5, 6), (5, 9), (7, 9), (8, 8), (8, 9)]


def add_arguments(parser) -> None:
    parser.add_argument("--neighbours", type=int, default=0, help="AGVs around the planning one")
    parser.add_argument("--cycles", type=int, default=300, help="timed plan() calls")
    from agv_agent.planner.registry import names

    parser.add_argument("--kind", default="improved", choices=names(),
                        help="a registered planner (default improved)")
    parser.add_argument("--seed", type=int, default=0)


def context(rng: np.random.Generator, n_neighbours: int, robot: RobotParams, t: float):
    occ, origin = rasterize([Cylinder(c, 0.5) for c in PILLARS], Bounds(-2, -2, 12, 12), 0.05)
    field = DistanceField.from_occupancy(occ, origin, 0.05)
    pose = np.array([6.5, 5.0, -2.4])
    nbs = []
    for i in range(n_neighbours):      # half of them inside r_s (hard constraint), half outside
        r = rng.uniform(0.8, 2.4) if i % 2 == 0 else rng.uniform(2.6, 5.5)
        a = rng.uniform(-math.pi, math.pi)
        v, w = float(rng.uniform(0, robot.v_max)), float(rng.uniform(-1, 1))
        nbs.append(NeighbourState(
            f"n{i}", (pose[0] + r * math.cos(a), pose[1] + r * math.sin(a),
                      float(rng.uniform(-math.pi, math.pi))), v, w,
            dynamic_window(v, w, robot, 0.1), robot.radius, int(rng.integers(0, 5)),
            DRIVING, (0.0, 0.0), 0.1))
    return PlanContext(pose=pose, v=0.6, w=0.1, goal=np.array([0.0, 0.0]), field=field, t=t,
                       agent_id="agv", priority=2, neighbours=nbs)


def run(args) -> dict:
    rng = np.random.default_rng(args.seed)
    robot = RobotParams()
    params = PlannerParams()
    planner = make_planner(args.kind, params, robot, FloorPlan(
        (-2.0, -2.0, 12.0, 12.0), tuple({"type": "cylinder", "center": list(c), "radius": 0.5}
                                        for c in PILLARS), "prior"))
    ctx = context(rng, args.neighbours, robot, 0.0)
    planner.plan(ctx)                                   # warm-up (builds the cost-to-go)
    times = []
    plan = None
    for k in range(args.cycles):
        ctx.t = 0.1 * (k + 1)
        t0 = time.perf_counter()
        plan = planner.plan(ctx)
        times.append((time.perf_counter() - t0) * 1e3)
    return {"kind": args.kind, "p50_ms": round(float(np.percentile(times, 50)), 3),
            "p99_ms": round(float(np.percentile(times, 99)), 3),
            "samples": plan.n_samples, "steps": params.horizon_steps,
            "neighbours": args.neighbours, "cycles": args.cycles}
