"""`agv-fleet`: every command of the toolkit. Parsing only; each command's work lives in its
module, behind a `main(...)` that takes plain values (so tests call it without a shell).

Exit codes: 0 done, 1 internal failure, 2 bad input (scenario, flags), 130 interrupted.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
import threading
from pathlib import Path

BENCHES = {  # name -> module under agv_tools.bench
    "planner": "planner", "lockstep": "lockstep", "mpc": "mpc", "perception": "perception",
    "recorder": "recorder", "fleet": "fleet", "host": "host", "nav": "nav",
}
# commands whose module provides add_arguments(parser) and main(args) -> int
PLUGIN_COMMANDS = {
    "record": ("record_cli", "record fleet traffic to an MCAP file"),
    "replay": ("replay", "re-publish a recorded MCAP log onto Zenoh"),
    "view": ("viewer", "convert an MCAP log to a rerun recording (.rrd)"),
    "summarize": ("summarize_cli", "recompute summary.json from an MCAP log"),
    "trace": ("trace", "re-run one AGV's brain on its recorded inputs: why it did what it did"),
    "export": ("export", "export an MCAP log for Foxglove (JSON or well-known schemas) or ROS 2"),
    "export-map": ("map_export", "write an AGV's recorded 2D map as map_server PGM + YAML"),
    "eval": ("evaluate", "batch evaluation: planners side by side on the paper, random, "
                         "dropout, warehouse and crossings suites"),
    "inject": ("inject", "inject a fault into a running fleet"),
    "router": ("router", "run a Zenoh router (rendezvous for clients on a LAN)"),
    "secure": ("secure", "generate credentials, an ACL and per-process Zenoh configs"),
    "compare": ("compare", "compare two evaluations run by run: which floors got faster"),
    "results": ("results", "render the committed result files (docs/results) into the docs"),
    "docs": ("docs", "write the generated docs (docs/protocol.md, docs/scenarios.md)"),
}


GENERATED = {"warehouse": "shelf rows, single- and two-lane aisles; size grows with --agents N"}


def _materialise(arg: str, agents: int | None, seed: int | None, out: Path,
                 settings=()) -> str:
    """A generated scenario (`warehouse`), or any scenario changed by `--set`, becomes a TOML
    file in the run's folder, so the world process, a later rerun and the user all read the
    same scenario."""
    import tomli_w

    from world_sim.scenario import ScenarioError, checked_settings, scenario_data

    if arg not in GENERATED and agents is not None:
        print(f"error: --agents applies to generated scenarios ({', '.join(GENERATED)}), "
              f"not to {arg}", file=sys.stderr)
        raise SystemExit(2)
    if arg not in GENERATED and not settings:
        return arg
    try:
        if arg in GENERATED:
            from world_sim.warehouse import warehouse

            n = 8 if agents is None else agents
            if n < 1:
                print("error: --agents must be >= 1", file=sys.stderr)
                raise SystemExit(2)
            data = warehouse(n, seed or 0)
        else:
            data, _ = scenario_data(arg)
        data = checked_settings(data, settings, arg)   # before the run's folder exists
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    out.mkdir(parents=True, exist_ok=True)
    path = out / "scenario.toml"
    path.write_text(tomli_w.dumps(data))
    return str(path)


def keep_scenario(arg: str, out: Path) -> Path:
    """The run's folder keeps the scenario it ran as scenario.toml (a built-in's or a file's
    copy; a generated or `--set` one is already there), so that folder alone is enough to
    trace or rerun the run, whatever becomes of the file, and a file left by an earlier run
    into the same folder does not stand for this one."""
    import tomli_w

    from world_sim.scenario import scenario_data

    kept = out / "scenario.toml"
    if kept.exists() and Path(arg).exists() and kept.samefile(arg):
        return kept
    data, source = scenario_data(arg)
    text = source.read_text()
    if "name" not in data:      # the copy's own stem ("scenario") would rename the run
        text = tomli_w.dumps({"name": source.stem}) + text
    out.mkdir(parents=True, exist_ok=True)
    kept.write_text(text)
    return kept


def add_set_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                   help="change a fleet-wide scenario parameter, repeatable: e.g. "
                        "planner.replan_every=2, mapping.pixel_stride=2 (tables: planner, "
                        "tracker, mapping, camera, localisation, robot)")


def _scenario_or_exit(arg: str, **overrides):
    from world_sim.scenario import ScenarioError, load_scenario, warn

    try:
        sc = load_scenario(arg)
        warn(sc)
        return sc.with_overrides(**overrides)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def _add_kind_flags(p: argparse.ArgumentParser) -> None:
    from agv_agent.planner.registry import DEFAULT_PLANNER, choices_text
    from agv_agent.kinds import MAP_KINDS, TRACKER_KINDS
    from world_sim.scenario import RADIO_KINDS

    p.add_argument("--planner", metavar="NAME",
                   help=f"planner for every AGV: {choices_text()} (a class in your own "
                        f"module; default: the scenario's, else {DEFAULT_PLANNER})")
    p.add_argument("--tracker", choices=TRACKER_KINDS,
                   help="mpc: track the DWA plan with the OSQP MPC; none: drive the DWA command")
    p.add_argument("--map", choices=MAP_KINDS, dest="map_kind",
                   help="camera: build the map from the depth camera; prior: the floor plan")
    p.add_argument("--seed", type=int, help="override the scenario seed")
    p.add_argument("--radio", choices=RADIO_KINDS,
                   help="sim: range-limited simulated link (default); real: no filter")


def _overrides(args) -> dict:
    return dict(seed=args.seed, radio=args.radio, planner=args.planner, tracker=args.tracker,
                mapping=args.map_kind)


# ------------------------------------------------------------------------- commands
def cmd_scenarios(args) -> int:
    from world_sim.scenario import ScenarioError, builtin_names, load_scenario

    for name in builtin_names():
        try:
            sc = load_scenario(name)
            print(f"{name:<24} {len(sc.agents):>2} AGVs  {sc.description}")
        except ScenarioError as exc:
            print(f"{name:<24} BROKEN: {exc}")
    for name, text in GENERATED.items():
        print(f"{name:<24}  N AGVs  generated: {text}")
    return 0


def cmd_run(args) -> int:
    from agv_tools.launcher import RunOptions, load_hint, print_table, run_fleet

    from agv_agent.lifeline import install_stop_handlers

    scenario = _materialise(args.scenario, args.agents, args.seed, Path(args.out), args.set)
    sc = _scenario_or_exit(scenario, **_overrides(args))
    keep_scenario(scenario, Path(args.out))
    from agv_agent.node import cpus_allowed     # the CPUs this box lets the fleet use

    hint = load_hint(sc, cpus_allowed()) if args.realtime and not args.quiet else None
    if hint:
        print(hint, file=sys.stderr)
    stop = threading.Event()
    install_stop_handlers(stop)
    opts = RunOptions(scenario_arg=scenario, out=Path(args.out), ns=args.ns,
                      realtime=args.realtime, seed=args.seed, planner=args.planner,
                      tracker=args.tracker, map=args.map_kind, radio=args.radio,
                      record=not args.no_record, rerun=args.rerun, quiet=args.quiet,
                      foxglove_port=args.foxglove,
                      foxglove_mcap=Path(args.foxglove_mcap) if args.foxglove_mcap else None,
                      plan_scores=args.plan_scores, profile=args.profile,
                      phases=args.phases, pin_agents=args.pin_agents)
    code, summary = run_fleet(sc, opts, stop)
    if summary is not None and not args.quiet:
        print_table(summary, Path(args.out))
    return code


def _watch_lifeline(args) -> None:
    if args.lifeline is not None:
        from agv_agent.lifeline import watch

        watch(args.lifeline)


def cmd_world(args) -> int:
    from agv_agent.compute_threads import one_compute_thread
    from agv_agent.heap import keep_freed_memory
    from agv_agent.lifeline import install_stop_handlers
    from agv_agent.transport import config_from_args
    from world_sim.node import WorldOptions, run_world

    keep_freed_memory()     # no page faults on every tick's temporaries (agv_agent/heap.py)
    one_compute_thread()    # no worker-thread wake-ups per call (agv_agent/compute_threads.py)
    sc = _scenario_or_exit(args.scenario, **_overrides(args))
    stop = threading.Event()
    install_stop_handlers(stop)
    _watch_lifeline(args)
    opts = WorldOptions(ns=args.ns, mode="realtime" if args.realtime else "lockstep",
                        start_timeout_s=args.start_timeout, step_timeout_s=args.step_timeout,
                        require=tuple(args.require), phases=args.phases,
                        profile=args.profile)
    return run_world(sc, config_from_args(args), opts, stop)


def cmd_bench(args) -> int:
    from world_sim.scenario import ScenarioError

    try:
        result = args.bench_module.run(args)
    except ScenarioError as exc:        # a bad --set, named
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from agv_tools.provenance import provenance

    # where the numbers came from, so a committed file renders with it (`agv-fleet results`)
    print(json.dumps({**result, "provenance": provenance()} if isinstance(result, dict)
                     else result))
    return 0


# ------------------------------------------------------------------------- parser
def _optional_module(name: str):
    """A command's module, or None while it is not part of this build."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            return None
        raise


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole CLI. Plugin and bench modules are imported only when their command is the one
    being run (or for the top-level help), so `agent` and `world` start quickly."""
    from agv_agent import cli as agent_cli
    from agv_agent.transport import add_zenoh_arguments

    words = [w for w in (argv if argv is not None else sys.argv[1:]) if not w.startswith("-")]
    command = words[0] if words else None

    parser = argparse.ArgumentParser(
        prog="agv-fleet",
        description="Decentralised multi-AGV fleet: one process per AGV (improved DWA + MPC), "
                    "one world process, Zenoh in between.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("run", help="run a scenario: world + one process per AGV, then summarise",
                       description="Start the world and one agent process per AGV on loopback, "
                                   "show progress, and write DIR/summary.json, DIR/fleet.mcap, "
                                   "DIR/trajectories.png and DIR/scenario.toml (the scenario "
                                   "as it ran). Exit 0 when the run completed "
                                   "(whatever its outcome), 2 on bad input, 1 on failure.")
    p.add_argument("scenario", help="built-in name (see `agv-fleet scenarios`), `warehouse`, "
                                    "or a TOML path")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--realtime", action="store_true",
                   help="run on the wall clock instead of lockstep")
    p.add_argument("--ns", default="agv", help="key prefix (default: agv)")
    p.add_argument("--no-record", action="store_true", help="do not write fleet.mcap")
    p.add_argument("--rerun", metavar="DEST",
                   help="stream live to rerun: a .rrd path, or 'spawn'/'connect' for a viewer")
    p.add_argument("--foxglove", nargs="?", type=int, const=8765, metavar="PORT",
                   help="serve the run live to Foxglove (WebSocket, ws://127.0.0.1:PORT, "
                        "default 8765); writes OUT/foxglove-layout.json to open it with")
    p.add_argument("--foxglove-mcap", metavar="PATH",
                   help="also write the run in Foxglove's well-known schemas to PATH (.mcap)")
    p.add_argument("--quiet", action="store_true", help="no progress, no table")
    p.add_argument("--plan-scores", action="store_true",
                   help="agents add every sample's per-critic scores to their plan messages "
                        "(for the viewer; costs about half the fleet's CPU)")
    p.add_argument("--agents", type=int, metavar="N",
                   help="generated scenarios (warehouse): number of AGVs (default 8)")
    p.add_argument("--phases", choices=("staggered", "aligned"), default=None,
                   help="with --realtime: the agents' control phases (default staggered)")
    p.add_argument("--pin-agents", action="store_true",
                   help="agent k runs on CPU k mod the CPUs (Linux; the world floats): no "
                        "agent migrates between cores (helps an overloaded realtime fleet)")
    p.add_argument("--profile", action="store_true",
                   help="the world and every agent write a cProfile (thread CPU time) of "
                        "their loops to OUT/profile/NAME.prof (read with `python -m pstats`)")
    _add_kind_flags(p)
    add_set_argument(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("world", help="run the world process (physics, cameras, radio)")
    p.add_argument("scenario", help="built-in name or TOML path")
    p.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep")
    p.add_argument("--start-timeout", type=float, default=120.0,
                   help="seconds to wait for every agent to join (default 120)")
    p.add_argument("--step-timeout", type=float, default=10.0,
                   help="lockstep: seconds to wait for a silent agent (default 10)")
    p.add_argument("--require", action="append", default=[], metavar="NAME",
                   help="also wait for the liveliness token alive/NAME before starting")
    p.add_argument("--phases", choices=("staggered", "aligned"), default="staggered",
                   help="realtime: spread the agents' control cycles over the period "
                        "(staggered, default) or sense every agent at once (aligned)")
    p.add_argument("--profile", metavar="FILE",
                   help="write a cProfile of the main loop to FILE at exit")
    p.add_argument("--lifeline", type=int, default=None, metavar="FD",
                   help="stop when this inherited pipe closes (`agv-fleet run` passes one, so "
                        "that its children end when it does, even killed by SIGKILL)")
    _add_kind_flags(p)
    add_zenoh_arguments(p)
    p.set_defaults(func=cmd_world)

    p = sub.add_parser("agent", help="run one AGV (gets its config from the world); the same "
                                     "as `agv-agent`", description=agent_cli.__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    agent_cli.add_arguments(p)
    p.set_defaults(func=agent_cli.run)

    p = sub.add_parser("bench", help="benchmarks that print one JSON object")
    bsub = p.add_subparsers(dest="bench", required=True, metavar="NAME")
    for name, module in BENCHES.items():
        if command != "bench" or (len(words) > 1 and words[1] != name):
            bsub.add_parser(name)
            continue
        mod = _optional_module(f"agv_tools.bench.{module}")
        if mod is None:
            continue
        bp = bsub.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0]
                             if mod.__doc__ else None)
        mod.add_arguments(bp)
        bp.set_defaults(func=cmd_bench, bench_module=mod)

    for name, (module, help_text) in PLUGIN_COMMANDS.items():
        if command not in (None, name):
            if importlib.util.find_spec(f"agv_tools.{module}") is not None:
                sub.add_parser(name, help=help_text)
            continue
        mod = _optional_module(f"agv_tools.{module}")
        if mod is None:
            continue
        p = sub.add_parser(name, help=help_text, description=(mod.__doc__ or help_text),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(func=mod.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser(argv).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
