"""The robot's own entry point: `python -m agv_agent` (the `agv-agent` command) runs an AGV with
neither the toolkit nor the simulator importable, and takes part in a fleet run; the launcher
starts every agent through it."""
import subprocess
import sys

import pytest
from agv_tools.launcher import agent_argv, free_port
from fleet import bus_session, cli, processes

pytestmark = pytest.mark.integration

SCENARIO = """
name = "robot-entry"
duration_s = 12.0
seed = 2
[world]
bounds = [-1.0, -2.5, 7.0, 2.5]
[mapping]
kind = "prior"
[[agents]]
id = "agv1"
start = [0.0, 0.6, 0.0]
goal = [5.0, 0.6]
[[agents]]
id = "agv2"
start = [0.0, -0.9, 0.0]
goal = [5.0, -0.9]
"""
# what a robot's install lacks: importing either of these fails in the agent's process
ROBOT_ONLY = ("import runpy, sys; sys.modules['agv_tools'] = sys.modules['world_sim'] = None; "
              "sys.argv[0] = 'agv-agent'; runpy.run_module('agv_agent', run_name='__main__')")


def test_python_m_agv_agent_help_needs_no_toolkit():
    p = subprocess.run([sys.executable, "-c", ROBOT_ONLY, "--help"], capture_output=True,
                       text=True, timeout=60, check=False)
    assert p.returncode == 0, p.stderr
    assert "--id" in p.stdout and "--connect" in p.stdout and "--config-timeout" in p.stdout


def test_the_launcher_starts_agents_through_the_robots_entry_point():
    assert agent_argv("--id", "agv1")[1:] == ["-m", "agv_agent", "--id", "agv1"]


def test_robot_only_agents_take_part_in_a_fleet_run(tmp_path):
    scenario = tmp_path / "robot.toml"
    scenario.write_text(SCENARIO)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    agent = [sys.executable, "-c", ROBOT_ONLY, "--connect", endpoint,
             "--listen", "tcp/127.0.0.1:0", "--config-timeout", "120"]
    world = cli("world", str(scenario), "--listen", endpoint, "--start-timeout", "120",
                "--require", "tester")
    with processes(world, [*agent, "--id", "agv1"], [*agent, "--id", "agv2"],
                   logdir=tmp_path / "logs") as (pw, p1, p2), bus_session(endpoint) as bus:
        # the world starts once this test listens too: it sees every event of the run
        token = bus.session.liveliness().declare_token(bus.keys.alive("tester"))
        end = bus.wait_for(lambda b: b.events("run_end"), 300, "the run to end")[0]
        assert pw.wait(timeout=60) == 0
        assert p1.wait(timeout=60) == 0 and p2.wait(timeout=60) == 0
        arrived = {e["a"] for e in bus.events("arrived")}
        token.undeclare()
    assert end["detail"]["reason"] == "all_arrived", end
    assert arrived == {"agv1", "agv2"}
