"""The world process: `WorldSim` driven over Zenoh, in lockstep or on the wall clock
(docs/architecture.md#lockstep).

Keys (agv_agent.protocol.Keys):
  publishes  sim/{id}/sense, sim/links, sim/events, sim/truth, liveliness alive/world
  subscribes sim/*/cmd, sim/faults, liveliness alive/*
  queryable  sim/{id}/config

Lockstep: tick k's sense goes to every live agent; the world advances only when every live agent
has answered tick k with its cmd (bounded wait; a silent agent is sent its sense again). Each
sense carries the agent's row of the link table, restricted to the senders that answered the
previous tick, so the agent knows exactly which neighbour states to wait for: that is what makes
two runs of one seed identical. Realtime: physics runs on the wall clock, one substep per
1/physics_hz; each agent is sensed at its own phase within the period (staggered, as the
unsynchronised clocks of real robots are) and its command acts from when it arrives; late agents
act late, as on a LAN, and a command watchdog brakes an AGV whose agent has gone quiet.
"""
from __future__ import annotations

import gc
import queue
import sys
import threading
import time
from dataclasses import dataclass, field

import zenoh

from agv_agent import protocol, versions
from agv_agent.obstacles import obstacle_table
from agv_agent.protocol import DropCounter, Keys
from agv_agent.transport import direct
from world_sim.scenario import FaultSpec, Scenario, agent_config
from world_sim.sim import Event, WorldSim, fault_detail


@dataclass
class WorldOptions:
    ns: str = protocol.DEFAULT_NS
    mode: str = "lockstep"                 # lockstep | realtime
    start_timeout_s: float = 60.0          # wait this long for every agent to come up
    step_timeout_s: float = 10.0           # lockstep: give up on a silent agent after this
    resend_s: float = 1.0                  # lockstep: resend a tick's sense after this
    linger_s: float = 0.3                  # after run_end, let the last messages drain
    require: tuple[str, ...] = ()          # other liveliness names to wait for (e.g. recorder)
    phases: str = "staggered"              # realtime: agents' control phases, staggered | aligned
    profile: str | None = None             # write a cProfile of the main loop to this file
    cmd_watchdog_ticks: int = 3            # realtime: brake an AGV whose command is this old


@dataclass
class _Inbox:
    """What the Zenoh callbacks hand to the main loop (they must never block)."""

    cond: threading.Condition = field(default_factory=threading.Condition)
    cmds: dict = field(default_factory=dict)          # id -> (tick, v, w)
    live: set = field(default_factory=set)
    others: set = field(default_factory=set)          # live non-agent processes
    faults: queue.SimpleQueue = field(default_factory=queue.SimpleQueue)
    drops: DropCounter = field(default_factory=DropCounter)


