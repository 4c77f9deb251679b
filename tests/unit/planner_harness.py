"""In-process lockstep multi-AGV simulation for tuning the planners without the runtime.

Perfect unicycle kinematics (eq 8) at dt, the prior map rasterised at 0.05 m, neighbours' states
passed with a one-cycle delay, collisions from the exact geometry gaps. Not a test by itself;
`python tests/unit/planner_harness.py` prints the scenario x planner table;
`python tests/unit/planner_harness.py random --n 50 [--agents 4-8] [--seed S] [--planners ...]`
runs the scenarios of `agv-fleet eval random` (world_sim.generate.random_pillars, same seeds).
"""
from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner import PlannerParams, make_planner
from agv_agent.planner import types as T
from agv_agent.planner.registry import FloorPlan
from agv_agent.robot import RobotParams, unicycle_step
from agv_agent.obstacles import Bounds, Box, Cylinder
from world_sim.geometry import obstacle_gap, rasterize
from world_sim.scenario import obstacle_table


@dataclass
class AgentSpec:
    id: str
    start: tuple
    goal: tuple
    priority: int
    robot: RobotParams = field(default_factory=RobotParams)


@dataclass
class Scenario:
    name: str
    bounds: Bounds
    obstacles: list
    agents: list
    duration: float = 120.0
    comm_range: float = 6.0
    sense_range: float = 2.5


def _agents(specs, robot):
    return [AgentSpec(f"agv{i + 1}", s, g, p, robot) for i, (s, g, p) in enumerate(specs)]


def paper_random(robot=RobotParams()) -> Scenario:
    cyl = [Cylinder(c, 0.5) for c in [(0, 2), (2, 4), (2, 5), (4, 2), (5, 4), (5, 6), (5, 9),
                                      (7, 9), (8, 8), (8, 9)]]
    return Scenario("paper-random", Bounds(-2, -2, 12, 12), cyl, _agents(
        [((10, 8), (0, 0), 1), ((9, 10), (4, 0), 2), ((7, 8), (2, 0), 3)], robot))


def corridor_walls(x0=2.5, x1=6.5, y_lo=4.25, y_hi=5.75, thick=0.2):
    L, cx = x1 - x0, 0.5 * (x0 + x1)
    return [Box((cx, y_lo - 0.5 * thick), (L, thick)), Box((cx, y_hi + 0.5 * thick), (L, thick))]


def paper_corridor(radius=0.2, walls=False) -> Scenario:
    robot = RobotParams(radius=radius)
    obs = [Cylinder(c, 0.5) for c in [(3, 3.75), (3, 6.25), (4, 3.75), (4, 6.25), (6, 3.75),
                                      (6, 6.25)]]
    if walls:
        obs += corridor_walls()
    name = "paper-corridor" + ("-single" if radius > 0.3 or walls else "")
    # agv1 goes first in the corridor (priority 2), agv2 gives way (priority 1)
    return Scenario(name, Bounds(-2, -2, 12, 12), obs, _agents(
        [((7, 5.5), (0, 4.5), 2), ((0, 4.5), (7.5, 5.5), 1)], robot))


def paper_crossroad(radius=0.2, walls=False) -> Scenario:
    robot = RobotParams(radius=radius)
    obs = [Cylinder(c, 0.5) for c in [(3, 3.75), (3, 6.25), (4, 2.75), (4, 3.75), (4, 6.25),
                                      (4, 7.25), (6, 2.75), (6, 3.75), (6, 6.25), (6, 7.25),
                                      (7, 3.75), (7, 6.25)]]
    if walls:   # a walled plus-shaped junction: horizontal arms y 4.25..5.75, vertical x 4.5..5.5
        obs += corridor_walls(2.5, 4.5) + corridor_walls(5.5, 7.5)
        obs += [Box((4.4, 6.75), (0.2, 2.0)), Box((5.6, 6.75), (0.2, 2.0)),
                Box((4.4, 3.25), (0.2, 2.0)), Box((5.6, 3.25), (0.2, 2.0))]
    name = "paper-crossroad" + ("-single" if radius > 0.3 or walls else "")
    return Scenario(name, Bounds(-2, -2, 12, 12), obs, _agents(
        [((5, 8), (1, 4.5), 1), ((2, 4.5), (8.5, 5.5), 2)], robot))


