"""The agent process: one AGV, its own Zenoh session, `AgentBrain` at the control rate.

Keys (agv_agent.protocol.Keys):
  queries    sim/{id}/config          (so a remote agent needs only its id)
  subscribes sim/{id}/sense, fleet/{near}/state, sim/events, liveliness alive/*
  publishes  sim/{id}/cmd, fleet/{id}/state, fleet/{id}/plan (only while someone listens),
             fleet/{id}/map (every map_every_s of sim time, only while someone listens),
             fleet/{id}/stats, liveliness alive/{id}

Scale: the agent subscribes to the states of the agents its sense lists as `near` (within
r_c + 2 m, from the world's radio model), one subscription per neighbour, so what it receives
grows with its neighbourhood, not with the fleet; with `--radio real` it subscribes to all.

Start-up: after its subscribers are declared the agent says hello (a state flagged `hello`)
until it has heard every agent near its start, and only then declares its liveliness token; the
world starts when all tokens are up, so every peer route exists before tick 0. Each tick it waits
(bounded) for the previous tick's state of every sender its sense row lists, which makes
lockstep runs reproducible. When the world goes silent it commands zero and, after a bounded
wait, exits.
"""
from __future__ import annotations

import gc
import math
import os
import queue
import resource
import sys
import threading
import time
from dataclasses import dataclass

import zenoh

from agv_agent import latency, map_codec, protocol, versions
from agv_agent.brain import AgentBrain
from agv_agent.link import LinkLayer
from agv_agent.protocol import DropCounter, Keys
from agv_agent.samples import Samples
from agv_agent.transport import direct


@dataclass
class AgentOptions:
    agent_id: str
    ns: str = protocol.DEFAULT_NS
    config_timeout_s: float = 60.0      # how long to look for the world at start
    hello_timeout_s: float = 20.0       # how long to wait to hear every peer before joining
    peer_wait_s: float = 2.0            # lockstep: wait this long for a neighbour's state
    sense_timeout_s: float = 1.0        # no sense for this long: command zero (brake)
    world_timeout_s: float = 15.0       # no sense for this long: the world is gone, exit
    start_timeout_s: float = 120.0      # joined, no first tick for this long: exit (see
                                        #   silence_verdict; the launcher passes its own)
    stats_every_s: float = 1.0          # sim time between stats messages
    map_every_s: float = 1.0            # sim time between map messages (while subscribed)
    unsubscribe_after_s: float = 5.0    # drop a state subscription once not near for this long
    plan_scores: bool = False           # add samples and per-critic scores to `plan`
    profile: str | None = None          # write a cProfile of the control loop to this file
    gil_switch_s: float = 0.0005        # sys.setswitchinterval: bounds a callback's GIL wait


class ConfigError(RuntimeError):
    """The world does not know this agent id (exit 2)."""


