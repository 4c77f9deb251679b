"""Real-time factor of a lockstep fleet run (sim seconds per wall second, start-up excluded)."""
from __future__ import annotations

import tempfile
import threading
from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument("--scenario", default="paper-random", help="default: paper-random")
    from agv_agent.kinds import MAP_KINDS, TRACKER_KINDS
    from agv_agent.planner.registry import choices_text

    parser.add_argument("--planner", default=None, metavar="NAME", help=choices_text())
    parser.add_argument("--map", dest="map_kind", default=None, choices=MAP_KINDS)
    parser.add_argument("--tracker", default=None, choices=TRACKER_KINDS)
    parser.add_argument("--repeats", type=int, default=3, help="runs; the median is reported")
    parser.add_argument("--record", action="store_true", help="also write fleet.mcap")


def run(args) -> dict:
    import numpy as np
    from agv_tools.launcher import RunOptions, run_fleet

    from world_sim.scenario import load_scenario

    sc = load_scenario(args.scenario).with_overrides(planner=args.planner, mapping=args.map_kind,
                                                     tracker=args.tracker)
    rtfs, walls, sims = [], [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            opts = RunOptions(scenario_arg=args.scenario, out=Path(tmp), planner=args.planner,
                              map=args.map_kind, tracker=args.tracker, record=args.record,
                              progress=False, quiet=True)
            code, summary = run_fleet(sc, opts, threading.Event())
            if code != 0 or summary is None:
                raise SystemExit(f"bench lockstep: the run failed (exit {code})")
            rtfs.append(summary["timing"]["rtf"])
            walls.append(summary["timing"]["wall_s"])
            sims.append(summary["sim_time_s"])
    return {"scenario": args.scenario, "agents": len(sc.agents),
            "planner": sc.agents[0].kinds["planner"], "map": sc.agents[0].kinds["mapping"],
            "rtf": float(np.median(rtfs)), "rtf_runs": rtfs, "wall_s_median": float(
                np.median(walls)), "sim_s_median": float(np.median(sims)),
            "repeats": args.repeats}
