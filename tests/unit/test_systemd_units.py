"""The systemd units of deploy/systemd are valid (systemd-analyze verify, warnings included),
the agent's gives numba the writable cache it needs as a dynamic user, and the program each
runs is in the shared environment file."""
import shutil
import subprocess
from pathlib import Path

import pytest

UNITS = Path(__file__).resolve().parents[2] / "deploy" / "systemd"
SERVICES = sorted(UNITS.glob("*.service"))


def settings(unit: Path) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in unit.read_text().splitlines():
        if "=" in line and not line.startswith(("#", "[")):
            key, value = line.split("=", 1)
            out.setdefault(key.strip(), []).append(value.strip())
    return out


@pytest.mark.skipif(shutil.which("systemd-analyze") is None,
                    reason="systemd-analyze is not installed (Debian package systemd; "
                           "`make sysdeps` installs it as root)")
@pytest.mark.parametrize("unit", SERVICES, ids=[u.name for u in SERVICES])
def test_systemd_analyze_verifies_the_unit_without_a_warning(unit):
    p = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True,
                       timeout=60, check=False)
    assert p.returncode == 0 and not (p.stdout + p.stderr).strip(), p.stdout + p.stderr


def test_the_agent_unit_gives_numba_a_writable_cache():
    s = settings(UNITS / "agv-agent@.service")
    assert s["DynamicUser"] == ["yes"]
    assert s["CacheDirectory"] == ["agv-fleet/%i"]       # one per AGV: per-instance users
    assert "NUMBA_CACHE_DIR=%C/agv-fleet/%i" in s["Environment"]   # %C: /var/cache
    assert '"$AGV_AGENT_BIN" --id "%i"' in s["ExecStart"][0]     # the robot's own entry point


def test_the_environment_file_names_the_agents_own_entry_point():
    env = dict(line.split("=", 1) for line in (UNITS / "agv-fleet.env").read_text().splitlines()
               if "=" in line and not line.startswith("#"))
    assert env["AGV_AGENT_BIN"].endswith("/bin/agv-agent")
    assert env["AGV_BIN"].endswith("/bin/agv-fleet")


def test_every_unit_reads_the_shared_environment_file():
    assert len(SERVICES) == 3
    for unit in SERVICES:
        assert settings(unit)["EnvironmentFile"] == ["/etc/agv-fleet/agv-fleet.env"]