class AgentNode:
    def __init__(self, opts: AgentOptions, stop: threading.Event):
        self.opts = opts
        self.keys = Keys(opts.ns)
        self.stop = stop
        self.drops = DropCounter()
        self.senses: queue.Queue = queue.Queue()
        self.cond = threading.Condition()
        self.run_ended = threading.Event()
        self.link: LinkLayer | None = None
        self.brain: AgentBrain | None = None
        self.last_tick, self.last_t = 0, 0.0     # of the last sense handled (for stats)
        self.session = None
        self.state_subs: dict = {}               # sender id (or "*") -> subscriber
        self.near_seen: dict[str, float] = {}    # sender id -> sim time last listed as near
        self._count_lock = threading.Lock()
        self.msgs_in = 0
        self.latency_ms = Samples(20_000)        # the last 20 000 deliveries' latencies
        self.latency_hist = latency.new_counts()   # every delivery, for the fleet's pooled p99
        self.cpu_ms = Samples(20_000)            # control thread only: no lock
        self.missed_cycles = 0
        self.maps_sent = 0
        self.config_retries = 0      # config queries answered by an error, not by the world
        self.switches_at_start = 0

    def _count(self) -> None:
        with self._count_lock:
            self.msgs_in += 1

    # ------------------------------------------------------------ callbacks (zenoh threads)
    def _on_sense(self, sample: zenoh.Sample) -> None:
        self._count()
        msg = protocol.decode("sense", sample.payload.to_bytes(), self.drops)
        if msg is not None:
            msg["_received"] = time.monotonic()    # local only: for the deadline check
            self.senses.put(msg)

    def _on_state(self, sample: zenoh.Sample) -> None:
        self._count()
        msg = protocol.decode("state", sample.payload.to_bytes(), self.drops)
        if msg is None:
            return
        if "stamp_ns" in msg and not msg.get("hello"):   # transport latency, publish -> here
            ms = (time.time_ns() - msg["stamp_ns"]) / 1e6
            with self._count_lock:
                self.latency_ms.add(ms)
                latency.add(self.latency_hist, ms)
        if self.keys.agent_of(sample.key_expr) != msg["id"]:
            self.drops.dropped["state_id_mismatch"] += 1   # a state must come from its own key
            return
        with self.cond:
            if self.link is not None:
                self.link.receive(msg)
            self.cond.notify_all()

    def _on_event(self, sample: zenoh.Sample) -> None:
        self._count()
        msg = protocol.decode("events", sample.payload.to_bytes(), self.drops)
        if msg is not None and msg["kind"] == "run_end":
            self.run_ended.set()
            self.senses.put(None)   # wake the main loop

    def _on_alive(self, sample: zenoh.Sample) -> None:
        agent = self.keys.agent_of(sample.key_expr)
        with self.cond:
            if self.link is not None and agent:
                if sample.kind == zenoh.SampleKind.DELETE:
                    self.link.vanished.add(agent)
                else:
                    self.link.vanished.discard(agent)

    # ------------------------------------------------------------ lifecycle
    def fetch_config(self, session: zenoh.Session) -> dict:
        deadline = time.monotonic() + self.opts.config_timeout_s
        key = self.keys.config(self.opts.agent_id)
        mine = versions.local()
        join = protocol.encode_join(mine.as_dict())
        while not self.stop.is_set() and time.monotonic() < deadline:
            for reply in session.get(key, timeout=3.0, payload=join):
                if reply.ok is not None:
                    payload = reply.ok.payload.to_bytes()
                    cfg = protocol.decode("config", payload, self.drops)
                    if cfg is not None:
                        self._check_world_versions(mine, cfg)
                        return cfg
                    theirs = protocol.schema_version_of(payload)
                    if theirs is not None and theirs != protocol.SCHEMA_VERSION:
                        raise ConfigError(f"the agent speaks {mine}, the world wire "
                                          f"protocol {theirs}: incompatible; install the same "
                                          "agv-fleet release (requirements.lock) on every host")
                else:
                    err = reply.err.payload.to_bytes().decode(errors="replace")
                    if err.startswith(protocol.CONFIG_REFUSAL):
                        raise ConfigError(err[len(protocol.CONFIG_REFUSAL):])
                    # a transient error (a busy world's reply timed out): ask again; a fleet of
                    # 32 starting on 2 cores lost agents here when this was fatal
                    self.config_retries += 1
            self.stop.wait(0.2)
        if self.stop.is_set():
            return {}     # SIGINT/SIGTERM while looking for the world: run() exits 0
        raise TimeoutError(f"no world answered {key} within {self.opts.config_timeout_s:.0f} s "
                           "(is the world running, and do --connect/--ns match?)")

    def _check_world_versions(self, mine: versions.Versions, cfg: dict) -> None:
        """A world that checks versions has refused an incompatible agent already; this covers
        a world that does not check, and says a compatible difference on this side too."""
        theirs = cfg["world"].get("versions")
        if not isinstance(theirs, dict) or not {"protocol", "zenoh"} <= set(theirs):
            return
        verdict = versions.verdict(versions.Versions(theirs["protocol"], str(theirs["zenoh"])),
                                   mine)
        if verdict is not None and verdict[0] == "refuse":
            raise ConfigError(verdict[1])
        if verdict is not None:
            print(f"warning: {verdict[1]}", file=sys.stderr, flush=True)

    def run(self, session: zenoh.Session) -> int:
        k, me = self.keys, self.opts.agent_id
        config = self.fetch_config(session)
        if self.stop.is_set():
            return 0
        world = config["world"]
        self.lockstep = world.get("mode", "lockstep") == "lockstep"
        self.brain = AgentBrain(config)
        with self.cond:
            # states that move faster than this AGV could (a fleet of one robot type)
            self.link = LinkLayer(me, int(world["seed"]),
                                  v_max=float(config["agent"]["robot"]["v_max"]))
        pub_cmd = session.declare_publisher(k.cmd(me))
        pub_state = session.declare_publisher(k.state(me))
        pub_plan = session.declare_publisher(k.plan(me))
        pub_stats = session.declare_publisher(k.stats(me))
        self.pub_map = session.declare_publisher(k.map(me))
        self.session = session
        subs = [session.declare_subscriber(k.sense(me), direct(self._on_sense)),
                session.declare_subscriber(k.events, direct(self._on_event)),
                # history: the tokens already up, the world's among them, so that its
                # disappearance before the first tick is seen too (silence_verdict)
                session.liveliness().declare_subscriber(k.all_alive, direct(self._on_alive),
                                                        history=True)]
        peers = self._initial_peers(config)
        if world.get("radio") == "real":
            self.state_subs["*"] = session.declare_subscriber(k.all_states,
                                                             direct(self._on_state))
        else:
            self._subscribe_states(peers, 0.0)
        self._hello(pub_state, peers, config)
        token = session.liveliness().declare_token(k.alive(me))
        # Everything built so far (modules, the map, the planner) lives as long as the process:
        # freezing it keeps the collector's full passes, which would otherwise walk it all and
        # stall the control loop and the callbacks for tens of ms, to the objects made later.
        gc.collect()
        gc.freeze()
        try:
            if self.opts.profile is None:
                return self._loop(pub_cmd, pub_state, pub_plan, pub_stats, config)
            import cProfile     # only the control thread: the zenoh threads run callbacks

            # CPU time of this thread, not wall time: waits for the GIL or the CPU under load
            # would otherwise show up as the cost of whatever call was waiting
            prof = cProfile.Profile(time.thread_time)
            try:
                return prof.runcall(self._loop, pub_cmd, pub_state, pub_plan, pub_stats, config)
            finally:
                prof.dump_stats(self.opts.profile)
        finally:
            self._publish_stats(pub_stats, final=True)
            token.undeclare()
            for s in subs + list(self.state_subs.values()):
                s.undeclare()

    def _initial_peers(self, config: dict) -> set:
        """Peers near this AGV's start: whom to hear before joining (all of them with a real
        radio, where the world does not model range)."""
        world, me = config["world"], config["agent"]
        x, y = me["start"][:2]
        reach = float(world["comm_range"]) + protocol.NEAR_MARGIN
        return {i for i, p in world["agents"].items() if i != me["id"] and (
            world.get("radio") == "real" or math.hypot(p[0] - x, p[1] - y) <= reach)}

    def _subscribe_states(self, near, t: float) -> None:
        """One subscription per near neighbour; dropped once it has not been near for a while
        (hysteresis, so an AGV on the edge of the margin does not churn declarations)."""
        if "*" in self.state_subs:
            return
        for tx in near:
            self.near_seen[tx] = t
            if tx not in self.state_subs:
                self.state_subs[tx] = self.session.declare_subscriber(
                    self.keys.state(tx), direct(self._on_state))
        for tx in list(self.state_subs):
            if t - self.near_seen.get(tx, t) > self.opts.unsubscribe_after_s:
                self.state_subs.pop(tx).undeclare()

    def _hello(self, pub_state, peers: set, config: dict) -> None:
        a = config["agent"]
        hello = protocol.encode(
            "state", id=a["id"], tick=0, t=0.0, pose=list(a["start"]), v=0.0, w=0.0,
            vd=[0.0, 0.0, 0.0, 0.0], radius=a["robot"]["radius"], priority=a["priority"],
            mode="stopped", goal=list(a["goal"]), hello=True)
        deadline = time.monotonic() + self.opts.hello_timeout_s
        while not self.stop.is_set():
            pub_state.put(hello)
            with self.cond:
                missing = peers - self.link.heard_from
                if not missing:
                    break
                if time.monotonic() > deadline or config["world"].get("rejoin"):
                    print(f"{a['id']}: joining without hearing {sorted(missing)}",
                          file=sys.stderr)
                    break
                self.cond.wait(0.1)
        self._hello_msg = hello

    def _loop(self, pub_cmd, pub_state, pub_plan, pub_stats, config) -> int:
        last_tick, last_cmd = -1, None
        last_sense_wall = time.monotonic()
        braked = False
        next_stats_t = next_map_t = 0.0
        dt = self.brain.dt
        while not self.stop.is_set() and not self.run_ended.is_set():
            try:
                sense = self.senses.get(timeout=0.1)
            except queue.Empty:
                sense = None
                if last_tick < 0:          # still waiting for tick 0: keep routes warm
                    pub_state.put(self._hello_msg)
            if sense is None:
                silent = time.monotonic() - last_sense_wall
                # the brake answers the tick already answered: a lockstep world keeps a tick's
                # first answer, so a world that only waits on the others ignores it
                if silent > self.opts.sense_timeout_s and last_tick >= 0 and not braked:
                    pub_cmd.put(protocol.encode("cmd", tick=last_tick, v=0.0, w=0.0))
                    braked = True
                with self.cond:
                    world_gone = "world" in self.link.vanished
                verdict = silence_verdict(silent, last_tick >= 0, world_gone, self.opts)
                if verdict:
                    print(f"{self.opts.agent_id}: {verdict}, exiting", file=sys.stderr)
                    return 1
                continue
            if not self.lockstep:   # realtime: act on the newest sense, never on a backlog
                sense = self._newest(sense)
                if sense is None:
                    continue
            if last_tick < 0:       # count traffic from the first tick on, not the start-up
                with self._count_lock:
                    self.msgs_in = 0
                self.switches_at_start = context_switches()
            last_sense_wall = time.monotonic()
            braked = False
            if sense["tick"] <= last_tick:       # the world resent a tick: answer it again
                if sense["tick"] == last_tick and last_cmd is not None:
                    pub_cmd.put(last_cmd)
                continue
            if "near" in sense:
                self._subscribe_states(sense["near"], sense["t"])
            cpu0 = time.process_time()
            neighbours = self._neighbours(sense, dt)
            # plans go out only while someone listens; per-critic scores (420 samples x each
            # critic, ~half the fleet's CPU when encoded every cycle) only when asked for
            want_plan = pub_plan.matching_status.matching
            want_scores = want_plan and self.opts.plan_scores
            out = self.brain.step(sense, neighbours, want_scores=want_scores)
            pub_state.put(protocol.encode("state", **out.state, stamp_ns=time.time_ns()))
            if want_plan:
                pub_plan.put(self._plan_message(sense, out))
            last_tick = sense["tick"]
            self.last_tick, self.last_t = last_tick, sense["t"]
            last_cmd = protocol.encode("cmd", tick=last_tick, v=out.v, w=out.w)
            pub_cmd.put(last_cmd)
            self.cpu_ms.add((time.process_time() - cpu0) * 1e3)
            if time.monotonic() - sense["_received"] > dt:
                self.missed_cycles += 1
            # after the command went out: a map costs a few ms, never the cycle's deadline
            if sense["t"] >= next_map_t and self.pub_map.matching_status.matching:
                self.pub_map.put(self._map_message(sense))
                self.maps_sent += 1
                next_map_t = sense["t"] + self.opts.map_every_s
            if sense["t"] >= next_stats_t:
                self._publish_stats(pub_stats, tick=last_tick, t=sense["t"])
                next_stats_t = sense["t"] + self.opts.stats_every_s
        return 0

    def _newest(self, sense: dict) -> dict | None:
        """Drain the queue; the newest sense wins, the skipped ones are counted."""
        while True:
            try:
                nxt = self.senses.get_nowait()
            except queue.Empty:
                return sense
            if nxt is None:                     # run end
                return None
            if sense is not None:
                self.drops.dropped["stale_sense"] += 1
            sense = nxt

    def _neighbours(self, sense: dict, dt: float):
        tick, hear = sense["tick"], sense["hear"]
        with self.cond:
            if self.lockstep and tick > 0:
                deadline = time.monotonic() + self.opts.peer_wait_s
                while any(self.link.newest_tick(tx) < tick - 1 for tx in hear):
                    left = deadline - time.monotonic()
                    if left <= 0 or self.stop.is_set():
                        self.drops.dropped["peer_wait_timeout"] += 1
                        break
                    self.cond.wait(left)
            return self.link.deliver(tick, sense["t"], hear, dt)

    def _plan_message(self, sense: dict, out) -> bytes:
        plan = out.plan
        fields = {"id": self.opts.agent_id, "tick": sense["tick"], "t": sense["t"],
                  "traj": plan.trajectory[:, :3].tolist()}
        if out.mpc_predicted is not None:
            fields["mpc"] = out.mpc_predicted[:, :3].tolist()
        if plan.samples is not None:
            fields["samples"] = plan.samples.tolist()
        if plan.scores:
            fields["scores"] = {k: v.tolist() for k, v in plan.scores.items()}
        if plan.rejected:
            fields["rejected"] = {k: int(v) for k, v in plan.rejected.items()}
        return protocol.encode("plan", **fields)

    def _map_message(self, sense: dict) -> bytes:
        occupied, known, origin, resolution = self.brain.map_now()
        cells = map_codec.cells_of(occupied, known)
        return protocol.encode("map", id=self.opts.agent_id, tick=sense["tick"], t=sense["t"],
                               resolution=float(resolution),
                               origin=[float(origin[0]), float(origin[1])],
                               width=int(cells.shape[1]), height=int(cells.shape[0]),
                               cells=map_codec.encode_cells(cells))

    def _publish_stats(self, pub, tick=None, t=None, final=False) -> None:
        if self.brain is None:
            return
        counters = dict(self.brain.stats())
        counters["dropped"] = self.drops.total()
        with self.cond:   # implausible_state (agv_agent/link.py), counted in zenoh threads
            counters.update(self.link.counters if self.link is not None else {})
        counters.update(self._runtime_counters())
        if final:      # the kernel walks the page tables for it: once, not every second
            pss = proportional_memory_mb()
            if pss is not None:
                counters["pss_mb"] = pss
        for key, n in self.drops.dropped.items():
            counters[f"dropped_{key}"] = n
        with self._count_lock:
            hist = list(self.latency_hist)
        pub.put(protocol.encode("stats", id=self.opts.agent_id,
                                tick=self.last_tick if tick is None else tick,
                                t=self.last_t if t is None else t, counters=counters,
                                latency_hist=hist, final=final))

    def _runtime_counters(self) -> dict:
        with self._count_lock:     # the copy under the lock, the percentiles outside it
            msgs_in = self.msgs_in
            lat = self.latency_ms.copy()
        cpu_p50, cpu_p99 = self.cpu_ms.percentiles(50, 99)
        lat_p50, lat_p99 = lat.percentiles(50, 99)
        return {
            "msgs_in": msgs_in, "missed_cycles": self.missed_cycles, "maps_sent": self.maps_sent,
            "cpu_ms_p50": cpu_p50, "cpu_ms_p99": cpu_p99, "cpu_ms_mean": self.cpu_ms.mean(),
            "latency_ms_p50": lat_p50,
            "latency_ms_p99": lat_p99,
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "state_subscriptions": len(self.state_subs),
            # the process's thread switches since tick 0 and its OS threads (each pooled or
            # per-subscriber thread wake is a switch on a shared 2-core box)
            "context_switches": context_switches() - self.switches_at_start,
            "os_threads": os_threads(),
            "cpus_allowed": cpus_allowed(),          # 1 when pinned (`run --pin-agents`)
        }