def random_pillars(rng: np.random.Generator, n_agents: int, n_pillars: int = 12,
                   size: float = 10.0) -> Scenario:
    """Pillars inside a square, AGVs start on its rim and go to the far side (crossing goals)."""
    pillars = []
    while len(pillars) < n_pillars:
        c = rng.uniform(1.5, size - 1.5, 2)
        r = float(rng.uniform(0.2, 0.45))
        if all(math.hypot(*(c - p.center)) > r + p.radius + 0.9 for p in pillars):
            pillars.append(Cylinder((float(c[0]), float(c[1])), r))
    centre = np.array([size / 2, size / 2])
    angles = rng.permutation(np.linspace(0, 2 * np.pi, n_agents, endpoint=False)
                             + rng.uniform(0, 2 * np.pi))
    specs = []
    for i, a in enumerate(angles):
        start = centre + 0.5 * size * np.array([math.cos(a), math.sin(a)])
        b = a + math.pi + rng.uniform(-0.6, 0.6)
        goal = centre + 0.42 * size * np.array([math.cos(b), math.sin(b)])
        specs.append((tuple(start), tuple(goal), i + 1))
    # keep goals clear of pillars and of each other
    fixed = []
    for s, g, p in specs:
        g = np.asarray(g)
        for _ in range(50):
            ok = all(c.gap(g[0], g[1], 0.5) > 0 for c in pillars) and all(
                math.hypot(*(g - np.asarray(f[1]))) > 0.8 for f in fixed)
            if ok:
                break
            g = g + rng.uniform(-0.5, 0.5, 2)
        fixed.append((s, tuple(g), p))
    return Scenario(f"random-{n_agents}", Bounds(-1, -1, size + 1, size + 1), pillars,
                    _agents(fixed, RobotParams()))


def jitter(scn: Scenario, rng: np.random.Generator, amount: float = 0.05) -> Scenario:
    agents = []
    for a in scn.agents:
        d = rng.uniform(-1, 1, 2)
        d *= amount / max(1.0, float(np.hypot(*d)) / 1.0) if np.hypot(*d) > 1 else amount
        agents.append(dataclasses.replace(a, start=(a.start[0] + d[0], a.start[1] + d[1])))
    return dataclasses.replace(scn, agents=agents)


@dataclass
class Result:
    scenario: str
    planner: str
    success: bool
    collisions: list
    min_separation: float
    makespan: float | None
    reached: dict
    modes: dict
    stalls: dict
    min_obstacle_clearance: float
    traces: dict | None = None


def build_field(scn: Scenario, resolution: float = 0.05) -> DistanceField:
    occ, origin = rasterize(scn.obstacles, scn.bounds, resolution)
    return DistanceField.from_occupancy(occ, origin, resolution)


def simulate(scn: Scenario, kind: str, params: PlannerParams | None = None, dt: float = 0.1,
             record: bool = False, field_: DistanceField | None = None) -> Result:
    params = params or PlannerParams()
    fld = field_ or build_field(scn)
    n = len(scn.agents)
    pose = []
    for a in scn.agents:
        if len(a.start) == 3:
            pose.append(np.array(a.start, dtype=float))
        else:
            yaw = math.atan2(a.goal[1] - a.start[1], a.goal[0] - a.start[0])
            pose.append(np.array([a.start[0], a.start[1], yaw]))
    vel = [(0.0, 0.0)] * n
    floor = FloorPlan((scn.bounds.xmin, scn.bounds.ymin, scn.bounds.xmax, scn.bounds.ymax),
                      tuple(obstacle_table(o) for o in scn.obstacles), "prior")
    planners = [make_planner(kind, params, a.robot, floor) for a in scn.agents]
    last = [None] * n                  # previous cycle's published state (one-cycle delay)
    reached = {a.id: None for a in scn.agents}
    modes = {a.id: set() for a in scn.agents}
    collisions, touching = [], set()
    min_sep, min_obs = math.inf, math.inf
    traces = {a.id: [] for a in scn.agents} if record else None
    t = 0.0
    steps = int(round(scn.duration / dt))
    for _ in range(steps):
        plans = []
        for i, a in enumerate(scn.agents):
            nbs = []
            for j in range(len(scn.agents)):
                if j == i or last[j] is None:
                    continue
                s = last[j]
                if math.hypot(s.pose[0] - pose[i][0], s.pose[1] - pose[i][1]) <= scn.comm_range:
                    nbs.append(dataclasses.replace(s, age_s=dt))
            ctx = T.PlanContext(pose=pose[i].copy(), v=vel[i][0], w=vel[i][1],
                                goal=np.asarray(a.goal, dtype=float), field=fld, t=t, dt=dt,
                                agent_id=a.id, priority=a.priority, neighbours=nbs,
                                comm_range=scn.comm_range, sense_range=scn.sense_range)
            plans.append(planners[i].plan(ctx))
        for i, a in enumerate(scn.agents):
            p, r = plans[i], a.robot
            modes[a.id].add(p.mode)
            v0, w0 = vel[i]
            v = float(np.clip(p.v, v0 - max(r.acc_v, r.brake_v) * dt, v0 + r.acc_v * dt))
            w = float(np.clip(p.w, w0 - max(r.acc_w, r.brake_w) * dt, w0 + r.acc_w * dt))
            v = float(np.clip(v, r.v_min, r.v_max))
            w = float(np.clip(w, -r.w_max, r.w_max))
            last[i] = T.NeighbourState(a.id, tuple(map(float, pose[i])), v0, w0, p.vd, r.radius,
                                       a.priority, p.mode, tuple(map(float, a.goal)))
            pose[i] = np.array(unicycle_step(*pose[i], v, w, dt))
            vel[i] = (v, w)
            if record:
                traces[a.id].append((t + dt, *pose[i], v, w, p.mode, p.n_admissible,
                                     dict(p.rejected)))
        t += dt
        for i, a in enumerate(scn.agents):
            x, y = pose[i][0], pose[i][1]
            g = float(obstacle_gap(scn.obstacles, x, y, a.robot.radius))
            wall = float(scn.bounds.gap(x, y, a.robot.radius))
            min_obs = min(min_obs, g, wall)
            for what, gap in (("obstacle", g), ("wall", wall)):
                key = (a.id, what)
                if gap < 0 and key not in touching:
                    collisions.append({"t": round(t, 2), "a": a.id, "b": what})
                    touching.add(key)
                elif gap >= 0:
                    touching.discard(key)
            for j in range(i + 1, n):
                b = scn.agents[j]
                gap = math.hypot(x - pose[j][0], y - pose[j][1]) - a.robot.radius - b.robot.radius
                min_sep = min(min_sep, gap)
                key = (a.id, b.id)
                if gap < 0 and key not in touching:
                    collisions.append({"t": round(t, 2), "a": a.id, "b": b.id})
                    touching.add(key)
                elif gap >= 0:
                    touching.discard(key)
            if reached[a.id] is None and math.hypot(x - a.goal[0], y - a.goal[1]) \
                    <= a.robot.goal_tolerance:
                reached[a.id] = round(t, 2)
        if all(v is not None for v in reached.values()):
            break
    done = all(v is not None for v in reached.values())
    return Result(scn.name, kind, done and not collisions, collisions, min_sep,
                  max(reached.values()) if done else None, reached,
                  {k: sorted(v) for k, v in modes.items()},
                  {a.id: planners[i].stalls for i, a in enumerate(scn.agents)}, min_obs, traces)


