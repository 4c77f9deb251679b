"""An agent as a service runs it: another user than the install's owner, a read-only copy of
the install, no writable HOME. numba cannot write its kernel cache there, so the agent compiles
the kernels uncached with one warning (agv_agent/jit_cache.py) and takes part in the run; given
a writable NUMBA_CACHE_DIR, as the systemd unit gives it, it caches them there instead."""
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import pytest
from agv_tools.launcher import free_port
from fleet import bus_session, cli, processes

from agv_agent.jit_cache import NO_CACHE_HINT

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]
NOBODY = 65534                    # Debian's unprivileged user and group `nobody` / `nogroup`
PACKAGES = {"agv_agent": "agv_agent", "world_sim": "world_sim", "agv_tools": "tools"}

SCENARIO = """
name = "two-services"
duration_s = 8.0
seed = 4
[world]
bounds = [-1.0, -2.5, 8.0, 2.5]
[[obstacles]]
type = "cylinder"
center = [3.0, 0.05]
radius = 0.4
[[agents]]
id = "agv1"
start = [0.0, 0.5, 0.0]
goal = [6.0, 0.5]
[[agents]]
id = "agv2"
start = [0.0, -1.2, 0.0]
goal = [6.0, -1.2]
"""


@pytest.fixture
def readonly_install():
    """A venv as an operator makes one (the system's Python, owned by root), holding the
    project's packages as an installer lays them out, read-only, in a folder every user can
    read (pytest's tmp_path is root's alone, and so is this interpreter under /root). The
    third-party packages come from the test's own environment through a .pth line."""
    if os.geteuid() != 0:
        pytest.skip("runs the agent as user nobody, which needs root (CI runs as root)")
    system_python = shutil.which("python3", path="/usr/bin")
    here = f"{sys.version_info.major}.{sys.version_info.minor}"
    if system_python is None or subprocess.run(
            [system_python, "-c", f"import sys, venv; assert sys.version.startswith('{here}.')"],
            capture_output=True, check=False).returncode:
        pytest.skip(f"needs the system's /usr/bin/python3 {here} with venv (Debian python3-venv)"
                    " to build an install every user can run")
    base = Path(tempfile.mkdtemp(prefix="agv-readonly-"))
    try:
        venv = base / "venv"
        subprocess.run([system_python, "-m", "venv", "--without-pip", str(venv)], check=True,
                       timeout=120)
        site = venv / "lib" / f"python{here}" / "site-packages"
        (site / "agv-fleet-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
        for name, src in PACKAGES.items():
            shutil.copytree(ROOT / src, site / name,
                            ignore=shutil.ignore_patterns("__pycache__"))
        cache = base / "numba-cache"          # what the unit's CacheDirectory= is
        cache.mkdir()
        os.chown(cache, NOBODY, NOBODY)
        for f in venv.rglob("*"):
            if f.is_file() and not f.is_symlink():
                f.chmod(0o555 if f.parent.name == "bin" else 0o444)
        for d in [base, venv, *[p for p in venv.rglob("*") if p.is_dir()]]:
            d.chmod(0o555)
        yield venv / "bin" / "python", site, cache
    finally:
        for d in [base, *base.rglob("*")]:
            if d.is_dir() and not d.is_symlink():
                d.chmod(0o755)
        shutil.rmtree(base)


def as_nobody(python: Path, *argv: str, **env: str) -> list[str]:
    # in /, as systemd starts a service: not in the checkout, whose packages would shadow ours
    return ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups",
            "env", "-i", "-C", "/", "HOME=/nonexistent", "PATH=/usr/bin:/bin",
            "PYTHONUNBUFFERED=1",
            *[f"{k}={v}" for k, v in env.items()], str(python), *argv]


def test_a_non_root_agent_on_a_read_only_install_takes_part_in_a_fleet_run(tmp_path,
                                                                           readonly_install):
    python, site, cache = readonly_install
    where = subprocess.run(as_nobody(python, "-c", "import agv_agent, agv_tools, os; "
                                     "print(agv_agent.__file__, agv_tools.__file__, os.getuid(),"
                                     " os.access(os.path.expanduser('~'), os.W_OK))"),
                           capture_output=True, text=True, timeout=120, check=False)
    assert where.returncode == 0, f"user nobody cannot import the install (is {ROOT} " \
        f"readable by every user?): {where.stderr}"
    ours, tools, uid, home_writable = where.stdout.split()
    assert ours.startswith(str(site)) and tools.startswith(str(site))
    assert uid == str(NOBODY) and home_writable == "False"

    scenario = tmp_path / "two.toml"
    scenario.write_text(SCENARIO)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    agent = ["-m", "agv_tools.cli", "agent", "--connect", endpoint,
             "--listen", "tcp/127.0.0.1:0", "--config-timeout", "240"]
    world = cli("world", str(scenario), "--listen", endpoint, "--start-timeout", "240")
    with processes(world, as_nobody(python, *agent, "--id", "agv1"),
                   as_nobody(python, *agent, "--id", "agv2", NUMBA_CACHE_DIR=str(cache)),
                   logdir=tmp_path / "logs") as (pw, p1, p2), bus_session(endpoint) as bus:
        end = bus.wait_for(lambda b: b.events("run_end"), 400, "the run to end")[0]
        finals = bus.wait_for(
            lambda b: {m["id"] for _, m in b.of_type("stats") if m.get("final")} >= {"agv1",
                                                                                   "agv2"},
            60, "both agents' final stats")
        assert finals
        assert p1.wait(timeout=60) == 0 and p2.wait(timeout=60) == 0 and pw.wait(timeout=60) == 0
        driven = {m["id"] for _, m in bus.of_type("state") if not m.get("hello") and m["v"] > 0.1}
    assert driven == {"agv1", "agv2"}, "an agent did not drive"
    assert end["detail"]["reason"] in ("all_arrived", "timeout")
    log1 = (tmp_path / "logs" / "p1.log").read_text()
    log2 = (tmp_path / "logs" / "p2.log").read_text()
    assert log1.count(NO_CACHE_HINT) == 1, log1            # one warning, no crash
    assert NO_CACHE_HINT not in log2, log2
    cached = [p.name for p in cache.rglob("*.nbi")]        # numba's index files, per kernel
    assert len(cached) >= 4, cached                        # the four map kernels
    assert not list(site.rglob("__pycache__"))             # nothing written into the install
