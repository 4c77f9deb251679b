"""The `crossings` suite: seeded floors where AGVs must get past each other.

Each case is a generator (seed -> a TOML-ready scenario dict) and a category:
- open: there is room to pass, so AGVs should pass without giving way (target: within 1.5x of
  the lower bound on average, 2x at worst);
- single-lane: somewhere only one AGV fits, so one must wait or back off (2.5x and 3.5x).

  swap        4-8 AGVs on a circle round one central pillar, each bound for the opposite point
  cross       two perpendicular flows of 2-4 AGVs crossing in the open
  corridor    2-4 AGVs meeting head-on in a two-lane corridor
  doorway     2-4 AGVs crossing a wall through a door wide enough for two
  pillars     a random pillar field with crossing goals (world_sim.generate.random_pillars)
  door-1      2-3 AGVs crossing a wall through a door only one AGV fits
  aisle-1     2-3 AGVs meeting in a one-lane aisle between two racks

The seed draws the fleet size and jitters starts and goals; the robots are the default
(radius 0.2 m, 0.8 m/s).
"""
from __future__ import annotations

import math

import numpy as np

from world_sim.generate import goal_gap, random_pillars

OPEN, SINGLE_LANE = "open", "single-lane"
RADIUS = 0.2


def _scenario(name, description, seed, bounds, obstacles, agents, duration_s=90.0):
    return {"name": name, "description": description, "duration_s": float(duration_s),
            "seed": int(seed), "world": {"bounds": [float(b) for b in bounds]},
            "robot": {"radius": RADIUS}, "radio": {"comm_range": 6.0},
            "obstacles": obstacles, "agents": agents}


def _agent(i, start, goal, priority):
    return {"id": f"agv{i + 1}", "start": [float(start[0]), float(start[1])],
            "goal": [float(goal[0]), float(goal[1])], "priority": int(priority)}


def _box(cx, cy, lx, ly):
    return {"type": "box", "center": [float(cx), float(cy)], "size": [float(lx), float(ly)],
            "height": 1.0}


def swap(seed: int) -> dict:
    rng = np.random.default_rng([seed, 21])
    n = int(rng.integers(4, 9))
    ring = 4.0
    phase = rng.uniform(0, 2 * math.pi)
    agents = []
    for i in range(n):
        a = phase + 2 * math.pi * i / n + rng.uniform(-0.08, 0.08)
        r = ring + rng.uniform(-0.2, 0.2)
        start = (r * math.cos(a), r * math.sin(a))
        agents.append(_agent(i, start, (-start[0], -start[1]), n - i))
    pillar = [{"type": "cylinder", "center": [0.0, 0.0], "radius": 0.5, "height": 1.0}]
    return _scenario(f"swap-{n}-{seed}", f"{n} AGVs swap places round a central pillar "
                     f"(seed {seed})", seed, (-5.0, -5.0, 5.0, 5.0), pillar, agents)


def cross(seed: int) -> dict:
    rng = np.random.default_rng([seed, 22])
    k = int(rng.integers(2, 5))               # AGVs per flow
    gap = 1.2
    agents, i = [], 0
    offs = (np.arange(k) - (k - 1) / 2) * gap
    for o in offs:                            # flow 1: west -> east, in a column
        y = o + rng.uniform(-0.1, 0.1)
        agents.append(_agent(i, (-4.5 - rng.uniform(0, 0.4), y), (4.5, y), 2 * k - i))
        i += 1
    for o in offs:                            # flow 2: south -> north
        x = o + rng.uniform(-0.1, 0.1)
        agents.append(_agent(i, (x, -4.5 - rng.uniform(0, 0.4)), (x, 4.5), 2 * k - i))
        i += 1
    return _scenario(f"cross-{2 * k}-{seed}", f"two perpendicular flows of {k} AGVs cross "
                     f"(seed {seed})", seed, (-5.5, -5.5, 5.5, 5.5), [], agents)


