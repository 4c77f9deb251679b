"""Planner tests on the real world core: a lockstep run of a built-in scenario, or of one
written here as the tables of a scenario file, in one process (agv_tools.inprocess: the
world's core and every AGV's brain), and its summary.json."""
from __future__ import annotations

from agv_tools.inprocess import InProcessFleet

from world_sim.scenario import Scenario, load_scenario, parse_scenario


def scenario(name: str, obstacles=(), agents=(), bounds=(-1.0, -1.0, 11.0, 11.0),
             duration_s: float = 60.0, **tables: dict) -> dict:
    """A scenario file's tables: AGVs given as (start, goal, priority), ids agv1, agv2, ...;
    `tables` are further sections, e.g. robot={"motion_noise": 0.0}."""
    return {"name": name, "duration_s": duration_s, "world": {"bounds": list(bounds)},
            "obstacles": [dict(o) for o in obstacles],
            "agents": [{"id": f"agv{i + 1}", "start": list(s), "goal": list(g), "priority": p}
                       for i, (s, g, p) in enumerate(agents)], **tables}


def cylinder(x: float, y: float, r: float) -> dict:
    return {"type": "cylinder", "center": [x, y], "radius": r}


def lockstep_run(sc: str | dict | Scenario, planner: str, mapping: str = "prior") -> dict:
    """The summary of a lockstep run of a built-in name, scenario tables or a Scenario, with
    every AGV on `planner` and planning on `mapping` (the floor plan by default)."""
    if isinstance(sc, str):
        sc = load_scenario(sc)
    elif isinstance(sc, dict):
        sc = parse_scenario(sc, f"<{sc['name']}>")
    return InProcessFleet(sc.with_overrides(planner=planner, mapping=mapping)).run()


def arrival_times(summary: dict) -> dict:
    """agent id -> time it reached its goal [s], None when it did not."""
    return {i: (a["time_s"] if a["reached"] else None) for i, a in summary["agents"].items()}


def min_clearance(summary: dict) -> float:
    """The smallest gap any AGV kept to an obstacle or to the floor's edges [m]."""
    return min(min(a["min_obstacle_clearance_m"] if a["min_obstacle_clearance_m"] is not None
                   else float("inf"), a["min_wall_clearance_m"])
               for a in summary["agents"].values())
