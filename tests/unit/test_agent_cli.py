"""`agv-fleet agent` flags that act on the process before it joins a fleet."""
import subprocess
import sys


def test_the_agent_refuses_a_cpu_it_may_not_use():
    p = subprocess.run([sys.executable, "-m", "agv_tools.cli", "agent", "--id", "agv1",
                        "--cpu", "4096"], capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode == 2, p.stderr
    assert "--cpu 4096" in p.stderr and "nproc" in p.stderr