def from_generated(data: dict) -> Scenario:
    """A world_sim.generate scenario dict (the TOML the real `eval random` writes) -> Scenario."""
    robot = RobotParams(radius=float(data.get("robot", {}).get("radius", 0.2)))
    obs = [Cylinder(tuple(o["center"]), float(o["radius"])) for o in data["obstacles"]]
    agents = [AgentSpec(a["id"], tuple(a["start"]), tuple(a["goal"]), int(a["priority"]), robot)
              for a in data["agents"]]
    return Scenario(data["name"], Bounds(*data["world"]["bounds"]), obs, agents,
                    duration=float(data.get("duration_s", 150.0)),
                    comm_range=float(data.get("radio", {}).get("comm_range", 6.0)))


def random_suite(n: int, agents: str = "4-8", seed: int = 0):
    """The scenarios of `agv-fleet eval random --n N --agents A --seed S`, in order."""
    from world_sim.generate import random_pillars

    lo, _, hi = agents.partition("-")
    lo, hi = int(lo), int(hi or lo)
    rng = np.random.default_rng([seed, 3])
    out = []
    for i in range(n):
        k = int(rng.integers(lo, hi + 1))
        out.append(from_generated(random_pillars(seed * 1000 + i, k)))
    return out


def _run_one(args):
    scn, kind = args
    r = simulate(scn, kind)
    return (scn.name, kind, r.success, r.collisions, r.min_separation, r.makespan, r.reached,
            r.stalls)


def main_random(argv):
    import argparse
    from multiprocessing import Pool

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--agents", default="4-8")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip", type=int, default=0)
    ap.add_argument("--planners", default="improved")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    suite = random_suite(a.n, a.agents, a.seed)[a.skip:]
    jobs = [(s, k) for s in suite for k in a.planners.split(",")]
    ok = {k: 0 for k in a.planners.split(",")}
    with Pool(a.jobs) as pool:
        for name, kind, succ, coll, sep, span, reached, _stalls in pool.imap(_run_one, jobs):
            ok[kind] += succ
            short = [k for k, v in reached.items() if v is None]
            print(f"{name:14s} {kind:9s} {'Y' if succ else 'n'} coll={coll[:3]} "
                  f"sep={sep:.3f} span={span} short={short}", flush=True)
    print({k: f"{v}/{len(suite)}" for k, v in ok.items()})
    return 0


def paper_scenarios():
    return [paper_random(), paper_corridor(), paper_corridor(0.45, walls=True),
            paper_crossroad(), paper_crossroad(0.4, walls=True)]


def main(argv=None):
    if argv and argv[0] == "random":
        return main_random(argv[1:])
    print(f"{'scenario':26s} {'planner':9s} {'ok':>3s} {'coll':>4s} {'minsep':>7s} "
          f"{'makespan':>8s}  modes")
    for scn in paper_scenarios():
        for kind in ("baseline", "improved"):
            r = simulate(scn, kind)
            print(f"{r.scenario:26s} {kind:9s} {'Y' if r.success else 'n':>3s} "
                  f"{len(r.collisions):4d} {r.min_separation:7.3f} "
                  f"{(r.makespan or float('nan')):8.1f}  "
                  f"{ {k: v for k, v in r.modes.items()} } stalls={r.stalls} "
                  f"{r.collisions[:2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
