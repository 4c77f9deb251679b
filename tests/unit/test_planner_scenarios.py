"""The planners in the lockstep harness on the paper's single-lane special cases."""
from __future__ import annotations

import planner_harness as H

from agv_agent.planner import types as T


def test_single_lane_corridor_lower_priority_retreats_and_both_arrive():
    r = H.simulate(H.paper_corridor(0.45, walls=True), "improved")
    assert r.success, (r.collisions, r.reached)
    assert T.RETREATING in r.modes["agv2"]           # agv2 (priority 1) makes room
    assert T.RETREATING not in r.modes["agv1"]
    assert r.min_separation > 0.0


def test_single_lane_corridor_baseline_collides():
    r = H.simulate(H.paper_corridor(0.45, walls=True), "baseline")
    assert any(c["b"] == "agv2" or c["a"] == "agv2" for c in r.collisions)


def test_single_lane_crossroad_improved_succeeds():
    r = H.simulate(H.paper_crossroad(0.4, walls=True), "improved")
    assert r.success, (r.collisions, r.reached)
    assert r.min_separation > 0.0
