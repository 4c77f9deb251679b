"""Write a scenario in Python, check it, save it as TOML and run it.

Two AGVs swap sides past a pillar. The run is the lockstep fleet in one process (the world's
core and both brains, no network), which gives the same summary as
`agv-fleet run OUT/swap.toml --out OUT/run` with real processes.

    python examples/02_scenario_in_python.py [OUT]            (default: runs/example-02)
"""
import json
import sys
from pathlib import Path

import tomli_w

from agv_tools.inprocess import InProcessFleet
from world_sim.scenario import ScenarioError, parse_scenario

SCENARIO = {
    "name": "swap-past-a-pillar",
    "description": "two AGVs swap sides past one pillar",
    "duration_s": 60.0,
    "seed": 7,
    "world": {"bounds": [-1.0, -2.0, 7.0, 2.0]},
    "mapping": {"kind": "prior"},          # plan on the floor plan (no cameras): quick
    "obstacles": [{"type": "cylinder", "center": [3.0, 0.1], "radius": 0.4}],
    "agents": [
        {"id": "agv1", "start": [0.0, 0.0], "goal": [6.0, 0.0], "priority": 2},
        {"id": "agv2", "start": [6.0, 0.0], "goal": [0.0, 0.0], "priority": 1},
    ],
}


def main(out="runs/example-02"):
    out = Path(out)
    try:
        sc = parse_scenario(SCENARIO, "swap.toml")     # the checks a scenario file gets
    except ScenarioError as exc:
        sys.exit(f"error: {exc}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "swap.toml").write_text(tomli_w.dumps(SCENARIO))   # for `agv-fleet run`
    summary = InProcessFleet(sc).run()
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    for agv, a in summary["agents"].items():
        print(f"{agv}: reached={a['reached']} in {a['time_s']} s, path {a['path_length_m']} m")
    print(f"success={summary['success']}  min separation {summary['min_separation_m']} m  "
          f"-> {out / 'summary.json'}")
    return summary


if __name__ == "__main__":
    main(*sys.argv[1:2])
