"""summary.json (docs/architecture.md#results) from the fleet's own traffic.

`SummaryBuilder.feed(msg_type, msg)` takes decoded bus messages in arrival order: the `start`
event (which carries the scenario's geometry), `truth` (true poses at every physics substep),
`events`, `state` and `stats`. The launcher feeds it live; `agv-fleet summarize` feeds it from an
MCAP log. Because both go through this one class, a log's summary equals the run's.

Arrival order holds within one subscription only: the launcher that does not record takes
events, truth, states and stats on four subscriptions, so the first truth frames can come before
the `start` event that names the agents. Those are held and fed once `start` is in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agv_agent import latency
from agv_agent.robot import RobotParams
from agv_agent.obstacles import Bounds
from world_sim.geometry import obstacle_gap
from world_sim.lower_bound import LowerBound
from world_sim.scenario import obstacles_from_tables

# fields that legitimately differ between two identical runs (exit_codes: added by the launcher,
# not in the log, so `summarize` cannot know them)
TIMING_KEYS = ("timing", "exit_codes")
# per-agent runtime counters from the agents' stats messages, reported under timing.agents
RUNTIME_KEYS = ("cycles", "cpu_ms_p50", "cpu_ms_p99", "cycle_ms_p50", "cycle_ms_p99",
                "latency_ms_p50", "latency_ms_p99", "msgs_in", "missed_cycles", "rss_mb", "pss_mb",
                "state_subscriptions", "context_switches", "os_threads", "cpus_allowed",
                # where a cycle's CPU goes: the process (all threads) and the control thread's
                # map / plan / track stages and whole step (agv_agent.brain.STAGES), means
                "cpu_ms_mean", "map_cpu_ms_mean", "plan_cpu_ms_mean", "track_cpu_ms_mean",
                "step_cpu_ms_mean")
# messages held until the start event (a lockstep world sends start before tick 0, so only the
# first few frames can overtake it; the cap bounds what a log without a start can cost, and
# such a log names no agents for the frames past it to count for)
EARLY_CAP = 4096


@dataclass
class _Agent:
    radius: float
    goal: tuple
    tolerance: float
    start: tuple | None = None
    v_max: float = RobotParams.v_max     # logs written before v_max was in agents_info
    path_length: float = 0.0
    last_xy: tuple | None = None
    min_clearance: float = math.inf
    min_wall: float = math.inf
    arrived_t: float | None = None
    plan_ms: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    latency_hist: list | None = None    # agv_agent.latency bins of the newest stats
    modes: dict = field(default_factory=dict)   # mode -> cycles spent in it
    xy: list = field(default_factory=list)      # control-rate positions, for the plot
    mode_xy: list = field(default_factory=list)  # (x, y, mode) when not driving


@dataclass
class SummaryBuilder:
    planner: str = ""
    meta: dict = field(default_factory=dict)
    agents: dict[str, _Agent] = field(default_factory=dict)
    collisions: list = field(default_factory=list)
    events: list = field(default_factory=list)
    min_sep: float = math.inf
    end: dict | None = None
    world_killed: bool = False   # a kill_world fault started: no run_end will come
    t: float = 0.0
    obstacles: list = field(default_factory=list)
    bounds: Bounds | None = None
    msg_counts: dict = field(default_factory=dict)
    started: bool = False
    early: list = field(default_factory=list)   # (type, msg) that came before the start event

    def feed(self, msg_type: str, msg: dict) -> None:
        self.msg_counts[msg_type] = self.msg_counts.get(msg_type, 0) + 1
        if not self.started and msg_type in ("truth", "state", "stats"):
            if msg_type == "truth":
                self.t = msg["t"]
            if len(self.early) < EARLY_CAP:
                self.early.append((msg_type, msg))
            return
        self._handle(msg_type, msg)

    def _handle(self, msg_type: str, msg: dict) -> None:
        handler = getattr(self, f"_on_{msg_type}", None)
        if handler is not None:
            handler(msg)

    # ----------------------------------------------------------------- handlers
    def _on_events(self, e: dict) -> None:
        kind = e["kind"]
        if kind == "start":
            self._start(e.get("detail") or {})
            self.started = True
            early, self.early = self.early, []
            for msg_type, msg in early:
                self._handle(msg_type, msg)
        elif kind == "collision":
            self.collisions.append({"t": round(e["t"], 3), "a": e.get("a"), "b": e.get("b"),
                                    "xy": e.get("xy")})
        elif kind == "arrived" and e.get("a") in self.agents:
            ag = self.agents[e["a"]]
            if ag.arrived_t is None:
                ag.arrived_t = e["t"]
        elif kind == "run_end":
            self.end = {"t": e["t"], **(e.get("detail") or {})}
        elif kind == "fault_start" and (e.get("detail") or {}).get("kind") == "kill_world":
            self.world_killed = True
        if kind not in ("start",):
            self.events.append(e)

    def _start(self, d: dict) -> None:
        self.meta = {k: d.get(k) for k in ("scenario", "seed", "mode", "planner", "duration_s")}
        self.planner = d.get("planner", "")
        self.obstacles = obstacles_from_tables(d.get("obstacles", []))
        if d.get("bounds"):
            self.bounds = Bounds(*d["bounds"])
        for agent_id, a in (d.get("agents_info") or {}).items():
            start = tuple(a["start"]) if a.get("start") else None
            self.agents[agent_id] = _Agent(
                a["radius"], tuple(a["goal"]), a["goal_tolerance"], start,
                float(a.get("v_max", RobotParams.v_max)))
            # the path starts at the start pose, not at the first truth heard: the launcher's
            # subscriptions are separate, and the first truth may come before this event
            if start is not None:
                self.agents[agent_id].last_xy = tuple(start[:2])

    def _on_truth(self, m: dict) -> None:
        self.t = m["t"]
        ids = [i for i in m["agents"] if i in self.agents]
        if not ids:
            return
        sub = m.get("sub") or {}
        n = min((len(sub.get(i, [])) for i in ids), default=0)
        if n == 0:  # no substeps: use the control-rate pose alone
            pts = np.array([[m["agents"][i][:2]] for i in ids], dtype=float)
        else:
            pts = np.array([[p[:2] for p in sub[i][:n]] for i in ids], dtype=float)
        # pts: (agents, substeps, 2); every query below is one vectorised call per tick
        radii = np.array([self.agents[i].radius for i in ids])
        flat_x, flat_y = pts[..., 0].ravel(), pts[..., 1].ravel()
        flat_r = np.repeat(radii, pts.shape[1])
        shape = pts.shape[:2]
        clear = obstacle_gap(self.obstacles, flat_x, flat_y, flat_r).reshape(shape) \
            if self.obstacles else None
        wall = self.bounds.gap(flat_x, flat_y, flat_r).reshape(shape) \
            if self.bounds is not None else None
        for k, i in enumerate(ids):
            ag = self.agents[i]
            xy = pts[k]
            prev = ag.last_xy if ag.last_xy is not None else xy[0]
            seg = np.diff(np.vstack([prev, xy]), axis=0)
            ag.path_length += float(np.hypot(seg[:, 0], seg[:, 1]).sum())
            ag.last_xy = tuple(xy[-1])
            if clear is not None:
                ag.min_clearance = min(ag.min_clearance, float(clear[k].min()))
            if wall is not None:
                ag.min_wall = min(ag.min_wall, float(wall[k].min()))
            ag.xy.append(tuple(m["agents"][i][:2]))
        if len(ids) > 1:
            d = np.hypot(pts[:, None, :, 0] - pts[None, :, :, 0],
                         pts[:, None, :, 1] - pts[None, :, :, 1]).min(axis=2)
            gap = d - radii[:, None] - radii[None, :]
            upper = np.triu_indices(len(ids), k=1)
            self.min_sep = min(self.min_sep, float(gap[upper].min()))

    def _on_state(self, s: dict) -> None:
        ag = self.agents.get(s["id"])
        if ag is None or s.get("hello"):
            return
        if "plan_ms" in s:
            ag.plan_ms.append(s["plan_ms"])
        ag.modes[s["mode"]] = ag.modes.get(s["mode"], 0) + 1
        if s["mode"] in ("yielding", "retreating"):
            ag.mode_xy.append((s["pose"][0], s["pose"][1], s["mode"]))

    def _on_stats(self, s: dict) -> None:
        ag = self.agents.get(s["id"])
        if ag is not None:
            ag.stats = dict(s["counters"])
            ag.latency_hist = s.get("latency_hist", ag.latency_hist)

    # ----------------------------------------------------------------- result
    def lower_bounds(self) -> dict[str, float | None]:
        """Each AGV's lower-bound travel time [s] (world_sim.lower_bound); None without a
        floor plan in the log or where the goal cannot be reached at all."""
        if self.bounds is None:
            return {i: None for i in self.agents}
        lb = LowerBound(self.obstacles, self.bounds)
        out = {}
        for i, ag in self.agents.items():
            t = None if ag.start is None else lb.time_s(ag.start, ag.goal, ag.radius,
                                                        ag.v_max, ag.tolerance)
            out[i] = t if t is not None and math.isfinite(t) else None
        return out

    def summary(self) -> dict:
        duration = self.meta.get("duration_s") or math.inf
        agents = {}
        lbs = self.lower_bounds()
        for i, ag in sorted(self.agents.items()):
            reached = ag.arrived_t is not None and ag.arrived_t <= duration
            st = ag.stats
            time_s = round(ag.arrived_t, 3) if ag.arrived_t is not None else None
            lb = _r(lbs[i], 3)
            detour, slow = time_split(time_s if reached else None, lb, ag.path_length, ag.v_max)
            agents[i] = {
                "reached": reached,
                "time_s": time_s,
                "lb_time_s": lb,
                "detour_s": detour,
                "slow_s": slow,
                "path_length_m": round(ag.path_length, 4),
                "min_obstacle_clearance_m": _r(ag.min_clearance),
                "min_wall_clearance_m": _r(ag.min_wall),
                "control_effort": _r(st.get("control_effort")),
                "tracking_error_mean_m": _r(st.get("tracking_error_mean")),
                "mpc_fallbacks": int(st.get("mpc_fallbacks", 0)),
                "modes": dict(sorted(ag.modes.items())),
            }
        all_reached = bool(agents) and all(a["reached"] for a in agents.values())
        times = [a["time_s"] for a in agents.values() if a["time_s"] is not None]
        makespan = round(max(times), 3) if all_reached and times else None
        known = [t for t in lbs.values() if t is not None]
        makespan_lb = max(known) if known and len(known) == len(lbs) else None
        plan_ms = [x for ag in self.agents.values() for x in ag.plan_ms]
        misses = (self.end or {}).get("deadline_misses") or {}
        # every state delivery of the fleet in one distribution (the per-agent p99s above are
        # each agent's own); read at bin upper edges, 6 % apart (agv_agent.latency)
        pooled = latency.merge(ag.latency_hist for ag in self.agents.values())
        return {
            "scenario": self.meta.get("scenario"),
            "planner": self.planner,
            "seed": self.meta.get("seed"),
            "mode": self.meta.get("mode"),
            "success": all_reached and not self.collisions and self.end is not None,
            "end_reason": (self.end or {}).get(
                "reason", "world_killed" if self.world_killed else "incomplete"),
            "sim_time_s": round((self.end or {}).get("t", self.t), 3),
            "collisions": [{k: c[k] for k in ("t", "a", "b")} for c in self.collisions],
            "min_separation_m": _r(self.min_sep),
            "makespan_s": makespan,
            "makespan_lb_s": _r(makespan_lb, 3),
            # makespan / its lower bound: 1.0 is the best any planner could do
            "efficiency": (_r(makespan / makespan_lb, 3)
                           if makespan is not None and makespan_lb else None),
            "agents": agents,
            "timing": {
                "planner_ms_p50": _r(np.percentile(plan_ms, 50) if plan_ms else None, 3),
                "planner_ms_p99": _r(np.percentile(plan_ms, 99) if plan_ms else None, 3),
                "deadline_misses": int(sum(misses.values())),
                "agent_cycle_ms_p50": {i: _r(ag.stats.get("cycle_ms_p50"), 3)
                                       for i, ag in sorted(self.agents.items())},
                "dropped_messages": {i: int(ag.stats.get("dropped", 0))
                                     for i, ag in sorted(self.agents.items())},
                "agents": {i: {k: _r(ag.stats.get(k), 3) for k in RUNTIME_KEYS}
                           for i, ag in sorted(self.agents.items())},
                "latency_ms_p50_fleet": _r(latency.percentile(pooled, 50), 3),
                "latency_ms_p99_fleet": _r(latency.percentile(pooled, 99), 3),
                "world_deadline_misses": {i: int(n) for i, n in sorted(misses.items())},
                # the world process's CPU time per control period (physics, cameras, radio)
                "world_cpu_ms_per_tick": _r((self.end or {}).get("cpu_ms_per_tick"), 3),
                # realtime: times an AGV was braked because its command was 3 periods old
                "watchdog_stops": (self.end or {}).get("watchdog_stops"),
            },
        }


def time_split(time_s, lb_time_s, path_length_m, v_max):
    """Where an AGV's time above its lower bound went, (detour_s, slow_s): the extra length it
    drove over the bound's path, at full speed, and the rest, spent below full speed
    (starting, braking, turning, waiting). lb + detour + slow = time; (None, None) without a
    time or a bound."""
    if time_s is None or lb_time_s is None or not v_max > 0:
        return None, None
    detour = max(0.0, path_length_m / v_max - lb_time_s)
    return round(detour, 3), round(time_s - lb_time_s - detour, 3)


def _r(x, nd: int = 4):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return None
    return round(float(x), nd)


def without_timing(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}
