"""Every planner in real processes: ORCA and a user's own module:Class planner, end to end."""
import json
import os
import subprocess
import sys
import textwrap

import pytest
from fleet import RUN_TIMEOUT_S, run_fleet

pytestmark = pytest.mark.integration


def _keys(s: dict) -> dict:
    return {"top": set(s), "agents": {k: set(a) for k, a in s["agents"].items()},
            "timing_agents": {k: set(a) for k, a in s["timing"].get("agents", {}).items()}}


def test_paper_random_with_orca_completes_with_the_summary_keys_of_the_other_planners(
        tmp_path):
    orca = run_fleet("paper-random", tmp_path / "orca", "--planner", "orca")
    assert orca["planner"] == "orca" and orca["mode"] == "lockstep"
    assert all(code == 0 for code in orca["exit_codes"].values()), orca["exit_codes"]
    assert orca["end_reason"] == "all_arrived" and orca["success"], orca
    assert not orca["collisions"] and orca["min_separation_m"] > 0
    assert all(a["mpc_fallbacks"] == 0 for a in orca["agents"].values())
    baseline = run_fleet("paper-random", tmp_path / "baseline", "--planner", "baseline",
                         "--map", "prior")
    assert _keys(orca) == _keys(baseline)


USER_PLANNER = textwrap.dedent('''
    """Outside the project: the classic DWA, never faster than half its top speed."""
    import dataclasses

    from agv_agent.planner.dwa import BaselinePlanner


    class HalfSpeed(BaselinePlanner):
        def __init__(self, params, robot, floor):
            super().__init__(params, dataclasses.replace(robot, v_max=0.5 * robot.v_max), floor)
''')


def test_a_user_planner_module_in_the_working_directory_drives_every_agent_process(tmp_path):
    (tmp_path / "my_planners.py").write_text(USER_PLANNER)
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "agv_tools.cli", "run", "pillar", "--out",
                        str(out), "--quiet", "--map", "prior", "--planner",
                        "my_planners:HalfSpeed"], cwd=tmp_path, capture_output=True, check=False,
                       text=True, timeout=RUN_TIMEOUT_S,
                       env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["planner"] == "my_planners:HalfSpeed" and s["success"], s
    a = s["agents"]["agv1"]
    # half of v_max (0.8 m/s) at most: the run takes at least path length / 0.4 m/s
    assert a["time_s"] >= a["path_length_m"] / 0.4 - 1e-6
