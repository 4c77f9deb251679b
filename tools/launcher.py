"""`agv-fleet run`: start the world and one process per AGV, watch, summarise, clean up.

The launcher is an observer on the bus like any other: it joins the world's Zenoh endpoint,
records every message (MCAP), feeds the summary builder and shows progress. It starts its
children with `subprocess` (a Zenoh session must never be opened after a fork), ends only the
processes it started, and leaves none behind on success, failure or Ctrl-C.
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
from agv_tools.summary_builder import SummaryBuilder
from agv_tools.text_table import cell

from agv_agent import protocol
from agv_agent.lifeline import Lifeline
from agv_agent.protocol import DropCounter, Keys
from agv_agent.transport import zenoh_config
from world_sim.scenario import Scenario

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
SUMMARY_TYPES = ("events", "truth", "state", "stats")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class RunOptions:
    scenario_arg: str                      # what the user typed (name or path)
    out: Path
    ns: str = protocol.DEFAULT_NS
    realtime: bool = False
    seed: int | None = None
    planner: str | None = None
    tracker: str | None = None
    map: str | None = None
    radio: str | None = None
    record: bool = True
    rerun: str | None = None               # stream live to a rerun viewer / .rrd
    foxglove_port: int | None = None       # serve the run live to Foxglove on this port
    foxglove_mcap: Path | None = None      # write the run in Foxglove's well-known schemas
    progress: bool = True
    quiet: bool = False
    plan_scores: bool = False
    profile: bool = False                  # agents write OUT/profile/ID.prof
    phases: str | None = None              # realtime control phases (world --phases)
    # Agents run niced on one box: with N agents runnable the scheduler would give the world
    # (physics, cameras, the clock) and the recorder 1/(N+2) of the CPU, and the world would
    # fall behind real time. Nice 5 gives them ~3x an agent's weight when they need it.
    agent_nice: int = 5
    # realtime on one box: agent k on CPU k mod the CPUs (the world and the launcher float).
    # An overloaded 32-AGV fleet then migrates no agent between cores (docs/benchmarks.md).
    pin_agents: bool = False
    start_timeout_s: float = 120.0         # N Python processes importing numpy on 2 cores
    end_timeout_s: float = 20.0            # after run_end, how long children may take to exit
    wall_timeout_s: float | None = None    # give up on a run that takes longer than this


@dataclass
class _Watch:
    """Live state of a run, updated from the bus."""

    cond: threading.Condition = field(default_factory=threading.Condition)
    builder: SummaryBuilder = field(default_factory=SummaryBuilder)
    drops: DropCounter = field(default_factory=DropCounter)
    started_wall: float | None = None
    ended_wall: float | None = None
    t: float = 0.0
    arrived: set = field(default_factory=set)
    collisions: int = 0
    recorder: object = None
    process_faults: list = field(default_factory=list)   # (fault_start | fault_end, detail)
    world_killed: bool = False


def _child_argv(*words: str) -> list[str]:
    return [sys.executable, "-m", "agv_tools.cli", *words]


def agent_argv(*words: str) -> list[str]:
    """An agent's command line: the robot's own entry point, as on a robot (no toolkit)."""
    return [sys.executable, "-m", "agv_agent", *words]


class Fleet:
    """The processes of one run."""

    def __init__(self, opts: RunOptions, sc: Scenario):
        self.opts = opts
        self.sc = sc
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = opts.out / "logs"
        self.lifeline = Lifeline()      # the children end when this process ends, by any signal

    def _spawn(self, name: str, argv: list[str]) -> None:
        self.logs.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        argv = [*argv, "--lifeline", str(self.lifeline.fd)]
        with open(self.logs / f"{name}.log", "wb") as log:
            self.procs[name] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL, env=env,
                                                pass_fds=(self.lifeline.fd,))

    def start(self) -> None:
        o = self.opts
        # compile the numba kernels here once (a fresh checkout), not in every agent at once
        from agv_agent.jit_cache import warm

        warm()
        # `agv-fleet inject --run DIR` reads where this fleet listens
        (o.out / "endpoint").write_text(self.endpoint + "\n")
        common = ["--ns", o.ns]
        world = ["world", o.scenario_arg, *common, "--listen", self.endpoint,
                 "--require", "launcher", "--start-timeout", str(o.start_timeout_s)]
        if o.realtime:
            world.append("--realtime")
        if o.phases is not None:
            world += ["--phases", o.phases]
        if o.profile:
            (o.out / "profile").mkdir(parents=True, exist_ok=True)
            world += ["--profile", str(o.out / "profile" / "world.prof")]
        for flag, value in (("--seed", o.seed), ("--planner", o.planner),
                            ("--tracker", o.tracker), ("--map", o.map), ("--radio", o.radio)):
            if value is not None:
                world += [flag, str(value)]
        self._spawn("world", _child_argv(*world))
        for a in self.sc.agents:
            self.start_agent(a.id)

    def start_agent(self, agent_id: str) -> None:
        argv = agent_argv("--id", agent_id, "--ns", self.opts.ns,
                           "--connect", self.endpoint, "--listen", "tcp/127.0.0.1:0",
                           "--start-timeout", str(self.opts.start_timeout_s))
        if self.opts.plan_scores:
            argv.append("--plan-scores")
        if self.opts.profile:
            (self.opts.out / "profile").mkdir(parents=True, exist_ok=True)
            argv += ["--profile", str(self.opts.out / "profile" / f"{agent_id}.prof")]
        if self.opts.agent_nice:
            argv += ["--nice", str(self.opts.agent_nice)]
        if self.opts.pin_agents:
            cpus = sorted(os.sched_getaffinity(0))
            k = [a.id for a in self.sc.agents].index(agent_id)
            argv += ["--cpu", str(cpus[k % len(cpus)])]
        self._spawn(agent_id, argv)

    def kill(self, name: str) -> None:
        p = self.procs.get(name)
        if p is not None and p.poll() is None:
            p.kill()
            p.wait()

    def running(self) -> list[str]:
        return [n for n, p in self.procs.items() if p.poll() is None]

    def stop(self, grace_s: float) -> dict[str, int]:
        """Wait up to grace_s for the children to exit, then SIGTERM, then SIGKILL."""
        deadline = time.monotonic() + grace_s
        for sig_deadline, action in ((deadline, None), (deadline + 5.0, "terminate"),
                                     (deadline + 10.0, "kill")):
            if action:
                for p in self.procs.values():
                    if p.poll() is None:
                        getattr(p, action)()
            while self.running() and time.monotonic() < sig_deadline:
                time.sleep(0.05)
            if not self.running():
                break
        exits = {n: p.wait() for n, p in self.procs.items()}
        self.lifeline.close()
        return exits


# Measured on a 2-core box (docs/benchmarks.md, the fleet profiles): with the default profile
# a realtime fleet keeps up to about 4 camera-mapping AGVs per core and falls off a cliff by 8; the
# big-fleet profile keeps 8 per core and misses 0.08-0.19 at 16; the large-fleet profile
# keeps 16 per core (0.001-0.006 missed at N = 32 on 2 cores).
AGENTS_PER_CORE_DEFAULT_PROFILE = 8
AGENTS_PER_CORE_BIG_FLEET = 12
BIG_FLEET_FLAGS = "--set planner.replan_every=2 --set mapping.pixel_stride=2"
LARGE_FLEET_FLAGS = ("--set planner.replan_every=3 --set mapping.pixel_stride=2 "
                     "--set camera.rate_hz=2.5")


def _setting(agent, table: str, key: str, default):
    return getattr(agent.sections.get(table), key, default)


def load_hint(sc: Scenario, cores: int | None) -> str | None:
    """A realtime run of more camera-mapping AGVs than this box keeps real time with their
    profile: what to expect and the flags of the next cheaper profile (None if fine)."""
    cores = max(1, cores or 1)
    camera = [a for a in sc.agents if a.kinds.get("mapping") == "camera"]
    default = [a for a in camera if _setting(a, "planner", "replan_every", 1) == 1
               or _setting(a, "mapping", "pixel_stride", 1) == 1]
    not_large = [a for a in camera if _setting(a, "planner", "replan_every", 1) < 3
                 or _setting(a, "mapping", "pixel_stride", 1) == 1
                 or _setting(a, "camera", "rate_hz", 5.0) > 2.5]
    head = (f"note: {len(camera)} camera-mapping AGVs in realtime on {cores} core(s): with "
            "this profile expect missed deadlines (an AGV brakes when its command is late); ")
    if len(camera) >= AGENTS_PER_CORE_BIG_FLEET * cores and not_large:
        return head + (f"{LARGE_FLEET_FLAGS} plans every third cycle on 2.5 Hz frames of every "
                       "second pixel, about 60 % less CPU per agent, and --pin-agents keeps "
                       "each agent on one core (docs/benchmarks.md, the fleet profiles)")
    if len(default) >= AGENTS_PER_CORE_DEFAULT_PROFILE * cores:
        return head + (f"{BIG_FLEET_FLAGS} plans every other cycle and maps every second "
                       "pixel, 35-45 % less CPU per agent, and --pin-agents keeps each agent "
                       "on one core (docs/benchmarks.md, the fleet profiles)")
    return None


def run_fleet(sc: Scenario, opts: RunOptions, stop: threading.Event) -> tuple[int, dict | None]:
    opts.out.mkdir(parents=True, exist_ok=True)
    keys = Keys(opts.ns)
    fleet = Fleet(opts, sc)
    watch = _Watch()
    foxglove = None
    if opts.foxglove_port is not None or opts.foxglove_mcap is not None:
        from agv_tools.foxglove_export import LiveFoxglove
        from agv_tools.foxglove_layout import layout_json

        agents = [a.id for a in sc.agents]
        try:
            foxglove = LiveFoxglove(agents, opts.foxglove_mcap, opts.foxglove_port, ns=opts.ns)
        except Exception as exc:  # noqa: BLE001 - e.g. the port is taken
            hint = " (choose a free port: --foxglove PORT)" if opts.foxglove_port else ""
            print(f"error: foxglove: {exc}{hint}", file=sys.stderr)
            return EXIT_BAD_INPUT, None
        (opts.out / "foxglove-layout.json").write_text(layout_json(agents))
        if foxglove.sink.port is not None and not opts.quiet:
            print(f"foxglove: ws://127.0.0.1:{foxglove.sink.port} (layout: "
                  f"{opts.out / 'foxglove-layout.json'})", file=sys.stderr)
    if opts.record:
        from agv_tools.mcap_log import McapRecorder

        watch.recorder = McapRecorder(opts.out / "fleet.mcap", ns=opts.ns)
    live_view = None
    if opts.rerun:
        from agv_tools.viewer import LiveView

        live_view = LiveView(opts.rerun, ns=opts.ns, agents=[a.id for a in sc.agents])
    viewers = [v for v in (live_view, foxglove) if v is not None]

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        if watch.recorder is not None:
            watch.recorder.on_sample(key, payload)
        msg_type = keys.message_type(key)
        if msg_type not in SUMMARY_TYPES and not viewers:
            return   # the summary needs only these; decoding camera frames here costs a core
        if msg_type is None or msg_type == "config":
            return
        msg = protocol.decode(msg_type, payload, watch.drops)
        if msg is None:
            return
        for v in viewers:
            v.feed(key, msg_type, msg)
        with watch.cond:
            watch.builder.feed(msg_type, msg)
            if msg_type == "truth":
                watch.t = msg["t"]
            elif msg_type == "events":
                kind = msg["kind"]
                if kind == "start":
                    watch.started_wall = time.monotonic()
                elif kind == "arrived":
                    watch.arrived.add(msg.get("a"))
                elif kind == "collision":
                    watch.collisions += 1
                elif kind == "run_end":
                    watch.ended_wall = time.monotonic()
                elif kind in ("fault_start", "fault_end"):
                    d = msg.get("detail") or {}
                    if d.get("kind") in ("kill_agent", "kill_world"):
                        watch.process_faults.append((kind, d))
                watch.cond.notify_all()

    conf = zenoh_config("peer", connect=[fleet.endpoint], listen=["tcp/127.0.0.1:0"])
    code = EXIT_INTERNAL
    t_start = time.monotonic()
    summary = None
    with zenoh.open(conf) as session:
        # Recording or viewing takes everything. The summary alone takes only its four
        # types: subscribed to all, the launcher made every agent encode a plan message each
        # cycle (publishers see a match) and the world send every camera frame twice.
        watched = [keys.all] if watch.recorder is not None or viewers else \
            [keys.events, keys.truth, keys.all_states, keys.all_stats]
        subs = [session.declare_subscriber(k, on_sample) for k in watched]
        token = session.liveliness().declare_token(keys.alive("launcher"))
        try:
            fleet.start()
            code = _watch_run(fleet, watch, opts, stop)
        finally:
            exits = fleet.stop(opts.end_timeout_s if code == EXIT_OK else 0.0)
            token.undeclare()
            for sub in subs:
                sub.undeclare()
            if watch.recorder is not None:
                watch.recorder.close()
            for v in viewers:
                v.close()
    errors = _recording_errors(watch.recorder)
    if code == EXIT_OK:
        with watch.cond:
            summary = watch.builder.summary()
            if watch.world_killed:
                summary["end_reason"] = "world_killed"
        wall = (watch.ended_wall or time.monotonic()) - (watch.started_wall or t_start)
        summary["timing"]["wall_s"] = round(wall, 3)
        summary["timing"]["rtf"] = round(summary["sim_time_s"] / max(1e-9, wall), 2)
        summary["exit_codes"] = exits
        if watch.recorder is not None:
            summary["timing"]["recorder"] = watch.recorder.stats()
        if errors:
            summary["errors"] = errors
        (opts.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        from agv_tools.plot import plot_run

        with watch.cond:
            plot_run(watch.builder, opts.out / "trajectories.png")
    if errors and code == EXIT_OK:
        code = EXIT_INTERNAL      # the run completed, but its log is not all of it
    return code, summary


def _recording_errors(recorder) -> list[str]:
    """Say on stderr what the recording lost; the errors for summary.json."""
    if recorder is None:
        return []
    if recorder.dropped:
        print(f"warning: the recorder dropped {recorder.dropped} messages (its queue was full); "
              f"{recorder.path} lacks them", file=sys.stderr)
    if recorder.error is None:
        return []
    print(f"error: recording {recorder.path} failed: {recorder.error}. It holds what was written "
          f"before the failure: read it as it is, or `agv-fleet record --recover "
          f"{recorder.path} OUT.mcap` for a complete file", file=sys.stderr)
    return [f"recording {recorder.path.name} failed: {recorder.error} "
            f"({recorder.written} messages written, {recorder.dropped} dropped)"]


def _watch_run(fleet: Fleet, watch: _Watch, opts: RunOptions, stop: threading.Event) -> int:
    t0 = time.monotonic()
    last_print = 0.0
    n = len(fleet.sc.agents)
    tty = sys.stderr.isatty()
    told_recorder = False
    while True:
        with watch.cond:
            watch.cond.wait(0.2)
            ended = watch.ended_wall is not None
            started = watch.started_wall is not None
            t, arrived, collisions = watch.t, len(watch.arrived), watch.collisions
        now = time.monotonic()
        if ended:
            if opts.progress and not opts.quiet:
                print(f"\r  t={t:6.1f} s  arrived {arrived}/{n}  collisions {collisions}  done"
                      + " " * 10, file=sys.stderr)
            return EXIT_OK
        if stop.is_set():
            print("\ninterrupted: stopping the fleet", file=sys.stderr)
            return EXIT_INTERRUPTED
        if watch.recorder is not None and watch.recorder.error and not told_recorder:
            told_recorder = True
            print(f"\nerror: recording stopped at t={t:.1f} s: {watch.recorder.error}; the run "
                  "goes on", file=sys.stderr)
        with watch.cond:
            todo, watch.process_faults = watch.process_faults, []
        for phase, d in todo:
            _carry_out(fleet, watch, phase, d)
        if watch.world_killed:
            # the world is gone on purpose: agents brake and exit after their world timeout
            if not [n for n in fleet.running() if n != "world"] or now - t0 > opts.end_timeout_s \
                    + 60:
                print("\nworld killed by a fault: run ended without the world", file=sys.stderr)
                return EXIT_OK
            continue
        dead = [name for name, p in fleet.procs.items() if p.poll() is not None]
        if "world" in dead:
            print(f"\nthe world process exited ({fleet.procs['world'].returncode}) before the "
                  f"run ended; see {fleet.logs / 'world.log'}", file=sys.stderr)
            return EXIT_INTERNAL
        gone = [name for name in dead if name != "world"]
        if not started and gone:   # the world would wait its whole start timeout for it
            name = gone[0]
            print(f"\nagent {name} exited ({fleet.procs[name].returncode}) before the fleet "
                  f"started; see {fleet.logs / (name + '.log')}", file=sys.stderr)
            return EXIT_INTERNAL
        if not started and now - t0 > opts.start_timeout_s:
            print(f"\nthe fleet did not start within {opts.start_timeout_s:.0f} s; "
                  f"see {fleet.logs}", file=sys.stderr)
            return EXIT_INTERNAL
        if opts.wall_timeout_s and now - t0 > opts.wall_timeout_s:
            print(f"\nthe run took longer than {opts.wall_timeout_s:.0f} s", file=sys.stderr)
            return EXIT_INTERNAL
        if opts.progress and not opts.quiet and now - last_print > (0.5 if tty else 5.0):
            last_print = now
            phase = f"t={t:6.1f} s  arrived {arrived}/{n}  collisions {collisions}" if started \
                else f"starting {len(fleet.running())} processes..."
            print(("\r  " if tty else "  ") + phase, end="" if tty else "\n", file=sys.stderr,
                  flush=True)


def _carry_out(fleet: Fleet, watch: _Watch, phase: str, d: dict) -> None:
    """A process fault: the world announced it, the launcher (which owns processes) does it."""
    if d["kind"] == "kill_world" and phase == "fault_start":
        fleet.kill("world")
        watch.world_killed = True
    elif d["kind"] == "kill_agent":
        for agent in d.get("agents", []):
            if phase == "fault_start":
                fleet.kill(agent)
            elif d.get("restart") and agent in fleet.procs:
                fleet.start_agent(agent)   # rejoins with a fresh map from where its AGV stands


def print_table(summary: dict, out: Path, stream=sys.stdout) -> None:
    s = summary
    print(f"\n{s['scenario']}  planner={s['planner']}  seed={s['seed']}  mode={s['mode']}  "
          f"end={s['end_reason']} at {s['sim_time_s']} s", file=stream)
    # time = lb + detour (the extra length at full speed) + slow (the rest, below full speed)
    print(f"{'agent':<10}{'reached':>8}{'time_s':>9}{'lb_s':>8}{'detour_s':>10}{'slow_s':>8}"
          f"{'path_m':>9}{'clear_m':>9}{'effort':>9}", file=stream)
    for i, a in s["agents"].items():
        print(f"{i:<10}{'yes' if a['reached'] else 'no':>8}{cell(a['time_s'], '.1f'):>9}"
              f"{cell(a.get('lb_time_s'), '.1f'):>8}{cell(a.get('detour_s'), '.1f'):>10}"
              f"{cell(a.get('slow_s'), '.1f'):>8}{a['path_length_m']:>9.2f}"
              f"{cell(a['min_obstacle_clearance_m'], '.2f'):>9}"
              f"{cell(a['control_effort'], '.2f'):>9}", file=stream)
    sep = s["min_separation_m"]
    print(f"success={s['success']}  collisions={len(s['collisions'])}  "
          f"min_separation_m={'-' if sep is None else f'{sep:.2f}'}  "
          f"makespan_s={s['makespan_s']}  makespan_lb_s={s.get('makespan_lb_s')}  "
          f"efficiency={s.get('efficiency')}  rtf={s['timing'].get('rtf')}", file=stream)
    files = ", ".join(str(out / f) for f in ("summary.json", "fleet.mcap", "trajectories.png")
                      if (out / f).exists())
    print(f"files: {files}", file=stream)


