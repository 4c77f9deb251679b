"""The world's simulation core: bodies, sensors, radio, faults and events, one control period
at a time. No I/O: `world_sim.node` moves its inputs and outputs over Zenoh.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agv_agent.protocol import NEAR_MARGIN
from world_sim.faults import FaultSchedule
from world_sim.localisation import noisy_fix
from world_sim.physics import Body, contacts, step_body
from world_sim.radio import link_table
from world_sim.scenario import FaultSpec, Scenario


@dataclass
class Event:
    kind: str
    t: float
    a: str | None = None
    b: str | None = None
    xy: tuple[float, float] | None = None
    detail: dict | None = None

    def fields(self) -> dict:
        out = {"kind": self.kind}
        for k in ("a", "b", "detail"):
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        if self.xy is not None:
            out["xy"] = [float(self.xy[0]), float(self.xy[1])]
        return out


@dataclass
class WorldSim:
    scenario: Scenario
    tick: int = 0
    bodies: dict[str, Body] = field(default_factory=dict)
    arrived: dict[str, float] = field(default_factory=dict)
    lost: set = field(default_factory=set)            # agents whose process is gone
    collided_pairs: set = field(default_factory=set)
    sub: int = 0                 # substeps integrated in the current period
    staggered: bool = False      # realtime: agents' control phases spread over the period

    def __post_init__(self):
        sc = self.scenario
        self.substeps = int(round(sc.physics_hz / sc.control_hz))
        self.h = 1.0 / sc.physics_hz
        self.faults = FaultSchedule(list(sc.faults))
        # one independent stream per purpose and agent, all from the scenario seed
        self._rng = {}
        self._index = {a.id: i for i, a in enumerate(sc.agents)}
        for i, a in enumerate(sc.agents):
            self.bodies[a.id] = Body(a.id, a.robot, *a.start)
            for j, purpose in enumerate(("motion", "camera", "fix")):
                self._rng[(purpose, a.id)] = np.random.default_rng([sc.seed, j, i])
        self._cameras = {}          # agent id -> DepthCamera (rays computed once)
        self._scene = None          # the obstacles as ray-caster arrays, built once

    @property
    def t(self) -> float:
        return self.tick * self.scenario.dt + self.sub * self.h

    # ------------------------------------------------------------------ inputs
    def command(self, agent_id: str, v: float, w: float) -> None:
        b = self.bodies[agent_id]
        b.cmd_v, b.cmd_w = float(v), float(w)

    def set_lost(self, agent_id: str, lost: bool) -> Event | None:
        """The agent's process vanished (brake its AGV to rest) or came back."""
        if agent_id not in self.bodies or (agent_id in self.lost) == lost:
            return None
        b = self.bodies[agent_id]
        if lost:
            self.lost.add(agent_id)
            b.braking, b.cmd_v, b.cmd_w = True, 0.0, 0.0
            return Event("agent_lost", self.t, a=agent_id, xy=(b.x, b.y))
        self.lost.discard(agent_id)
        b.braking = False
        return Event("agent_joined", self.t, a=agent_id, xy=(b.x, b.y))

    def inject(self, fault: FaultSpec) -> None:
        self.faults.add(fault)

    # ------------------------------------------------------------------ one period
    def step(self) -> list[Event]:
        """Integrate one control period; return what happened."""
        events: list[Event] = []
        while self.sub < self.substeps:
            events += self.substep()
        return events + self.end_period()

    def substep(self) -> list[Event]:
        """Integrate one physics step of the current period (collisions found on the way)."""
        events: list[Event] = []
        order = [self.bodies[a.id] for a in self.scenario.agents]
        sc = self.scenario
        if self.sub == 0:
            for b in order:
                b.sub = []
        for b in order:
            step_body(b, self.h, self._rng[("motion", b.id)])
            b.sub.append((b.x, b.y, b.th))
        self.sub += 1
        for c in contacts(order, sc.obstacles, sc.bounds):
            key = (c.a, c.b)
            if key in self.collided_pairs:
                continue
            self.collided_pairs.add(key)
            events.append(Event("collision", self.t, a=c.a, b=c.b, xy=(c.x, c.y)))
            self.bodies[c.a].halted = True
            if c.b in self.bodies:
                self.bodies[c.b].halted = True
        return events

    def end_period(self) -> list[Event]:
        """Close the period once all its substeps ran: arrivals, fault starts and ends."""
        if self.sub != self.substeps:
            raise RuntimeError(f"end_period after {self.sub} of {self.substeps} substeps")
        events: list[Event] = []
        sc = self.scenario
        self.sub = 0
        self.tick += 1
        for a in sc.agents:
            b = self.bodies[a.id]
            if b.id not in self.arrived and math.hypot(
                    b.x - a.goal[0], b.y - a.goal[1]) <= b.robot.goal_tolerance:
                self.arrived[b.id] = self.t
                events.append(Event("arrived", self.t, a=b.id, xy=(b.x, b.y)))
        started, ended = self.faults.advance(self.t)
        for f in started:
            events.append(Event("fault_start", self.t, detail=fault_detail(f)))
        for f in ended:
            events.append(Event("fault_end", self.t, detail=fault_detail(f)))
        return events

    def phase(self, agent_id: str) -> int:
        """The substep at which this agent's control cycle starts, on the wall clock.

        Robots of a real fleet do not sample in step: their control loops run on their own
        clocks. Spreading the fleet's cycles over the period also spreads its load, so one
        machine running every agent sees ~N/substeps agents at a time, not N in one burst."""
        if not self.staggered:
            return 0
        return self._index[agent_id] * self.substeps // len(self.bodies)

    def begin(self) -> list[Event]:
        """Faults due at t = 0."""
        started, _ = self.faults.advance(0.0)
        return [Event("fault_start", 0.0, detail=fault_detail(f)) for f in started]

    def finished(self) -> str | None:
        """Why the run is over, or None while it goes on."""
        if len(self.arrived) == len(self.bodies):
            return "all_arrived"
        if all(b.id in self.arrived or b.halted for b in self.bodies.values()):
            return "all_stopped"
        if self.t >= self.scenario.duration_s - 1e-9:
            return "timeout"
        return None

    # ------------------------------------------------------------------ outputs
    def links(self) -> dict:
        pos = {i: (b.x, b.y) for i, b in self.bodies.items() if i not in self.lost}
        return link_table(pos, self.scenario.comm_range, self.faults.now(), self.scenario.radio)

    def near(self, agent_id: str) -> list[str]:
        """Agents within r_c + NEAR_MARGIN: the ones whose states this agent subscribes to.
        The margin lets a subscription exist well before a sender comes into range."""
        b = self.bodies[agent_id]
        reach = self.scenario.comm_range + NEAR_MARGIN
        return [i for i, o in self.bodies.items() if i != agent_id and i not in self.lost
                and math.hypot(o.x - b.x, o.y - b.y) <= reach]

    def sense(self, agent_id: str, hear: dict) -> dict:
        """The sense message fields for one agent this tick."""
        a = self.scenario.agent(agent_id)
        b = self.bodies[agent_id]
        out = {"tick": self.tick, "t": self.t, "enc": list(b.encoder_ticks()), "hear": hear,
               "halted": b.halted}
        if self.scenario.radio == "sim":
            out["near"] = self.near(agent_id)
        fix = a.sections["localisation"]
        if fix.rate_hz > 0:
            every = max(1, int(round(self.scenario.control_hz / fix.rate_hz)))
            if self.tick % every == 0:
                out["fix"] = noisy_fix(fix, b.pose(), self._rng[("fix", agent_id)])
        if a.kinds["mapping"] == "camera":
            cam = a.sections["camera"]
            every = max(1, int(round(self.scenario.control_hz / cam.rate_hz)))
            # frames staggered across AGVs, so the fleet's mapping load is the same every tick
            if (self.tick + self._index[agent_id]) % every == 0:
                out.update(self._render(agent_id, cam))
        return out

    def _render(self, agent_id: str, cam) -> dict:
        from agv_agent.depth_codec import encode_depth
        from world_sim.camera import DepthCamera, static_scene

        if self._scene is None:
            self._scene = static_scene(self.scenario.obstacles)
        camera = self._cameras.get(agent_id)
        if camera is None or camera.params != cam:
            camera = self._cameras[agent_id] = DepthCamera(cam)
        b = self.bodies[agent_id]
        others = np.array([[o.x, o.y, o.robot.radius, o.robot.height]
                           for i, o in self.bodies.items() if i != agent_id]).reshape(-1, 4)
        depth = camera.render(b.pose(), self._scene, self.scenario.bounds, others,
                              self._rng[("camera", agent_id)])
        return {"depth": encode_depth(depth), "intrinsics": camera.intrinsics}

    def truth(self) -> dict:
        return {
            "tick": self.tick, "t": self.t,
            "agents": {i: [b.x, b.y, b.th, b.v, b.w] for i, b in self.bodies.items()},
            "sub": {i: [list(p) for p in b.sub] for i, b in self.bodies.items()},
            "status": {i: self.status(i) for i in self.bodies},
        }

    def status(self, agent_id: str) -> str:
        b = self.bodies[agent_id]
        if b.halted:
            return "collided"
        if agent_id in self.lost:
            return "lost"
        if agent_id in self.arrived:
            return "arrived"
        return "driving"


def fault_detail(f: FaultSpec) -> dict:
    d = {"kind": f.kind, "at": f.at, "duration": f.duration}
    if f.agents:
        d["agents"] = list(f.agents)
    if f.kind == "loss":
        d["probability"] = f.probability
    if f.kind == "delay":
        d["delay_ms"] = f.delay_ms
    if f.groups:
        d["groups"] = [list(g) for g in f.groups]
    if f.pairs:
        d["pairs"] = [list(p) for p in f.pairs]
    if f.restart:
        d["restart"] = True
    return d
