"""examples/04: plain zenoh-python watches a live fleet (a world and an agent process over
Zenoh on loopback, explicit endpoints, multicast scouting off) until the run ends."""
import subprocess
import sys
from pathlib import Path

import pytest
from agv_tools.launcher import free_port
from fleet import cli, processes

pytestmark = pytest.mark.integration

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "04_watch_a_live_fleet.py"


def test_04_plain_zenoh_watches_a_fleet_run_to_its_end(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # the world waits for the watcher's liveliness token, so it sees the run from its start
    with processes(cli("world", "pillar", "--map", "prior", "--listen", endpoint,
                       "--require", "watcher"), logdir=tmp_path) as (world,):
        watcher = subprocess.Popen([sys.executable, str(EXAMPLE), endpoint],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            with processes(cli("agent", "--id", "agv1", "--connect", endpoint,
                               "--listen", "tcp/127.0.0.1:0"), logdir=tmp_path / "agent"):
                out, err = watcher.communicate(timeout=180)
        finally:
            if watcher.poll() is None:
                watcher.kill()
                watcher.communicate()
        assert world.wait(timeout=60) == 0
    assert watcher.returncode == 0, (out, err)
    lines = out.splitlines()
    assert any(line.startswith("t=") and "agv1 at" in line for line in lines), (out, err)
    # states and events come on different keys, in no fixed order between them
    assert "arrived agv1" in out and any(line.endswith("run_end ") for line in lines), out
