"""How the fleet's cost grows with N: warehouse floors at constant density, N AGV processes.

One JSON object {"rows": [{agents, missed_fraction, cycle_ms_p50, cycle_ms_p99, rss_mb,
msgs_in_per_agent_s, latency_ms_p99, ...}, ...]}:
- missed_fraction: realtime, the share of (tick, agent) pairs whose command had not reached the
  world by the next period; lockstep, the share of agent cycles longer than the period;
- cycle_ms: the agent process's CPU time per control cycle (all its threads), median of the
  agents' p50 and the largest p99;
- rss_mb: peak resident memory of the largest agent process; pss_mb_mean: an agent's
  proportional set size at the end (shared library pages split between the processes that
  map them: what N agents add to the box), mean over agents;
- msgs_in_per_agent_s: messages an agent receives per sim second (mean over agents);
- latency_ms_p99: state latency from a neighbour's publish to the receiving agent's planner,
  the p99 over every delivery in the fleet (pooled histograms, agv_agent.latency: read at the
  upper edge of a 6 % bin); latency_ms_p99_worst_agent: the largest of the agents' own p99s
  (one machine's wall clock, so no clock offset);
- cpu_ms_per_cycle: where an agent's CPU goes, mean per cycle (median agent): the process,
  and the control thread's AgentBrain.step with its map / plan / track stages (the rest of
  the process is message handling in Zenoh's threads and the runtime loop);
- context_switches_per_agent_s, os_threads_per_agent: an agent process's thread switches per
  sim second (every thread, from getrusage) and its OS threads, means over the agents;
- world_cpu_ms_per_tick: the world process's CPU time per control period;
- steal_ms, steal_stalls: CPU time stolen from this (virtual) machine by its host during the
  run, and the 100 ms windows with >= 50 ms stolen: every process stalls in those, whatever
  the fleet does, so they set a floor under missed_fraction on a shared VM;
- jitter_ms_p50/p99/p999: how late a light thread of the bench process wakes from 1 ms
  sleeps during the run, the machine's scheduling floor under any latency
  (agv_tools.bench.host).
"""
from __future__ import annotations

import shutil
import tempfile
import threading
from pathlib import Path

import numpy as np
import tomli_w
from agv_tools.bench.host import JitterMeter, StealMeter

from agv_agent.kinds import MAP_KINDS


def add_arguments(parser) -> None:
    parser.add_argument("--agents", default="4,8,16,32", help="fleet sizes (default 4,8,16,32)")
    parser.add_argument("--realtime", action="store_true", help="wall clock (the targets' mode)")
    parser.add_argument("--seconds", type=float, default=20.0,
                        help="sim seconds per fleet size (default 20)")
    parser.add_argument("--map", dest="map_kind", choices=MAP_KINDS, default=None,
                        help="default: camera (the scenario default)")
    parser.add_argument("--record", action="store_true", help="also record fleet.mcap")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="keep each fleet's run folder as DIR/agentsN (summary.json, logs, "
                             "fleet.mcap with --record; `agv-fleet trace` reads it)")
    parser.add_argument("--phases", choices=("staggered", "aligned"), default="staggered",
                        help="realtime control phases (default staggered)")
    parser.add_argument("--pixel-stride", type=int, default=None, metavar="N",
                        help="[mapping] pixel_stride of every AGV (default: the scenario's, 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--agent-nice", type=int, default=None, metavar="N",
                        help="the agents' nice level (default: the launcher's, 5)")
    parser.add_argument("--pin-agents", action="store_true",
                        help="agent k on CPU k mod the CPUs (Linux), as `run --pin-agents`")
    from agv_tools.cli import add_set_argument

    add_set_argument(parser)