def corridor(seed: int) -> dict:
    """A 2.0 m corridor 8 m long between open ends; AGVs enter from both ends."""
    rng = np.random.default_rng([seed, 23])
    n = int(rng.integers(2, 5))
    width, length, side = 2.0, 8.0, 2.0
    half = width / 2
    walls = [_box(0.0, half + side / 2, length, side), _box(0.0, -half - side / 2, length, side)]
    agents = []
    for i in range(n):
        east = i % 2 == 0
        x0 = -length / 2 - 0.8 - 0.9 * (i // 2)
        start = (x0 if east else -x0, rng.uniform(-0.6, 0.6))
        goal = (-x0 if east else x0, rng.uniform(-0.6, 0.6))
        agents.append(_agent(i, start, goal, n - i))
    return _scenario(f"corridor-{n}-{seed}", f"{n} AGVs meet head-on in a two-lane corridor "
                     f"(seed {seed})", seed, (-7.0, -half - side, 7.0, half + side), walls,
                     agents)


START_GAP = 2 * RADIUS + 0.2    # room to turn on the spot beside a neighbour [m]
GOAL_GAP = goal_gap(RADIUS)     # [m]


def _apart(start, goal, agents) -> bool:
    """start and goal far enough from every placed agent's start and goal."""
    return all(math.dist(start, a["start"]) >= START_GAP and
               math.dist(goal, a["goal"]) >= GOAL_GAP for a in agents)


def _door_wall(door: float, span: float = 5.0, thick: float = 0.2):
    """A wall along x = 0 from y = -span to span with a door of width `door` at y = 0."""
    seg = span - door / 2
    return [_box(0.0, door / 2 + seg / 2, thick, seg), _box(0.0, -door / 2 - seg / 2, thick, seg)]


def _door_case(seed: int, stream: int, door: float, n_lo: int, n_hi: int, name: str,
               what: str) -> dict:
    rng = np.random.default_rng([seed, stream])
    n = int(rng.integers(n_lo, n_hi + 1))
    agents = []
    for i in range(n):
        west = i % 2 == 0
        for _ in range(50):
            # starts and goals drawn independently clashed: two goals 0.3 m apart made a
            # floor nobody can finish (doorway seed 500). Redrawn only on a clash, so floors
            # without one are as before
            y = rng.uniform(-2.5, 2.5)
            x = 2.5 + rng.uniform(0, 1.5)
            start = (-x if west else x, y)
            goal = (x if west else -x, rng.uniform(-2.5, 2.5))
            if _apart(start, goal, agents):
                break
        agents.append(_agent(i, start, goal, n - i))
    return _scenario(f"{name}-{n}-{seed}", f"{n} AGVs cross a wall through {what} (seed "
                     f"{seed})", seed, (-5.0, -5.0, 5.0, 5.0), _door_wall(door), agents)


def doorway(seed: int) -> dict:
    return _door_case(seed, 24, 1.4, 2, 4, "doorway", "a door wide enough for two")


def door_one_lane(seed: int) -> dict:
    return _door_case(seed, 25, 0.7, 2, 3, "door1", "a door only one AGV fits")


def aisle_one_lane(seed: int) -> dict:
    """Two racks leave a 0.8 m aisle, 6 m long: one AGV fits, two cannot pass."""
    rng = np.random.default_rng([seed, 26])
    n = int(rng.integers(2, 4))
    lane, length, depth = 0.8, 6.0, 1.5
    racks = [_box(0.0, lane / 2 + depth / 2, length, depth),
             _box(0.0, -lane / 2 - depth / 2, length, depth)]
    agents = []
    for i in range(n):
        east = i % 2 == 0
        x0 = length / 2 + 1.0 + 0.9 * (i // 2)
        y = rng.uniform(-1.5, 1.5)
        start = (-x0 if east else x0, y if abs(y) > 1.0 else math.copysign(1.2, y))
        gy = rng.uniform(-1.5, 1.5)
        goal = (x0 if east else -x0, gy if abs(gy) > 1.0 else math.copysign(1.2, gy))
        agents.append(_agent(i, start, goal, n - i))
    # the racks reach the floor's edges: the aisle is the only way across
    return _scenario(f"aisle1-{n}-{seed}", f"{n} AGVs meet in a one-lane aisle (seed {seed})",
                     seed, (-6.5, -lane / 2 - depth, 6.5, lane / 2 + depth), racks, agents,
                     duration_s=120.0)


def pillars(seed: int) -> dict:
    rng = np.random.default_rng([seed, 27])
    data = random_pillars(1000 + seed, int(rng.integers(4, 7)), duration_s=90.0)
    data["name"] = f"pillars-{len(data['agents'])}-{seed}"
    return data


CASES = {
    "swap": (swap, OPEN),
    "cross": (cross, OPEN),
    "corridor": (corridor, OPEN),
    "doorway": (doorway, OPEN),
    "pillars": (pillars, OPEN),
    "door-1": (door_one_lane, SINGLE_LANE),
    "aisle-1": (aisle_one_lane, SINGLE_LANE),
}


def crossings(n: int, seed: int = 0, cases=None) -> list[tuple[str, str, dict]]:
    """n instances of every case (or of `cases`): (case, category, scenario dict) each."""
    out = []
    for name in cases or CASES:
        make, category = CASES[name]
        for k in range(n):
            out.append((name, category, make(seed * 100 + k)))
    return out