class WorldNode:
    def __init__(self, scenario: Scenario, opts: WorldOptions, stop: threading.Event):
        self.sc = scenario
        self.opts = opts
        self.keys = Keys(opts.ns)
        self.stop = stop
        self.sim = WorldSim(scenario)
        self.ids = [a.id for a in scenario.agents]
        self.inbox = _Inbox()
        self.deadline_misses = {i: 0 for i in self.ids}
        self.watchdog_stopped: set = set()       # realtime: AGVs braked by the command watchdog
        self.watchdog_stops = 0
        self.started = False
        self.restarting: set = set()   # lockstep: killed agents whose restart is under way
        self.versions = versions.local()
        self._version_warned: set = set()         # agents whose version difference was said

    # ---------------------------------------------------------------- callbacks (zenoh threads)
    def _on_cmd(self, sample: zenoh.Sample) -> None:
        agent = self.keys.agent_of(sample.key_expr)
        msg = protocol.decode("cmd", sample.payload.to_bytes(), self.inbox.drops)
        if msg is None or agent not in self.sim.bodies:
            if msg is not None:
                self.inbox.drops.dropped["cmd_unknown_agent"] += 1
            return
        with self.inbox.cond:
            prev = self.inbox.cmds.get(agent)
            # lockstep: the first answer for a tick stands (a later one for the same tick is a
            # resend or a brake that must not change what the tick's physics uses)
            if prev is None or msg["tick"] > prev[0] or (
                    msg["tick"] == prev[0] and self.opts.mode != "lockstep"):
                self.inbox.cmds[agent] = (msg["tick"], msg["v"], msg["w"])
            self.inbox.cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = self.keys.agent_of(sample.key_expr)
        if name is None:
            return
        group = self.inbox.live if name in self.sim.bodies else self.inbox.others
        with self.inbox.cond:
            if sample.kind == zenoh.SampleKind.PUT:
                group.add(name)
            else:
                group.discard(name)
            self.inbox.cond.notify_all()

    def _on_fault(self, sample: zenoh.Sample) -> None:
        msg = protocol.decode("faults", sample.payload.to_bytes(), self.inbox.drops)
        if msg is not None:
            self.inbox.faults.put(msg)

    def _on_config(self, query: zenoh.Query) -> None:
        agent = self.keys.agent_of(query.key_expr)
        if agent not in self.sim.bodies:
            query.reply_err(f"{protocol.CONFIG_REFUSAL}no agent {agent!r} in scenario "
                            f"{self.sc.name}".encode())
            return
        refusal = self._check_versions(agent, query.payload)
        if refusal is not None:
            query.reply_err(f"{protocol.CONFIG_REFUSAL}{refusal}".encode())
            return
        cfg = agent_config(self.sc, agent)
        cfg["world"]["mode"] = self.opts.mode
        cfg["world"]["versions"] = self.versions.as_dict()
        if self.started:  # a restarted agent resumes from where its AGV stands
            cfg["agent"]["start"] = list(self.sim.bodies[agent].pose())
            cfg["world"]["rejoin"] = True
        query.reply(query.key_expr, protocol.encode("config", **cfg))

    def _check_versions(self, agent: str, payload) -> str | None:
        """The refusal line for an agent whose versions cannot join this world, else None
        (a compatible difference is said once per agent on stderr)."""
        if payload is None:       # an agent older than the version handshake
            self._warn_once(agent, f"agent {agent} did not say which wire protocol and Zenoh it "
                                   f"speaks (an older agv-fleet); the world speaks {self.versions}")
            return None
        theirs = protocol.decode_join(payload.to_bytes(), self.inbox.drops)
        if theirs is None:
            return f"agent {agent}: unreadable version handshake"
        verdict = versions.verdict(self.versions, versions.Versions(*theirs))
        if verdict is None:
            return None
        kind, line = verdict
        if kind == "refuse":
            print(f"world: refused agent {agent}: {line}", file=sys.stderr, flush=True)
            return line
        self._warn_once(agent, f"agent {agent}: {line}")
        return None

    def _warn_once(self, agent: str, line: str) -> None:
        if agent not in self._version_warned:
            self._version_warned.add(agent)
            print(f"world: warning: {line}", file=sys.stderr, flush=True)

    # ---------------------------------------------------------------- main loop
    def run(self, session: zenoh.Session) -> int:
        k = self.keys
        self.pub_sense = {i: session.declare_publisher(k.sense(i)) for i in self.ids}
        self.pub_truth = session.declare_publisher(k.truth)
        self.pub_links = session.declare_publisher(k.links)
        self.pub_events = session.declare_publisher(k.events)
        subs = [session.declare_subscriber(k.all_cmds, direct(self._on_cmd)),
                session.declare_subscriber(k.faults, direct(self._on_fault)),
                session.declare_queryable(f"{self.opts.ns}/sim/*/config", self._on_config),
                session.liveliness().declare_subscriber(k.all_alive, direct(self._on_alive),
                                                        history=True)]
        token = session.liveliness().declare_token(k.alive("world"))
        try:
            if not self._wait_for_agents():
                self._publish_event(Event("run_end", 0.0, detail={
                    "reason": "start_timeout",
                    "missing": sorted((set(self.ids) - self.inbox.live)
                                      | (set(self.opts.require) - self.inbox.others))}))
                return 1
            self.started = True
            cpu0 = time.process_time()
            gc.collect()        # see agv_agent.node: no full collections over start-up objects
            gc.freeze()
            self._publish_event(Event("start", 0.0, detail=start_detail(self.sc,
                                                                          self.opts.mode)))
            for e in self.sim.begin():
                self._publish_event(e)
            reason = self._loop()
            self._publish_event(Event("run_end", self.sim.t, detail={
                "reason": reason, "ticks": self.sim.tick,
                "deadline_misses": self.deadline_misses,
                "cpu_ms_per_tick": (time.process_time() - cpu0) * 1e3 / max(1, self.sim.tick),
                "watchdog_stops": self.watchdog_stops,
                "dropped": dict(self.inbox.drops.dropped)}))
            time.sleep(self.opts.linger_s)
            return 0
        finally:
            token.undeclare()
            for s in subs:
                s.undeclare()

    def _wait_for_restarts(self) -> None:
        """Lockstep: hold the clock until each restarted agent is back (or start_timeout_s
        passes). Simulated time must not depend on how long a process takes to start: on a
        loaded machine the fleet ran on to its end before a restarted agent had rejoined."""
        if not self.restarting:
            return
        deadline = time.monotonic() + self.opts.start_timeout_s
        with self.inbox.cond:
            while not self.stop.is_set() and self.restarting - self.inbox.live:
                left = deadline - time.monotonic()
                if left <= 0:
                    print(f"world: {', '.join(sorted(self.restarting - self.inbox.live))} did "
                          f"not come back within {self.opts.start_timeout_s:.0f} s of its "
                          f"restart; going on without it", file=sys.stderr, flush=True)
                    break
                self.inbox.cond.wait(min(left, 0.2))
        self.restarting.clear()

    def _wait_for_agents(self) -> bool:
        deadline = time.monotonic() + self.opts.start_timeout_s
        with self.inbox.cond:
            while not self.stop.is_set() and (set(self.ids) - self.inbox.live
                                              or set(self.opts.require) - self.inbox.others):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.inbox.cond.wait(min(left, 0.2))
        return not self.stop.is_set()

    def _loop(self) -> str:
        return self._loop_lockstep() if self.opts.mode == "lockstep" else self._loop_realtime()

    def _loop_lockstep(self) -> str:
        answered = set()          # agents that answered the previous tick (published a state)
        while True:
            self._wait_for_restarts()
            self._apply_liveliness()
            self._apply_faults()
            table = self.sim.links()
            self._publish_tick_outputs(table)
            expected = [i for i in self.ids if i not in self.sim.lost]
            sent = {i: self._send_sense(i, table, answered) for i in expected}
            answered = self._collect_lockstep(expected, sent)
            if self.stop.is_set():
                return "interrupted"
            for e in self.sim.step():
                self._publish_event(e)
            reason = self.sim.finished()
            if reason:
                self._publish_tick_outputs(self.sim.links())
                return reason

    def _loop_realtime(self) -> str:
        """Physics on the wall clock, one substep every 1/physics_hz seconds. Agent i is sensed
        at its phase (a substep of the period) and its newest command is applied from the
        substep after it arrived: commands act with their real latency. A command that has not
        answered its sense by the agent's next sense, one period later, is a deadline miss.
        The wall clock starts after the first period, once every agent has answered it."""
        h = self.sim.h
        self.sim.staggered = self.opts.phases == "staggered"
        by_phase = [[] for _ in range(self.sim.substeps)]
        for i in self.ids:
            by_phase[self.sim.phase(i)].append(i)
        sensed: dict[str, int] = {}      # agent -> tick of the last sense sent
        wall = time.monotonic()
        while True:
            self._apply_liveliness()
            self._apply_faults()
            table = self.sim.links()
            self._publish_tick_outputs(table)
            for j, group in enumerate(by_phase):
                if self._sleep_until(wall + j * h):
                    return "interrupted"
                self._apply_commands()
                for i in group:
                    if i in self.sim.lost:
                        continue
                    last = sensed.get(i)
                    if last is not None and not self._answered(i, last):
                        self.deadline_misses[i] += 1
                    self._send_sense(i, table, set())
                    sensed[i] = self.sim.tick
                for e in self.sim.substep():
                    self._publish_event(e)
            for e in self.sim.end_period():
                self._publish_event(e)
            wall += self.sc.dt
            if self.sim.tick == 1:
                # The clock starts when the fleet is ready: an agent's first cycle carries its
                # one-off costs (first map frame, first path search, solver set-up, lazy
                # imports), ~10x a normal cycle, and N of them at once are no deadline test.
                self._wait_first_answers(sensed)
                wall = time.monotonic()
            reason = self.sim.finished()
            if reason:
                self._publish_tick_outputs(self.sim.links())
                return reason

    def _wait_first_answers(self, sensed: dict) -> None:
        deadline = time.monotonic() + self.opts.step_timeout_s
        with self.inbox.cond:
            while not self.stop.is_set():
                missing = [i for i in sensed if i in self.inbox.live
                           and self.inbox.cmds.get(i, (-1,))[0] < 0]
                left = deadline - time.monotonic()
                if not missing or left <= 0:
                    return
                self.inbox.cond.wait(min(left, 0.05))

    def _sleep_until(self, when: float) -> bool:
        """Wait for a wall-clock instant (at once if already past); True when stopped."""
        left = when - time.monotonic()
        if left > 0:
            self.stop.wait(left)
        return self.stop.is_set()

    def _apply_commands(self) -> None:
        """Every agent's newest command acts from this substep on, unless it is older than the
        watchdog: then the AGV brakes, as a motor controller does when its host goes quiet.
        An overloaded agent's commands, acting periods late, would otherwise steer its AGV
        into whatever its plan did not foresee."""
        oldest = self.sim.tick - self.opts.cmd_watchdog_ticks
        with self.inbox.cond:
            for i, (c_tick, v, w) in self.inbox.cmds.items():
                if c_tick < oldest and i not in self.sim.lost:
                    v = w = 0.0
                    if i not in self.watchdog_stopped:
                        self.watchdog_stopped.add(i)
                        self.watchdog_stops += 1
                else:
                    self.watchdog_stopped.discard(i)
                self.sim.command(i, v, w)

    def _answered(self, agent: str, tick: int) -> bool:
        with self.inbox.cond:
            return self.inbox.cmds.get(agent, (-1,))[0] >= tick

    def _send_sense(self, agent: str, table: dict, answered: set) -> bytes:
        row = table.get(agent, {})
        if self.opts.mode == "lockstep":  # only senders whose state of the last tick exists
            row = {tx: link for tx, link in row.items() if tx in answered}
        payload = protocol.encode("sense", **self.sim.sense(agent, row))
        self.pub_sense[agent].put(payload)
        return payload

    def _collect_lockstep(self, expected, sent: dict[str, bytes]) -> set:
        """Wait for every live agent's cmd of this tick; resend the same sense bytes to the
        silent ones (rendering again would draw new noise and break reproducibility)."""
        tick = self.sim.tick
        start = time.monotonic()
        last_send = start
        with self.inbox.cond:
            while not self.stop.is_set():
                live = self.inbox.live
                missing = [i for i in expected if i in live
                           and self.inbox.cmds.get(i, (-1,))[0] < tick]
                if not missing:
                    break
                now = time.monotonic()
                if now - start > self.opts.step_timeout_s:
                    for i in missing:
                        self.deadline_misses[i] += 1
                    break
                if now - last_send > self.opts.resend_s:   # a sense may have been lost
                    last_send = now
                    for i in missing:
                        self.pub_sense[i].put(sent[i])
                self.inbox.cond.wait(0.05)
            done = set()
            for i in expected:
                c = self.inbox.cmds.get(i)
                if c is not None and c[0] == tick:
                    self.sim.command(i, c[1], c[2])
                    done.add(i)
        return done

    def _apply_liveliness(self) -> None:
        with self.inbox.cond:
            live = set(self.inbox.live)
        for i in self.ids:
            e = self.sim.set_lost(i, i not in live)
            if e is not None:
                self._publish_event(e)

    def _apply_faults(self) -> None:
        while True:
            try:
                msg = self.inbox.faults.get_nowait()
            except queue.Empty:
                return
            if msg["kind"] == "clear":
                for f in self.sim.faults.clear():
                    # the full detail, as for a scheduled end: a cleared kill_agent with
                    # restart must still restart its agent (the launcher reads `restart`)
                    self._publish_event(Event("fault_end", self.sim.t, detail=fault_detail(f)))
                continue
            # kill_agent / kill_world are scheduled like link faults; their fault_start and
            # fault_end events are carried out by the launcher, which owns the processes
            groups = msg.get("groups") or []
            pairs = msg.get("pairs") or []
            # `groups`/`pairs` are schema "any" and ids are free text; a malformed or
            # unknown one (e.g. kill_agent of "world": the launcher would kill the world) is
            # dropped and counted rather than crashing this loop or reaching the launcher
            def known(xs) -> bool:
                return isinstance(xs, list) and all(isinstance(a, str) and a in self.sim.bodies
                                                    for a in xs)

            if not (isinstance(groups, list) and isinstance(pairs, list)
                    and all(known(g) for g in groups)
                    and all(known(q) and len(q) == 2 for q in pairs)
                    and known(list(msg.get("agents") or ()))):
                self.inbox.drops.dropped["faults_bad_agents"] += 1
                continue
            self.sim.inject(FaultSpec(
                at=max(self.sim.t, msg.get("at", self.sim.t)),
                duration=msg.get("duration", 1.0), kind=msg["kind"],
                agents=tuple(msg.get("agents") or ()),
                probability=msg.get("probability", 1.0), delay_ms=msg.get("delay_ms", 0.0),
                groups=tuple(tuple(g) for g in groups),
                pairs=tuple(tuple(q) for q in pairs),
                restart=bool(msg.get("restart", False))))

    def _publish_tick_outputs(self, table) -> None:
        self.pub_truth.put(protocol.encode("truth", **self.sim.truth()))
        self.pub_links.put(protocol.encode("links", tick=self.sim.tick, t=self.sim.t,
                                           hear=table))

    def _publish_event(self, e: Event) -> None:
        d = e.detail or {}
        if e.kind == "fault_end" and d.get("kind") == "kill_agent" and d.get("restart") \
                and self.opts.mode == "lockstep":
            self.restarting.update(a for a in d.get("agents", []) if a in self.sim.bodies)
        self.pub_events.put(protocol.encode("events", tick=self.sim.tick, t=e.t, **e.fields()))


