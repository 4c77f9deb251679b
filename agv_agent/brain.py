"""One AGV's per-cycle logic: sense -> pose -> map -> plan -> track -> command. No I/O.

`AgentBrain.step` takes a decoded sense message and the neighbour states the link layer allows,
and returns everything the runtime publishes. The runtime (agv_agent.node) owns Zenoh; tests
drive the brain directly.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from agv_agent.mapping.prior import Bounds, prior_field
from agv_agent.odometry import Odometry
from agv_agent.params import from_table
from agv_agent.planner import PlannerParams, make_planner
from agv_agent.planner.dwa import NO_SAMPLE, discs, heard_recently
from agv_agent.planner.registry import FloorPlan
from agv_agent.planner.types import ARRIVED, STOPPED, NeighbourState, Plan, PlanContext
from agv_agent.planner.window import dynamic_window
from agv_agent.robot import RobotParams
from agv_agent.samples import Samples
from agv_agent.tracker import MpcParams, MpcTracker, control_effort, pad_reference

STAGES = ("map", "plan", "track", "step")   # per-stage CPU counters; "step" is the whole step
RUN_SAMPLES = 100_000            # timing samples kept per series: a 2.8 h run at 10 Hz


@dataclass
class StepOutput:
    v: float
    w: float
    state: dict                  # fields of the `state` message
    plan: Plan
    mpc_predicted: np.ndarray | None
    timings_ms: dict = field(default_factory=dict)


@dataclass
class Counters:
    """What the agent reports in its `stats` message (and the launcher puts in summary.json)."""

    cycles: int = 0
    plan_ms: Samples = field(default_factory=lambda: Samples(RUN_SAMPLES))
    cycle_ms: Samples = field(default_factory=lambda: Samples(RUN_SAMPLES))
    mpc_solves: int = 0
    mpc_fallbacks: int = 0
    no_admissible: int = 0
    effort: float = 0.0              # sum of ||du||^2 of the commands sent
    tracking_error_sum: float = 0.0  # |pose - where the tracker's reference said to be|
    tracking_error_n: int = 0
    frames: int = 0
    bad_frames: int = 0
    early_plans: int = 0             # replan_every > 1: plans made early for a neighbour
    # this thread's CPU time per stage and cycle [ms] (time.thread_time: what the cycle
    # costs, whatever the scheduler did meanwhile; the wall times above include waiting)
    stage_cpu_ms: dict = field(default_factory=lambda: {k: Samples(RUN_SAMPLES) for k in STAGES})


class AgentBrain:
    def __init__(self, config: dict):
        a, world = config["agent"], config["world"]
        self.id = a["id"]
        self.goal = np.array(a["goal"], dtype=float)
        self.priority = int(a["priority"])
        self.kinds = dict(a["kinds"])
        self.robot = from_table(RobotParams, a["robot"], "robot")
        sections = a["sections"]
        self.dt = 1.0 / float(world["control_hz"])
        self.comm_range = float(world["comm_range"])
        self.sense_range = float(sections.get("camera", {}).get("range_max", 2.5))
        planner_params = from_table(PlannerParams, sections["planner"], "planner")
        self.planner = make_planner(self.kinds["planner"], planner_params, self.robot,
                                    FloorPlan(tuple(world["bounds"]), tuple(world["obstacles"]),
                                              self.kinds["mapping"]))
        # the camera mapper masks the returns of the AGVs it knows where they are, not those
        # of ghosts (states too old to say where): those may stand where a real obstacle is
        self.forget_s = planner_params.stale_forget_s
        self.tracker = None
        if self.kinds["tracker"] == "mpc":
            self.tracker = MpcTracker(from_table(MpcParams, sections["tracker"], "tracker"),
                                      self.robot, self.dt)
        self.odometry = Odometry(self.robot, np.array(a["start"], dtype=float), dt=self.dt)
        self.bounds = Bounds(*world["bounds"])
        self.mapper = None
        if self.kinds["mapping"] == "camera":
            from agv_agent.mapping.camera_mapper import CameraMapper, MapParams

            self.mapper = CameraMapper(from_table(MapParams, sections["mapping"], "mapping"),
                                       self.bounds, self.robot.radius)
            self.field = self.mapper.field()
        else:  # the floor plan, as a warehouse AGV is given it: static obstacles only
            self.field = prior_field(world["bounds"], world["obstacles"])
        self.u_prev = np.zeros(2)
        self.prev_ref = None
        self.counters = Counters()
        self.last_plan: Plan | None = None   # the planner's last plan (not a held one)
        self.plan_age = 0                # control cycles since the last plan was made
        self.last_tick: int | None = None    # of the last sense stepped
        self.step_ticks = 1                   # ticks since the previous sense stepped

    # ------------------------------------------------------------------
    def step(self, sense: dict, neighbours: list[NeighbourState],
             want_scores: bool = False) -> StepOutput:
        t0 = time.perf_counter()
        cpu0 = time.thread_time()
        c = self.counters
        c.cycles += 1
        # the encoder counts cover every tick since the last sense this brain saw: a realtime
        # agent that fell behind skips senses, and over one period the velocity would come out
        # 2-3x the real one, and with it the dynamic window, the brake and the V_d it tells
        # its neighbours
        self.step_ticks = 1 if self.last_tick is None else max(1, sense["tick"] - self.last_tick)
        self.last_tick = sense["tick"]
        self.odometry.update(*sense["enc"], dt=self.step_ticks * self.dt)
        if "fix" in sense:
            self.odometry.fuse(np.array(sense["fix"]), self.robot.fix_weight)
        pose = np.asarray(self.odometry.pose, dtype=float)
        v_now, w_now = self.odometry.velocity
        if self.prev_ref is not None:
            c.tracking_error_sum += float(np.hypot(*(pose[:2] - self.prev_ref[:2])))
            c.tracking_error_n += 1

        t_map = time.perf_counter()
        cpu_map = time.thread_time()
        new_frame = False
        if self.mapper is not None and sense.get("depth") is not None:
            from agv_agent.depth_codec import decode_depth

            depth = decode_depth(sense["depth"])
            if depth is not None and self.mapper.update(depth, sense.get("intrinsics") or {},
                                                        pose, discs(heard_recently(
                                                            neighbours, self.forget_s))):
                c.frames += 1
                new_frame = True
                self.field = self.mapper.field()
            else:   # undecodable, or not matching its intrinsics: dropped and counted
                c.bad_frames += 1
        map_ms = (time.perf_counter() - t_map) * 1e3
        cpu_plan = time.thread_time()

        ctx = PlanContext(pose=pose, v=v_now, w=w_now, goal=self.goal, field=self.field,
                          t=sense["t"], dt=self.dt, agent_id=self.id, priority=self.priority,
                          neighbours=neighbours, comm_range=self.comm_range,
                          sense_range=self.sense_range, want_scores=want_scores)
        t_plan = time.perf_counter()
        if self._plan_due(new_frame, ctx):
            plan = self.planner.plan(ctx)
            self.last_plan, self.plan_age = plan, 0
            plan_ms = (time.perf_counter() - t_plan) * 1e3
            c.plan_ms.add(plan_ms)
            if plan.n_admissible == 0:
                c.no_admissible += 1
        else:
            self.plan_age += self.step_ticks
            plan = self._held_plan(ctx)
            plan_ms = 0.0
        if sense.get("halted"):
            plan.mode = STOPPED

        predicted = None
        cpu_track = time.thread_time()
        if plan.mode in (ARRIVED, STOPPED):
            u = np.zeros(2)
            self.prev_ref = None
            if self.tracker is not None:
                self.tracker.reset()
        elif self.tracker is not None:
            n = len(plan.trajectory)
            ref_u = np.tile([plan.v, plan.w], (n, 1))
            ref_p, ref_u = pad_reference(plan.trajectory, ref_u, self.tracker.params.horizon)
            res = self.tracker.step(pose, self.u_prev, ref_p, ref_u)
            c.mpc_solves += 1
            c.mpc_fallbacks += int(res.fallback)
            u = np.array([res.v, res.w])
            predicted = res.predicted
            self.prev_ref = ref_p[0]
        else:
            u = np.array([plan.v, plan.w])
            self.prev_ref = plan.trajectory[0] if len(plan.trajectory) else None
        c.effort += control_effort(np.stack([self.u_prev, u]))
        self.u_prev = u

        cycle_ms = (time.perf_counter() - t0) * 1e3
        cpu_end = time.thread_time()
        for stage, ms in zip(STAGES, (cpu_plan - cpu_map, cpu_track - cpu_plan,
                                      cpu_end - cpu_track, cpu_end - cpu0), strict=True):
            c.stage_cpu_ms[stage].add(ms * 1e3)
        c.cycle_ms.add(cycle_ms)
        state = {
            "id": self.id, "tick": sense["tick"], "t": sense["t"],
            "pose": [float(pose[0]), float(pose[1]), float(math.remainder(pose[2], 2 * math.pi))],
            "v": float(v_now), "w": float(w_now), "vd": [float(x) for x in plan.vd],
            "radius": self.robot.radius, "priority": self.priority, "mode": plan.mode,
            "goal": [float(self.goal[0]), float(self.goal[1])],
        }
        if self.plan_age == 0:      # a plan was made this cycle (held cycles report none)
            state["plan_ms"] = plan_ms
        if plan.rank is not None:   # making room for a higher AGV: acting with its precedence
            state["acts_priority"], state["acts_for"] = int(plan.rank[0]), str(plan.rank[1])
        return StepOutput(float(u[0]), float(u[1]), state, plan, predicted,
                          {"plan_ms": plan_ms, "map_ms": map_ms, "cycle_ms": cycle_ms})

    def _plan_due(self, new_frame: bool, ctx: PlanContext) -> bool:
        """Plan this cycle? Every cycle with replan_every = 1. Otherwise every replan_every-th,
        preferring cycles without a camera frame: at 5 Hz frames and 10 Hz control a cycle
        then either maps or plans, and no cycle does both (the p99 cycle is what misses
        deadlines). The map only changes with a frame, so the plan after it loses nothing.
        Sooner when a neighbour, driving on as it last reported, would come into the held
        plan's way (`_held_plan_clear`)."""
        every = self.planner.p.replan_every
        if self.last_plan is None or every == 1 or NO_SAMPLE in self.last_plan.rejected:
            # a brake (no admissible sample) is not held: one brake slows by acc_v * dt (eq
            # 10's window), so held for several cycles it would brake at a fraction of the
            # AGV's rate
            return True
        age = self.plan_age + self.step_ticks     # the last plan's age at this cycle [ticks]
        if age < every:
            if self._held_plan_clear(ctx, age):
                return False
            self.counters.early_plans += 1
            return True
        return not (new_frame and age == every)   # beside a frame: one cycle later instead

    def _held_plan_clear(self, ctx: PlanContext, age: int) -> bool:
        """Does the held plan keep clear, over the next reach_time, of every neighbour heard
        recently, each going straight on at its reported speed? A held plan knows nothing of
        what the neighbours did since it was made."""
        nbs = heard_recently(ctx.neighbours, self.forget_s)
        if not nbs:
            return True
        p = self.planner.p
        steps = max(1, round(p.reach_time / self.dt))
        traj = self.last_plan.trajectory[min(age, len(self.last_plan.trajectory) - 1):][:steps]
        t = self.dt * np.arange(1, len(traj) + 1)
        for nb in nbs:
            x, y, th = nb.pose
            gap = self.robot.radius + nb.radius + p.yield_margin
            dx = traj[:, 0] - (x + nb.v * math.cos(th) * t)
            dy = traj[:, 1] - (y + nb.v * math.sin(th) * t)
            if np.any(dx * dx + dy * dy < gap * gap):
                return False
        return True

    def _held_plan(self, ctx: PlanContext) -> Plan:
        """Between plans: the last plan's trajectory from where this cycle starts on it, its
        mode, and the V_d reachable from the velocity now (what neighbours are told)."""
        last = self.last_plan
        traj = last.trajectory[min(self.plan_age, len(last.trajectory) - 1):]
        core = getattr(self.planner, "core", None)   # a DWA's; other planners: one period
        vd = dynamic_window(ctx.v, ctx.w, self.robot,
                            ctx.dt if core is None else core.window_time(ctx))
        return Plan(v=last.v, w=last.w, trajectory=traj, mode=last.mode, vd=vd,
                    n_samples=0, n_admissible=last.n_admissible, rejected={}, rank=last.rank)

    def map_now(self) -> tuple[np.ndarray, np.ndarray | None, tuple, float]:
        """The 2D map planned on: (occupied, observed or None when all is known, origin of cell
        (0, 0)'s corner, resolution); rows are y."""
        if self.mapper is not None:
            return (self.mapper.occupancy(), self.mapper.flat.known_count > 0,
                    self.mapper.origin2d, self.mapper.params.field_resolution)
        return self.field.occupied, None, self.field.origin, self.field.resolution

    def stats(self) -> dict:
        """Flat counters for the `stats` message."""
        c = self.counters
        plan_p50, plan_p99 = c.plan_ms.percentiles(50, 99)
        cycle_p50, cycle_p99 = c.cycle_ms.percentiles(50, 99)
        return {
            "cycles": c.cycles, "plan_ms_p50": plan_p50, "plan_ms_p99": plan_p99,
            "cycle_ms_p50": cycle_p50, "cycle_ms_p99": cycle_p99,
            "mpc_solves": c.mpc_solves, "mpc_fallbacks": c.mpc_fallbacks,
            "no_admissible": c.no_admissible, "control_effort": c.effort,
            "tracking_error_mean": (c.tracking_error_sum / c.tracking_error_n
                                    if c.tracking_error_n else 0.0),
            "frames": c.frames, "bad_frames": c.bad_frames, "early_plans": c.early_plans,
            **{f"{k}_cpu_ms_mean": v.mean() for k, v in c.stage_cpu_ms.items()},
        }
