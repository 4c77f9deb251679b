"""`agv-agent` (or `python -m agv_agent`): one AGV's process, all a robot runs.

It imports nothing of the simulator or the toolkit: the agent finds the world on Zenoh, asks it
for its config ({ns}/sim/ID/config) and drives from there. `agv-fleet agent` is the same
command, for a developer's machine.

Exit codes: 0 done, 1 internal failure, 2 bad input, 130 interrupted.
"""
from __future__ import annotations

import argparse
import os
import sys
import threading


def add_arguments(p: argparse.ArgumentParser) -> None:
    from agv_agent.transport import add_zenoh_arguments

    p.add_argument("--id", required=True, help="the AGV's id in the scenario")
    p.add_argument("--config-timeout", type=float, default=60.0,
                   help="seconds to look for the world at start (default 60)")
    p.add_argument("--world-timeout", type=float, default=15.0,
                   help="exit when the world is silent this long (default 15)")
    p.add_argument("--start-timeout", type=float, default=120.0,
                   help="after joining, wait this long for the world's first tick while the "
                        "rest of the fleet joins (default 120)")
    p.add_argument("--plan-scores", action="store_true",
                   help="add every sample's per-critic scores to the plan messages")
    p.add_argument("--profile", metavar="FILE",
                   help="write a cProfile of the control loop to FILE at exit")
    p.add_argument("--nice", type=int, default=0, metavar="N",
                   help="lower this process's CPU priority by N (the launcher uses 5 so that "
                        "the world and the recorder keep real time next to N agents)")
    p.add_argument("--cpu", type=int, default=None, metavar="K",
                   help="run this process on CPU K only (Linux; `run --pin-agents` gives "
                        "agent k CPU k mod the CPUs)")
    p.add_argument("--lifeline", type=int, default=None, metavar="FD",
                   help="stop when this inherited pipe closes (`agv-fleet run` passes one, so "
                        "that its children end when it does, even killed by SIGKILL)")
    add_zenoh_arguments(p)


def run(args) -> int:
    from agv_agent.compute_threads import one_compute_thread
    from agv_agent.heap import keep_freed_memory
    from agv_agent.jit_cache import warm
    from agv_agent.lifeline import install_stop_handlers, watch
    from agv_agent.node import AgentOptions, run_agent
    from agv_agent.protocol import valid_agent_id
    from agv_agent.transport import config_from_args

    if not valid_agent_id(args.id):
        print(f"error: --id {args.id!r}: letters, digits, '-' and '_' only", file=sys.stderr)
        return 2
    keep_freed_memory()     # no page faults on every cycle's temporaries (agv_agent/heap.py)
    one_compute_thread()    # no worker-thread wake-ups per call (agv_agent/compute_threads.py)
    warm()                  # the compiled kernels loaded before the first cycle (jit_cache.py)
    if args.nice:
        # before any thread exists, so that zenoh's threads inherit it (Linux nice is per thread)
        os.nice(args.nice)
    if args.cpu is not None:
        # likewise before Zenoh's threads start: they inherit the affinity
        try:
            os.sched_setaffinity(0, {args.cpu})
        except (AttributeError, OSError, ValueError) as exc:
            print(f"error: --cpu {args.cpu}: {exc} (pinning needs Linux and a CPU this "
                  "process may use; see `nproc`)", file=sys.stderr)
            return 2
    stop = threading.Event()
    install_stop_handlers(stop)
    if args.lifeline is not None:
        watch(args.lifeline)
    opts = AgentOptions(agent_id=args.id, ns=args.ns, config_timeout_s=args.config_timeout,
                        world_timeout_s=args.world_timeout, start_timeout_s=args.start_timeout,
                        plan_scores=args.plan_scores,
                        profile=args.profile)
    return run_agent(opts, config_from_args(args), stop)


def build_parser(prog: str = "agv-agent") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog, description="Run one AGV: find the world on Zenoh, get this AGV's config "
                               "from it, and sense -> map -> plan -> track -> command each "
                               "control period until the run ends.")
    add_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except KeyboardInterrupt:
        return 130
