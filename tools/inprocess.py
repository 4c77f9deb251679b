"""The lockstep fleet in one process: the world's core and every AGV's brain, no Zenoh.

It runs exactly what the processes of a lockstep run do, in the same order: tick k's sense of
every agent (its link row restricted to the senders that answered tick k-1), each brain's step
on the neighbour states its own link layer delivers, the commands, one physics period. Every
message goes through the wire encoding, so a run here gives the summary.json of
`agv-fleet run` (tests/integration/test_inprocess.py holds the two side by side: the live
launcher's lacks the tick-0 truth, a fraction of a mm of path). It is the
tool for tuning and for suites of many runs; the fleet itself is proven with real processes.

Process faults (kill_agent, kill_world) need processes, and are refused here.
"""
from __future__ import annotations

from agv_agent import protocol
from agv_agent.brain import AgentBrain
from agv_agent.link import LinkLayer
from agv_tools import slow_causes
from agv_tools.summary_builder import SummaryBuilder
from agv_tools.trace import cycle_fields
from world_sim.node import start_detail
from world_sim.scenario import Scenario, agent_config
from world_sim.sim import Event, WorldSim

PROCESS_FAULTS = ("kill_agent", "kill_world")


def _wire(msg_type: str, fields: dict) -> dict:
    """A message as its receiver decodes it."""
    return protocol.decode(msg_type, protocol.encode(msg_type, **fields))


class InProcessFleet:
    """One lockstep run; `run()` returns its summary (no timing block beyond the planner's)."""

    def __init__(self, sc: Scenario, on_tick=None, causes: bool = False):
        bad = [f.kind for f in sc.faults if f.kind in PROCESS_FAULTS]
        if bad:
            raise ValueError(f"{sc.name}: process faults ({', '.join(sorted(set(bad)))}) "
                             "need real processes: use `agv-fleet run`")
        self.sc = sc
        self.sim = WorldSim(sc)
        self.builder = SummaryBuilder()
        self.on_tick = on_tick          # called with the fleet after every tick (tracing)
        # each AGV's cycles as `trace --causes` reads them (the choice record on every
        # cycle, which changes no decision); their tally goes in the summary as slow_causes
        self.cycles: dict[str, list] | None = {a.id: [] for a in sc.agents} if causes else None
        self.brains: dict[str, AgentBrain] = {}
        self.links: dict[str, LinkLayer] = {}
        for a in sc.agents:
            cfg = agent_config(sc, a.id)
            cfg["world"]["mode"] = "lockstep"
            cfg = _wire("config", cfg)
            self.brains[a.id] = AgentBrain(cfg)
            self.links[a.id] = LinkLayer(a.id, int(cfg["world"]["seed"]),
                                         v_max=float(cfg["agent"]["robot"]["v_max"]))

    def _event(self, e: Event) -> None:
        self.builder.feed("events", _wire("events", {"tick": self.sim.tick, "t": e.t,
                                                     **e.fields()}))

    def _tick_outputs(self) -> None:
        self.builder.feed("truth", _wire("truth", self.sim.truth()))

    def run(self) -> dict:
        sim, ids = self.sim, [a.id for a in self.sc.agents]
        self._event(Event("start", 0.0, detail=start_detail(self.sc, "lockstep")))
        for e in sim.begin():
            self._event(e)
        answered: set = set()
        while True:
            table = sim.links()
            self._tick_outputs()
            senses = {}
            for i in ids:
                row = {tx: link for tx, link in table.get(i, {}).items() if tx in answered}
                senses[i] = _wire("sense", sim.sense(i, row))
            states = {}
            for i in ids:
                sense = senses[i]
                link = self.links[i]
                nbs = link.deliver(sense["tick"], sense["t"], sense["hear"], self.brains[i].dt)
                out = self.brains[i].step(sense, nbs, want_scores=self.cycles is not None)
                if self.cycles is not None:
                    self.cycles[i].append(cycle_fields(self.brains[i], out, sense["t"]))
                states[i] = _wire("state", out.state)
                cmd = _wire("cmd", {"tick": sense["tick"], "v": out.v, "w": out.w})
                sim.command(i, cmd["v"], cmd["w"])
            for i, st in states.items():       # published this tick, used from the next
                self.builder.feed("state", st)
                for j in ids:
                    if j != i:
                        self.links[j].receive(st)
            answered = set(ids)
            for e in sim.step():
                self._event(e)
            if self.on_tick is not None:
                self.on_tick(self)
            reason = sim.finished()
            if reason:
                self._tick_outputs()
                break
        for i in ids:
            counters = dict(self.brains[i].stats())
            counters.update(self.links[i].counters)
            self.builder.feed("stats", {"id": i, "tick": sim.tick, "t": sim.t,
                                        "counters": counters, "final": True})
        self._event(Event("run_end", sim.t, detail={"reason": reason, "ticks": sim.tick}))
        summary = self.builder.summary()
        if self.cycles is not None:
            for i, cycles in self.cycles.items():
                brain = self.brains[i]
                summary["agents"][i]["slow_causes"] = slow_causes.tally(
                    cycles, brain.robot.v_max, brain.dt, summary["agents"][i]["time_s"])
        return summary
