"""The in-process lockstep fleet (agv_tools.inprocess: the world's core and every brain in one
process, which the planner tests and `eval --in-process` use) gives the summary.json of a real
lockstep `agv-fleet run` (world + one process per AGV over Zenoh), but for timing and the start
poses (below)."""
import pytest
from agv_tools.inprocess import InProcessFleet
from agv_tools.summary_builder import without_timing
from fleet import run_fleet

from world_sim.scenario import load_scenario

pytestmark = pytest.mark.integration
NEAR_START = ("path_length_m", "min_wall_clearance_m")

SCENARIO = """
name = "side-by-side"
duration_s = 15.0
seed = 5
[world]
bounds = [-1.0, -1.0, 7.0, 5.0]
[[obstacles]]
type = "cylinder"
center = [3.0, 2.0]
radius = 0.4
[[agents]]
id = "agv1"
start = [0.0, 2.0]
goal = [6.0, 2.2]
priority = 2
[[agents]]
id = "agv2"
start = [3.0, 4.3]
goal = [3.2, 0.0]
priority = 1
"""


def test_the_in_process_fleet_gives_the_summary_of_a_real_run(tmp_path):
    path = tmp_path / "side-by-side.toml"
    path.write_text(SCENARIO)
    real = run_fleet(str(path), tmp_path / "real", "--no-record")
    here = InProcessFleet(load_scenario(str(path))).run()
    assert real["end_reason"] == "all_arrived" and real["agents"]["agv1"]["modes"], real
    # The live launcher's summary lacks the world's tick-0 truth (the start poses) that the
    # in-process fleet feeds: the first few tenths of a mm of path, and a start pose's wall
    # clearance. Everything else is identical.
    here, real = without_timing(here), without_timing(real)
    for i, agent in real["agents"].items():
        for key in NEAR_START:
            assert here["agents"][i].pop(key) == pytest.approx(agent.pop(key), abs=1e-3)
    assert here == real