def silence_verdict(silent_s: float, started: bool, world_gone: bool,
                    opts: AgentOptions) -> str | None:
    """Why to give up on a world that has sent no sense for `silent_s` (None: wait on).

    Once ticks flow, or once the world's liveliness token is gone, silence means the world is
    gone: world_timeout_s. Before the first tick silence is normal, because the world starts
    only when every agent has joined, and on a loaded 2-core box a 16-AGV fleet's hellos took
    longer than world_timeout_s: an agent that had joined gave up and the fleet never
    started. There it waits start_timeout_s."""
    if started or world_gone:
        return f"world silent for {silent_s:.0f} s" if silent_s > opts.world_timeout_s else None
    if silent_s > opts.start_timeout_s:
        return (f"no first tick from the world within {opts.start_timeout_s:.0f} s of joining "
                "(the fleet did not start; a loaded machine may need a longer --start-timeout)")
    return None


def context_switches() -> int:
    """Voluntary + involuntary context switches of this process's threads so far."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return int(ru.ru_nvcsw + ru.ru_nivcsw)


def os_threads() -> int:
    """Threads of this process (Zenoh's, the numeric libraries' pools and Python's), where
    the OS says (Linux /proc); 0 where it does not."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return 0


def proportional_memory_mb() -> float | None:
    """This process's proportional set size [MB] (Linux): its private pages plus its share of
    pages it maps with others. Agents of one box share their libraries' code (numba's LLVM
    is ~50 MB of it), which rss_mb counts in full in every process; None where unknown."""
    try:
        with open("/proc/self/smaps_rollup") as f:
            for line in f:
                if line.startswith("Pss:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


def cpus_allowed() -> int:
    """The CPUs this process may run on (Linux affinity; os.cpu_count() elsewhere)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 0


def run_agent(opts: AgentOptions, conf: zenoh.Config, stop: threading.Event) -> int:
    # A neighbour's state is handled in a zenoh thread that needs the GIL; while the control
    # thread computes, CPython hands the GIL over only every switch interval (5 ms by
    # default), which would be the floor of the state latency. 0.5 ms bounds it instead.
    sys.setswitchinterval(opts.gil_switch_s)
    node = AgentNode(opts, stop)
    with zenoh.open(conf) as session:
        try:
            return node.run(session)
        except ConfigError as exc:
            print(f"agent {opts.agent_id}: {exc}", file=sys.stderr)
            return 2
        except TimeoutError as exc:
            print(f"agent {opts.agent_id}: {exc}", file=sys.stderr)
            return 1
