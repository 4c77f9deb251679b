"""Generated scenarios are valid, seeded, and scale at constant density; the world tells each
agent which peers are near; the eval table aggregates what it is given."""
import math

import pytest
from agv_tools.evaluate import table

from agv_agent.protocol import NEAR_MARGIN
from world_sim.crossings import CASES, RADIUS
from world_sim.generate import random_pillars, with_dropouts
from world_sim.scenario import parse_scenario
from world_sim.sim import WorldSim
from world_sim.warehouse import SINGLE_LANE, TWO_LANE, warehouse


@pytest.mark.parametrize("n", [1, 2, 7, 16, 32])
def test_warehouse_is_a_valid_scenario_for_any_n(n):
    sc = parse_scenario(warehouse(n, seed=3), "w")
    assert len(sc.agents) == n
    # starts and goals on opposite ends: every AGV crosses the floor
    width = sc.bounds.xmax - sc.bounds.xmin
    assert all(abs(a.start[0] - a.goal[0]) > 0.8 * width for a in sc.agents)


def test_warehouse_density_is_constant_and_aisles_are_single_and_two_lane():
    areas = []
    for n in (8, 16, 32):
        sc = parse_scenario(warehouse(n), "w")
        b = sc.bounds
        areas.append((b.xmax - b.xmin) * (b.ymax - b.ymin) / n)
    assert max(areas) / min(areas) < 1.2
    r = parse_scenario(warehouse(8), "w").agents[0].robot.radius
    # one AGV passes a single lane; two would have to touch (zero clearance), so they cannot
    assert SINGLE_LANE <= 4 * r < TWO_LANE


def test_generators_are_seeded():
    assert warehouse(8, 1) == warehouse(8, 1) != warehouse(8, 2)
    assert random_pillars(5, 6) == random_pillars(5, 6) != random_pillars(6, 6)
    d = with_dropouts(random_pillars(5, 6), 5)
    assert {f["kind"] for f in d["faults"]} == {"loss", "blackout"}
    parse_scenario(d, "d")                          # still a valid scenario


@pytest.mark.parametrize("seed", range(10))
def test_random_fields_place_nothing_inside_pillars(seed):
    parse_scenario(random_pillars(seed, 8), "r")   # the loader rejects starts in obstacles


def test_world_lists_near_agents_within_range_plus_margin():
    data = warehouse(16)
    data["agents"] = [
        {"id": "a", "start": [1.0, 1.0], "goal": [20.0, 1.0]},
        {"id": "b", "start": [1.0 + data["radio"]["comm_range"] + NEAR_MARGIN - 0.5, 1.0],
         "goal": [1.0, 5.0]},
        {"id": "c", "start": [20.0, 10.0], "goal": [1.0, 10.0]},
    ]
    sim = WorldSim(parse_scenario(data, "w"))
    assert sim.sense("a", {})["near"] == ["b"]
    assert sim.sense("c", {})["near"] == []
    sim.set_lost("b", True)
    assert sim.sense("a", {})["near"] == []          # a dead agent publishes nothing


def test_eval_table_aggregates_runs():
    rows = [
        {"scenario": "s", "variant": "improved", "seed": 0, "exit": 0, "success": True,
         "collisions": 0, "min_separation_m": 0.4, "makespan_s": 10.0, "path_length_m": 5.0,
         "tracking_error_m": 0.01, "control_effort": 1.0},
        {"scenario": "s", "variant": "improved", "seed": 1, "exit": 0, "success": False,
         "collisions": 2, "min_separation_m": -0.1, "makespan_s": None, "path_length_m": 3.0,
         "tracking_error_m": 0.03, "control_effort": 3.0},
        {"scenario": "s", "variant": "improved", "seed": 2, "exit": 1},   # a failed run
    ]
    [t] = table(rows)
    assert t["runs"] == 3 and t["failed_runs"] == 1
    assert math.isclose(t["success_rate"], 1 / 3, abs_tol=1e-3)
    assert t["collisions"] == 2 and t["min_separation_m"] == -0.1
    assert t["makespan_s_mean"] == 10.0 and t["path_length_m_mean"] == 4.0


def test_crossings_floors_leave_room_at_every_goal_and_start():
    # a doorway floor with two goals 0.3 m apart timed out: nobody can finish such a floor
    for name, (make, _) in CASES.items():
        for seed in list(range(40)) + list(range(500, 540)):
            data = make(seed)
            sc = parse_scenario(data, name)
            assert not sc.warnings, (name, seed, sc.warnings)
            for i, a in enumerate(sc.agents):
                for b in sc.agents[:i]:
                    assert math.dist(a.goal, b.goal) >= 2 * RADIUS + 0.2, (name, seed)
                    assert math.dist(a.start[:2], b.start[:2]) >= 2 * RADIUS + 0.1, (name, seed)
