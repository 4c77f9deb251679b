"""The planners on the paper's single-lane special cases, the built-in scenarios, in lockstep
runs of the world's core on the floor plan."""
from __future__ import annotations

from lockstep_runs import lockstep_run

from agv_agent.planner.types import RETREATING


def test_single_lane_corridor_lower_priority_retreats_and_both_arrive():
    s = lockstep_run("corridor-single-lane", "improved")
    assert s["success"], (s["collisions"], s["agents"])
    assert RETREATING in s["agents"]["agv2"]["modes"]        # agv2 (priority 1) makes room
    assert RETREATING not in s["agents"]["agv1"]["modes"]
    assert s["min_separation_m"] > 0.0


def test_single_lane_corridor_baseline_collides():
    s = lockstep_run("corridor-single-lane", "baseline")
    assert any("agv2" in (c["a"], c["b"]) for c in s["collisions"]), s["collisions"]


def test_single_lane_crossroad_improved_succeeds():
    s = lockstep_run("crossroad-single-lane", "improved")
    assert s["success"], (s["collisions"], s["agents"])
    assert s["min_separation_m"] > 0.0
