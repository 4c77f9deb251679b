"""Link faults in sim time: scheduled in the scenario or injected at runtime (`agv-fleet inject`).

Pure. `FaultSchedule.advance(t)` says which faults started or ended; `ActiveFaults.link(tx, rx)`
says what a link is worth now: None when cut, else [loss probability, delay ms].
"""
from __future__ import annotations

from dataclasses import dataclass, field

from world_sim.scenario import FaultSpec


@dataclass
class ActiveFaults:
    faults: list[FaultSpec] = field(default_factory=list)

    def link(self, tx: str, rx: str):
        loss, delay = 0.0, 0.0
        for f in self.faults:
            if f.kind == "blackout" and (tx in f.agents or rx in f.agents or not f.agents):
                return None
            if f.kind == "drop" and (tx, rx) in f.pairs:
                return None
            if f.kind == "partition":
                gt = next((i for i, g in enumerate(f.groups) if tx in g), None)
                gr = next((i for i, g in enumerate(f.groups) if rx in g), None)
                if gt is not None and gr is not None and gt != gr:
                    return None
            involved = not f.agents or tx in f.agents or rx in f.agents
            if f.kind == "loss" and involved:
                loss = 1.0 - (1.0 - loss) * (1.0 - f.probability)   # independent losses
            if f.kind == "delay" and involved:
                delay = max(delay, f.delay_ms)
        return [loss, delay]


@dataclass
class FaultSchedule:
    pending: list[FaultSpec]
    active: list[tuple[float, FaultSpec]] = field(default_factory=list)   # (end time, fault)

    def add(self, fault: FaultSpec) -> None:
        self.pending.append(fault)

    def clear(self) -> list[FaultSpec]:
        ended = [f for _, f in self.active]
        self.active = []
        return ended

    def advance(self, t: float) -> tuple[list[FaultSpec], list[FaultSpec]]:
        """Start the faults due by t, end the expired ones; return (started, ended)."""
        started = [f for f in self.pending if f.at <= t]
        self.pending = [f for f in self.pending if f.at > t]
        for f in started:
            self.active.append((f.at + f.duration, f))
        ended = [f for end, f in self.active if end <= t]
        self.active = [(end, f) for end, f in self.active if end > t]
        return started, ended

    def now(self) -> ActiveFaults:
        return ActiveFaults([f for _, f in self.active])