def run_world(scenario: Scenario, conf: zenoh.Config, opts: WorldOptions,
              stop: threading.Event) -> int:
    node = WorldNode(scenario, opts, stop)
    with zenoh.open(conf) as session:
        if opts.profile is None:
            return node.run(session)
        import cProfile     # the main thread's CPU time (see agv_agent.node)

        prof = cProfile.Profile(time.thread_time)
        try:
            return prof.runcall(node.run, session)
        finally:
            prof.dump_stats(opts.profile)


def start_detail(sc: Scenario, mode: str) -> dict:
    """The `start` event: enough of the scenario that a log alone can be summarised and drawn."""
    kinds = {a.kinds["planner"] for a in sc.agents}
    return {
        "scenario": sc.name, "seed": sc.seed, "mode": mode, "duration_s": sc.duration_s,
        "planner": kinds.pop() if len(kinds) == 1 else "mixed",
        "bounds": [sc.bounds.xmin, sc.bounds.ymin, sc.bounds.xmax, sc.bounds.ymax],
        "comm_range": sc.comm_range,
        "obstacles": [obstacle_table(o) for o in sc.obstacles],
        "agents": [a.id for a in sc.agents],
        "agents_info": {a.id: {"radius": a.robot.radius, "goal": list(a.goal),
                               "start": list(a.start), "priority": a.priority,
                               "goal_tolerance": a.robot.goal_tolerance,
                               "v_max": a.robot.v_max,
                               "kinds": dict(a.kinds)} for a in sc.agents},
    }