def run(args) -> dict:
    from agv_tools.launcher import RunOptions, run_fleet

    from world_sim.scenario import checked_settings, load_scenario
    from world_sim.warehouse import warehouse

    rows = []
    for n in [int(x) for x in str(args.agents).split(",") if x]:
        # keep each fleet's run folder (summary, logs, log if --record) with --out; without
        # it, a scratch folder that is removed unless the run failed: the error names its logs
        base = Path(args.out) / f"agents{n}" if args.out \
            else Path(tempfile.mkdtemp(prefix=f"agv-bench-fleet{n}-"))
        try:
            (base / "run").mkdir(parents=True, exist_ok=True)
            path = base / "run" / "scenario.toml"     # where `agv-fleet trace` looks
            data = warehouse(n, args.seed, duration_s=args.seconds)
            if args.pixel_stride:
                data["mapping"] = {"pixel_stride": args.pixel_stride}
            data = checked_settings(data, args.set, f"warehouse --agents {n}")
            path.write_text(tomli_w.dumps(data))
            sc = load_scenario(str(path)).with_overrides(mapping=args.map_kind)
            opts = RunOptions(scenario_arg=str(path), out=base / "run",
                              realtime=args.realtime, map=args.map_kind, record=args.record,
                              progress=False, quiet=True, start_timeout_s=300.0,
                              phases=args.phases if args.realtime else None)
            if args.agent_nice is not None:
                opts.agent_nice = args.agent_nice
            opts.pin_agents = args.pin_agents
            with StealMeter() as steal, JitterMeter() as jitter:
                code, s = run_fleet(sc, opts, threading.Event())
        except BaseException:      # bad --set, Ctrl-C: no scratch folder left behind
            if not args.out:
                shutil.rmtree(base, ignore_errors=True)
            raise
        per = {} if s is None else {
            i: a for i, a in s["timing"]["agents"].items() if a.get("cycles")}
        error = None
        if code != 0 or s is None:
            error = f"run failed (exit {code})"
        elif s["end_reason"] == "start_timeout" or not per:
            error = f"the fleet did not start ({s['end_reason']}; exit codes " \
                    f"{s.get('exit_codes')})"
        if error is not None:
            rows.append({"agents": n, "error": error, "logs": str(base / "run" / "logs")})
            continue
        if not args.out:
            shutil.rmtree(base, ignore_errors=True)
        sim = max(s["sim_time_s"], 1e-9)
        ticks = max(1.0, sim * sc.control_hz)
        if args.realtime:
            missed = s["timing"]["deadline_misses"] / (ticks * n)
        else:
            missed = sum((a["missed_cycles"] or 0) for a in per.values()) / max(
                1.0, sum((a["cycles"] or 0) for a in per.values()))

        def col(key, per=per):
            return [a[key] for a in per.values() if a.get(key) is not None]

        rows.append({
            "agents": n, "mode": "realtime" if args.realtime else "lockstep",
            "phases": args.phases if args.realtime else None,
            "missed_fraction": round(missed, 4),
            "cycle_ms_p50": round(float(np.median(col("cpu_ms_p50"))), 3),
            "cycle_ms_p99": round(float(max(col("cpu_ms_p99"))), 3),
            "rss_mb": round(float(max(col("rss_mb"))), 1),
            # the same memory with shared pages (libraries) split between the processes
            "pss_mb_mean": round(float(np.mean(col("pss_mb"))), 1) if col("pss_mb") else None,
            "msgs_in_per_agent_s": round(float(np.mean(col("msgs_in"))) / sim, 1),
            "latency_ms_p99": s["timing"].get("latency_ms_p99_fleet"),
            "latency_ms_p50": s["timing"].get("latency_ms_p50_fleet"),
            "latency_ms_p99_worst_agent": round(float(max(col("latency_ms_p99"))), 3),
            # mean CPU per control cycle [ms], median over the agents: the whole process
            # (every thread), and the control thread's stages of AgentBrain.step
            "cpu_ms_per_cycle": {
                k: round(float(np.median(col(key))), 3) if col(key) else None
                for k, key in (("process", "cpu_ms_mean"), ("step", "step_cpu_ms_mean"),
                               ("map", "map_cpu_ms_mean"), ("plan", "plan_cpu_ms_mean"),
                               ("track", "track_cpu_ms_mean"))},
            "state_subscriptions_mean": round(float(np.mean(col("state_subscriptions"))), 2),
            # thread switches of an agent process per sim second and its OS threads (means)
            "context_switches_per_agent_s": round(float(np.mean(col("context_switches")))
                                                  / sim, 1) if col("context_switches") else None,
            "os_threads_per_agent": round(float(np.mean(col("os_threads"))), 1)
            if col("os_threads") else None,
            # the CPUs an agent may run on: 1 with --pin-agents
            "cpus_per_agent": max(col("cpus_allowed")) if col("cpus_allowed") else None,
            "world_cpu_ms_per_tick": s["timing"].get("world_cpu_ms_per_tick"),
            # CPU time the hypervisor took from this VM during the run, and the 100 ms windows
            # in which it took >= 50 ms (the whole fleet stalls then; each costs ~N misses)
            "steal_ms": steal.total_ms, "steal_stalls": steal.stalls,
            # how late a light thread here wakes from a 1 ms sleep (cyclictest-like): the
            # machine's own scheduling floor under this load, which no message beats
            **jitter.result(),
            "watchdog_stops": s["timing"].get("watchdog_stops"),
            "sim_s": s["sim_time_s"], "rtf": s["timing"]["rtf"],
            "collisions": len(s["collisions"]),
        })
    return {"map": args.map_kind or "camera", "settings": list(args.set),
            "agent_nice": args.agent_nice if args.agent_nice is not None
            else RunOptions.agent_nice, "pin_agents": args.pin_agents, "rows": rows}
