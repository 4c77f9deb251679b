"""A launcher that dies, even by SIGKILL, takes its world and agents with it: they watch a pipe
only it holds open (agv_agent/lifeline.py), not the scenario's end, minutes away."""
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from fleet import alive, bus_session, children_of, cli, running_fleet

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


def workers_of(pid: int) -> set[int]:
    """The multiprocessing pool workers among a process's children."""
    out = set()
    for k in children_of(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes():
                out.add(k)
        except OSError:
            pass
    return out


def test_sigterm_of_an_in_process_eval_ends_its_pool_workers(tmp_path):
    """A spawn pool's workers get no lifeline pipe; they watch their parent's pid instead."""
    eval_ = subprocess.Popen(cli("eval", "crossings", "--n", "1", "--cases", "swap,pillars",
                                 "--map", "prior", "--in-process", "--jobs", "2",
                                 "--out", str(tmp_path)),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(workers_of(eval_.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)                                  # polling /proc, bounded
        kids = workers_of(eval_.pid)
        assert len(kids) == 2, kids
        eval_.send_signal(signal.SIGTERM)
        eval_.wait(timeout=10)
        deadline = time.monotonic() + END_WITHIN_S
        while any(alive(k) for k in kids) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [k for k in kids if alive(k)]
        for k in left:
            os.kill(k, signal.SIGKILL)
        assert not left, f"pool workers still running {END_WITHIN_S:.0f} s after: {left}"
    finally:
        if eval_.poll() is None:
            eval_.kill()
