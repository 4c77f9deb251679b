"""A launcher that dies, even by SIGKILL, takes its world and agents with it: they watch a pipe
only it holds open (agv_agent/lifeline.py), not the scenario's end, minutes away."""
import os
import signal
import time

import pytest
from fleet import alive, bus_session, children_of, running_fleet

pytestmark = pytest.mark.integration

LONG = """
name = "long"
duration_s = 600.0
seed = 1
[world]
bounds = [-1.0, -2.0, 30.0, 5.0]
[[agents]]
id = "agv1"
start = [0.0, 0.0, 0.0]
goal = [28.0, 0.0]
[[agents]]
id = "agv2"
start = [0.0, 3.0, 0.0]
goal = [28.0, 3.0]
"""

END_WITHIN_S = 15.0       # the children's SIGTERM shutdown, then their 5 s hard stop, loaded box


def test_sigkill_of_the_launcher_ends_its_world_and_agents(tmp_path):
    scenario = tmp_path / "long.toml"
    scenario.write_text(LONG)
    with running_fleet(scenario, tmp_path / "out", "--realtime", "--no-record") as launcher:
        endpoint = (tmp_path / "out" / "endpoint").read_text().strip()
        with bus_session(endpoint) as bus:
            # the world runs and both agents drive: every child is up and busy
            bus.wait_for(lambda b: len({m["id"] for _, m in b.of_type("state")
                                        if not m.get("hello")}) == 2,
                         timeout=120, what="both agents driving")
            kids = children_of(launcher.pid)
            assert len(kids) == 3, kids                      # the world and two agents
            launcher.send_signal(signal.SIGKILL)
            launcher.wait(timeout=10)
            deadline = time.monotonic() + END_WITHIN_S
            while any(alive(k) for k in kids) and time.monotonic() < deadline:
                time.sleep(0.1)                              # polling /proc, bounded
            left = [k for k in kids if alive(k)]
            for k in left:                                   # do not leak them into the suite
                os.kill(k, signal.SIGKILL)
            assert not left, f"still running {END_WITHIN_S:.0f} s after the launcher died: {left}"
