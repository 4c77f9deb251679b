"""The agent's link layer: which neighbour states it may use, per the world's link table.

The world decides who can hear whom (range r_c, blackouts, drops, partitions) and what a link
suffers (loss probability, delay); this layer applies that to the states this agent received.
Loss is decided by a hash of (seed, sender, receiver, tick), so a lockstep run loses the same
messages every time. A neighbour that goes out of reach is not forgotten: its last state is
kept and ages, and the planner treats old information conservatively.

Trust: a state that moved further than the sender could have driven since its
previous state, or claims a speed beyond the limit, is flagged (`counters["implausible_state"]`)
and not stored, so the last trusted state keeps ageing. The bound grows with the elapsed sim
time, so a sender whose estimate really jumped (a large localisation correction) is trusted
again once the jump is reachable at v_max.
"""
from __future__ import annotations

import math
import zlib
from collections import Counter, deque
from dataclasses import dataclass, field

from agv_agent.planner.types import NeighbourState

HISTORY = 64          # states kept per sender: enough for delays of several seconds at 10 Hz


def lost(seed: int, tx: str, rx: str, tick: int, probability: float) -> bool:
    """A deterministic Bernoulli draw for one message on one link."""
    if probability <= 0.0:
        return False
    u = zlib.crc32(f"{seed}:{tx}:{rx}:{tick}".encode()) / 2**32
    return u < probability


@dataclass
class LinkLayer:
    me: str
    seed: int
    received: dict[str, deque] = field(default_factory=dict)   # sender -> states by tick
    known: dict[str, dict] = field(default_factory=dict)       # sender -> last delivered
    heard_from: set = field(default_factory=set)               # any message, hellos included
    vanished: set = field(default_factory=set)                 # liveliness says gone
    # plausibility of received states; v_max = inf (the default) turns the check off
    v_max: float = math.inf            # the senders' speed limit [m/s] (RobotParams.v_max)
    speed_margin: float = 0.5          # m/s beyond v_max: wheel noise, slip, estimate error
    jump_margin: float = 0.5           # m on top: a localisation fix corrects the estimate
    counters: Counter = field(                                  # in every stats message
        default_factory=lambda: Counter(implausible_state=0))

    def receive(self, msg: dict) -> None:
        """Store a validated state message (called from the subscriber thread, under a lock)."""
        tx = msg["id"]
        if tx == self.me:
            return
        self.heard_from.add(tx)
        if msg.get("hello"):
            return
        q = self.received.setdefault(tx, deque(maxlen=HISTORY))
        if q and msg["tick"] <= q[-1]["tick"]:
            return  # duplicate or reordered: keep the newest
        if not self.plausible(msg, q[-1] if q else None):
            self.counters["implausible_state"] += 1
            return  # distrusted: the previous trusted state keeps ageing
        q.append(msg)

    def plausible(self, msg: dict, prev: dict | None) -> bool:
        """Could the sender have got from `prev` to `msg`? |v| <= v_max + speed margin, and
        distance <= (v_max + speed margin) * elapsed sim time + jump margin."""
        if not math.isfinite(self.v_max):
            return True
        speed = self.v_max + self.speed_margin
        if abs(msg["v"]) > speed:
            return False
        if prev is None:
            return True      # the first state is taken on trust (the ACL says who sent it)
        elapsed = max(0.0, msg["t"] - prev["t"])
        jump = math.hypot(msg["pose"][0] - prev["pose"][0], msg["pose"][1] - prev["pose"][1])
        return jump <= speed * elapsed + self.jump_margin

    def newest_tick(self, tx: str) -> int:
        q = self.received.get(tx)
        return q[-1]["tick"] if q else -1

    def deliver(self, tick: int, t: float, hear: dict, dt: float) -> list[NeighbourState]:
        """The neighbour states usable at `tick`: through the link table, loss and delay."""
        for tx, (loss, delay_ms) in hear.items():
            q = self.received.get(tx)
            if not q:
                continue
            newest_allowed = tick - 1 - math.ceil(delay_ms / 1000.0 / dt - 1e-9)
            for msg in reversed(q):
                if msg["tick"] > newest_allowed:
                    continue
                if lost(self.seed, tx, self.me, msg["tick"], loss):
                    continue
                old = self.known.get(tx)
                if old is None or msg["tick"] > old["tick"]:
                    self.known[tx] = msg
                break
        return [to_neighbour(m, t, stopped=tx in self.vanished)
                for tx, m in sorted(self.known.items())]


def to_neighbour(m: dict, now: float, stopped: bool = False,
                 brake: float = 1.0) -> NeighbourState:
    """A state as the planner sees it. A neighbour whose process vanished (liveliness) is
    handed on as what it becomes: the world brakes its AGV to rest, so it is a stopped disc
    at its last pose, grown by the braking distance v^2 / 2b it may still have covered — not a
    reach region that keeps growing with the age of its last message."""
    if stopped:
        v = abs(m["v"])
        return NeighbourState(
            id=m["id"], pose=tuple(m["pose"]), v=0.0, w=0.0, vd=(0.0, 0.0, 0.0, 0.0),
            radius=m["radius"] + v * v / (2.0 * brake),
            priority=m["priority"], mode="stopped", goal=tuple(m["goal"]), age_s=0.0)
    rank = (m["acts_priority"], m["acts_for"]) if "acts_for" in m and "acts_priority" in m \
        else None
    return NeighbourState(
        id=m["id"], pose=tuple(m["pose"]), v=m["v"], w=m["w"], vd=tuple(m["vd"]),
        radius=m["radius"], priority=m["priority"], mode=m["mode"], goal=tuple(m["goal"]),
        age_s=max(0.0, now - m["t"]), rank=rank)
