"""The paper's claims with the full default stack (improved DWA, MPC, camera maps), with real
processes: the single-lane corridor and crossroad end with success and no collision, and so
does the random field of figure 3."""
import pytest
from fleet import run_fleet

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("scenario", ["corridor-single-lane", "crossroad-single-lane",
                                      "paper-random"])
def test_improved_planner_succeeds_without_collision(tmp_path, scenario):
    s = run_fleet(scenario, tmp_path)
    assert s["planner"] == "improved"
    assert s["collisions"] == [], s["collisions"]
    assert s["success"], {i: (a["reached"], a["time_s"]) for i, a in s["agents"].items()}
    assert s["min_separation_m"] > 0


def test_single_lane_corridor_makes_the_lower_priority_agv_give_way(tmp_path):
    s = run_fleet("corridor-single-lane", tmp_path)
    # agv2 has the lower priority: it must spend time yielding or retreating, agv1 must not
    low = s["agents"]["agv2"]["modes"]
    high = s["agents"]["agv1"]["modes"]
    assert low.get("retreating", 0) + low.get("yielding", 0) > 0, low
    assert high.get("retreating", 0) == 0, high
