"""The DWA core (sample generator + critics) and the two planners built on it."""
from __future__ import annotations

import dataclasses
import math
import zlib

import numpy as np

from agv_agent.planner import types as plan_types
from agv_agent.planner.critics import Candidates, Critic, field_lookup
from agv_agent.planner.dwa_critics import CRITICS, SCORED, build_critics
from agv_agent.planner.navigation import NavigationFunction
from agv_agent.planner.params import PlannerParams
from agv_agent.planner.priority import PriorityRules
from agv_agent.planner.window import dynamic_window, sample_grid
from agv_agent.robot import RobotParams, rollout, wrap_angle

NO_SAMPLE = "no_admissible"   # Plan.rejected key counting cycles that found no sample


class DwaCore:
    """Samples V_m ∩ V_d, rolls them out (eq 8), asks every critic, picks the best (eq 13/16).

    Sigma normalisation: each critic's raw scores are divided by their sum over the admissible
    samples, then weighted by the critic's scale and summed. Knows nothing of any critic.
    """

    def __init__(self, params: PlannerParams, robot: RobotParams, critics: list[Critic]):
        self.p = params
        self.robot = robot
        self.critics = critics

    def turn_steps(self, v: np.ndarray, dt: float) -> np.ndarray:
        """Periods each sample holds its turn rate before it goes straight: turn_distance of
        travel or turn_time, whichever is shorter (at least one period, at most the horizon)."""
        t = np.minimum(self.p.turn_distance / np.maximum(np.abs(v), 1e-6), self.p.turn_time)
        return np.clip(np.round(t / dt).astype(int), 1, self.p.horizon_steps)

    def window_time(self, ctx) -> float:
        return self.p.window_time if self.p.window_time > 0 else ctx.dt

    def evaluate(self, ctx: plan_types.PlanContext, v_cap: float = math.inf, relaxed: bool = False,
                 aim=None, guide=None):
        """One evaluation. Returns (Plan, found) where found says a sample was admissible."""
        vd = dynamic_window(ctx.v, ctx.w, self.robot, self.window_time(ctx))
        v, w = sample_grid(vd, self.p.v_samples, self.p.w_samples, v_cap)
        turns = self.turn_steps(v, ctx.dt)
        traj = rollout(np.asarray(ctx.pose, dtype=float), v, w, ctx.dt, self.p.horizon_steps,
                       turns)
        cand = Candidates(v, w, traj, ctx.dt, relaxed, aim, guide, turns)
        for c in self.critics:
            c.prepare(ctx, cand)
        illegal = np.zeros(v.shape, dtype=bool)
        rejected: dict[str, int] = {}
        cuts = {} if ctx.want_scores else None
        for c in self.critics:
            for name, mask in c.illegal(ctx, cand).items():
                rejected[name] = rejected.get(name, 0) + int(np.count_nonzero(mask))
                illegal |= mask
                if cuts is not None:
                    cuts[name] = cuts[name] | mask if name in cuts else np.asarray(mask, bool)
        ok = ~illegal
        total = np.zeros(v.shape)
        raw = {} if ctx.want_scores else None
        terms = {} if ctx.want_scores else None
        for c in self.critics:
            weight = c.weight(ctx)
            if weight == 0.0 and raw is None:
                continue
            s = c.score(ctx, cand)
            if s is None:
                continue
            if raw is not None:
                raw[c.name] = s
            norm = float(s[ok].sum()) if ok.any() else 0.0
            if norm > 0.0:
                term = (weight / norm) * s         # eq 13 sigma, then the weight
                total += term
                if terms is not None:
                    terms[c.name] = term
        n_ok = int(np.count_nonzero(ok))
        found = n_ok > 0
        choice = None
        if found:
            rank, by = total, "scores"
            escape = self.escape(ctx, cand)
            if escape is not None:
                rank, by = escape, "escape"
            elif float(np.abs(v[ok]).max()) < 0.02:
                # nothing admissible but turning on the spot (hemmed in, or pushed into the
                # margin): face a free way, so that the next cycles can drive out; turning
                # to face the path alone held an AGV against the corner it had cut
                pref = self.preference(ctx, cand, "turn_preference")
                if pref is not None:
                    # of the nearly freest ways, the one the scores like best (towards the
                    # path): the freest alone was often straight back, out of a crowd, and
                    # the AGV spun round and back again when the crowd let it go
                    best = float(pref[ok].max())
                    rank = np.where(pref >= best - 0.2 * abs(best), total, -np.inf)
                    by = "free way"
            i = int(np.argmax(np.where(ok, rank, -np.inf)))
            cmd_v, cmd_w, path = float(v[i]), float(w[i]), traj[i]
            if terms is not None:
                choice = plan_types.Choice(terms, ok, i, by)
        else:
            cmd_v, cmd_w = self.brake(ctx, vd, ctx.goal if aim is None else aim, v, w, cand)
            path = rollout(np.asarray(ctx.pose, dtype=float), np.array([cmd_v]),
                           np.array([cmd_w]), ctx.dt, self.p.horizon_steps)[0]
        plan = plan_types.Plan(v=cmd_v, w=cmd_w, trajectory=path, vd=vd, n_samples=int(v.size),
                      n_admissible=n_ok, rejected=rejected, scores=raw,
                      samples=np.stack([v, w], axis=1) if raw is not None else None,
                      choice=choice, cuts=cuts)
        return plan, found

    def critic(self, name: str) -> Critic | None:
        """The critic of that name, if the planner has it."""
        return next((c for c in self.critics if c.name == name), None)

    def escape(self, ctx, cand) -> np.ndarray | None:
        """The first critic's escape preference, if any critic has one now."""
        for c in self.critics:
            e = c.escape(ctx, cand)
            if e is not None:
                return e
        return None

    def brake_preference(self, ctx, cand) -> np.ndarray | None:
        """The critics' say on where to turn when nothing may drive (larger is better),
        summed; None when no critic has one."""
        return self.preference(ctx, cand, "brake_preference")

    def preference(self, ctx, cand, hook: str) -> np.ndarray | None:
        """The critics' `hook` preferences summed; None when no critic has one."""
        pref = None
        for c in self.critics:
            p = getattr(c, hook)(ctx, cand)
            if p is not None:
                pref = p if pref is None else pref + p
        return pref

    def brake(self, ctx, vd, aim, v=None, w=None, cand=None):
        """No admissible sample: decelerate as hard as eq 10 allows, turning to where the way
        is freest (the critics' `brake_preference`); once (nearly) stopped, turn in place
        towards the goal (a pure rotation never moves the footprint)."""
        v_lo, _, w_lo, w_hi = vd
        if v_lo > 0.05:
            pref = None if cand is None else self.brake_preference(ctx, cand)
            if pref is not None:
                floor = np.flatnonzero(np.isclose(v, v.min()))
                return float(v[floor[0]]), float(w[floor[np.argmax(pref[floor])]])
            return v_lo, float(np.clip(0.0, w_lo, w_hi))
        err = wrap_angle(math.atan2(aim[1] - ctx.pose[1], aim[0] - ctx.pose[0])
                         - ctx.pose[2])
        return v_lo, float(np.clip(2.0 * err, w_lo, w_hi))


class DwaPlanner:
    """Stateful planner: arrival, goal approach, braking and recovery around a DwaCore."""

    # braking and turning on the spot take the window's lowest speed as the braking one: let
    # reverse, "braking" went on at -0.3 m/s and an AGV backed into a wall (crossings aisle-1)
    reverses = False

    def __init__(self, params: PlannerParams, robot: RobotParams, critics: list[Critic]):
        self.p = params
        self.robot = robot
        self.core = DwaCore(params, robot, critics)
        self.blocked_s = 0.0            # time spent without an admissible sample
        self.recover_until = -math.inf  # sim time until which constraints are relaxed
        self.stalls = 0                 # cycles without a sample (for the report)
        # ctx -> (K, 3) discs the navigation path keeps out of; the classic DWA knows no
        # other AGVs, the improved planner sets it (standing_discs)
        self.nav_blocked = None
        self.last_aim = None            # the carrot of the last drive (None: the goal)
        self.turning = False            # turning in place towards the path (turn_in_place)
        self.arrived = False            # at its goal for good (at_goal)
        self.nav = NavigationFunction.from_params(params, robot.radius) \
            if params.heading_aim == "path" else None

    def at_goal(self, ctx: plan_types.PlanContext) -> bool:
        """Arrival, and it is final: the AGV heads for the goal point itself and counts as
        arrived within half the goal tolerance (or stopped within all of it less the pose
        belief's error bound, `safety_margin_min`); then it stays, whatever odometry or
        coasting make of the last centimetres. Stopped 13.9 cm from its goal by its belief
        and 15.2 cm by the world's, an AGV stood arrived for 100 s that the world never
        counted as arrived (warehouse-16 seed 5, camera maps, open-floor critics on).

        An AGV that has driven through that inner disc and has the goal behind it counts as
        arrived too when it stops within the tolerance: otherwise it turns round on the spot to
        come back for the last 10 cm (random-8-8, a goal beside a wall)."""
        d = ctx.goal_distance
        tol = self.robot.goal_tolerance
        inner = tol - self.p.safety_margin_min
        if d <= 0.5 * tol:
            self.arrived = True
        elif d <= inner:
            stop = self.stop_distance(ctx)
            if stop <= inner or (stop <= tol and self.goal_behind(ctx)):
                self.arrived = True
        return self.arrived

    @staticmethod
    def goal_behind(ctx: plan_types.PlanContext) -> bool:
        """Whether the goal point lies behind the AGV's heading."""
        bearing = math.atan2(ctx.goal[1] - ctx.pose[1], ctx.goal[0] - ctx.pose[0])
        return math.cos(wrap_angle(bearing - ctx.pose[2])) < 0.0

    def stop_distance(self, ctx: plan_types.PlanContext) -> float:
        """How far from the goal the AGV comes to rest if it brakes now (straight on at the
        braking rate)."""
        run = ctx.v * abs(ctx.v) / (2.0 * self.robot.brake_v)
        x = ctx.pose[0] + run * math.cos(ctx.pose[2])
        y = ctx.pose[1] + run * math.sin(ctx.pose[2])
        return math.hypot(ctx.goal[0] - x, ctx.goal[1] - y)

    def approach_cap(self, ctx: plan_types.PlanContext, goal) -> float:
        """Speed cap that makes the AGV arrive instead of orbiting: v <= sqrt(2 a d), braking
        to a stop on the goal point, and near the goal also v <= v_max cos(heading error) so
        it turns first, then drives in."""
        dx, dy = goal[0] - ctx.pose[0], goal[1] - ctx.pose[1]
        d = math.hypot(dx, dy)
        cap = math.sqrt(2.0 * self.p.goal_decel * d)
        if d < self.p.approach_radius:
            err = wrap_angle(math.atan2(dy, dx) - ctx.pose[2])
            cap = min(cap, self.robot.v_max * max(math.cos(err), 0.0))
        return cap

    def path_error(self, ctx, aim, guide) -> float | None:
        """Heading error [rad] to the carrot seen from here (the path's direction between
        cell centres where there is none; the goal's bearing without a path). The carrot is
        the exact one of this pose: beside a door post the interpolated direction mixed the
        way along the wall with the way through the door and pointed at the post."""
        x, y, th = (float(a) for a in ctx.pose)
        if aim is not None and math.hypot(aim[0] - x, aim[1] - y) > self.p.turn_aim_min:
            return wrap_angle(math.atan2(aim[1] - y, aim[0] - x) - th)
        along = math.nan
        if guide is not None:
            along = float(guide.path_heading(np.array([x]), np.array([y]))[0])
        if math.isnan(along):
            if math.hypot(ctx.goal[0] - x, ctx.goal[1] - y) < 1e-6:
                return None
            along = math.atan2(ctx.goal[1] - y, ctx.goal[0] - x)
        return wrap_angle(along - th)

    def way_free(self, ctx, heading: float, length: float = 0.6) -> bool:
        """Is the way `length` straight ahead along `heading` clear of map obstacles and of
        the neighbours' bodies (with the safety margin)? Turning on the spot to face a
        blocked way only made AGVs in a jam swing to and fro."""
        s = np.linspace(0.1, length, 6)
        x = ctx.pose[0] + s * math.cos(heading)
        y = ctx.pose[1] + s * math.sin(heading)
        # the map as the obstacle critic's slow samples see it (a door post already inside
        # the margin forbids only a way deeper into it); the bare radius without that critic
        clear = self.core.critic("dist")
        if not (clear.way_clear(ctx, x, y) if clear is not None
                else np.all(field_lookup(ctx.field, x, y) >= self.robot.radius)):
            return False
        need = self.robot.radius + self.p.safety_margin
        for nb in ctx.neighbours:
            if np.any(np.hypot(x - nb.pose[0], y - nb.pose[1]) < need + nb.radius):
                return False
        return True

    def tight(self, ctx) -> bool:
        """Is the map within `turn_room` of the footprint, where a curve swings into it?"""
        here = float(field_lookup(ctx.field, np.array([ctx.pose[0]]), np.array([ctx.pose[1]]))[0])
        return here < self.robot.radius + self.p.turn_room

    def turn_in_place(self, ctx, aim, guide) -> plan_types.Plan | None:
        """Facing far off the path, turn on the spot at the robot's rate (braking to stop on
        the path's heading) before the DWA drives again. A DWA sample's heading is judged
        after a constant turn rate, so from far off it only ever turns as fast as closes the
        error over that time: 45 degrees took the AGV 7 s."""
        err = self.path_error(ctx, aim, guide)
        # only the way up to the goal need be free: an AGV 16 cm short of a goal beside a
        # parked one never turned to face it, since 60 cm on ran into the parked one, and
        # it stood there to the end (crossings doorway-4-0)
        length = min(0.6, max(0.15, ctx.goal_distance))
        if err is None or not self.way_free(ctx, ctx.pose[2] + err, length):
            self.turning = False
            return None
        if abs(ctx.v) > self.p.turn_in_place_speed:     # under way: the DWA curves onto it
            self.turning = False
            return None
        start, until = math.radians(self.p.turn_in_place_deg), math.radians(self.p.turn_until_deg)
        if abs(ctx.v) < 0.05 and self.tight(ctx):
            # from rest in a lane nothing turns faster; with room round it the AGV curves out
            # while it speeds up (turning first cost a lone AGV a second at the start)
            start = min(start, math.radians(self.p.turn_at_rest_deg))
        # a turn ends on the heading, not just near it: handed over while still spinning, the
        # DWA (its turn rate moves by acc_w dt a period) overshot and swung back
        done = abs(err) < until and abs(ctx.w) < self.robot.acc_w * ctx.dt
        if (done if self.turning else abs(err) < start) or self.p.turn_in_place_deg >= 180.0:
            self.turning = False
            return None
        self.turning = True
        vd = dynamic_window(ctx.v, ctx.w, self.robot, self.core.window_time(ctx))
        rate = min(self.robot.w_max, math.sqrt(2.0 * self.robot.brake_w * 0.8 * abs(err)))
        w = float(np.clip(math.copysign(rate, err), vd[2], vd[3]))
        v = vd[0]
        path = rollout(np.asarray(ctx.pose, dtype=float), np.array([v]), np.array([w]),
                       ctx.dt, self.p.horizon_steps)[0]
        return plan_types.Plan(v=v, w=w, trajectory=path, vd=vd, n_samples=0, n_admissible=0,
                      rejected={})

    def stop_plan(self, ctx, mode: str) -> plan_types.Plan:
        vd = dynamic_window(ctx.v, ctx.w, self.robot, self.core.window_time(ctx))
        path = np.repeat(np.asarray(ctx.pose, dtype=float)[None, :], self.p.horizon_steps, 0)
        return plan_types.Plan(v=0.0, w=0.0, trajectory=path, mode=mode, vd=vd)

    def drive(self, ctx: plan_types.PlanContext, goal, v_cap: float, mode: str) -> plan_types.Plan:
        """Plan towards `goal` (may be a temporary one) with the speed cap; handles stalls."""
        if goal is not ctx.goal:
            ctx = dataclasses.replace(ctx, goal=np.asarray(goal, dtype=float), goal_final=False)
        cap = min(v_cap, self.approach_cap(ctx, goal))
        relaxed = ctx.t < self.recover_until
        aim = None
        if self.nav is not None:
            if self.nav.built_at == -math.inf:   # a fixed per-agent phase of the refreshes
                self.nav.refresh_offset_s = self.p.nav_refresh_s * (
                    zlib.crc32(ctx.agent_id.encode()) % 997) / 997
            blocked = None if self.nav_blocked is None else self.nav_blocked(ctx)
            self.nav.update(ctx.field, goal, ctx.t, blocked, ctx.pose)
            aim = self.nav.carrot(ctx.pose)
        self.last_aim = aim             # for `agv-fleet trace`: where heading pointed
        if relaxed:
            cap = min(cap, self.p.recovery_speed)
        guide = self.nav if aim is not None else None
        turn = self.turn_in_place(ctx, aim, guide)
        if turn is not None:
            turn.mode = mode
            return turn
        plan, found = self.core.evaluate(ctx, cap, relaxed, aim, guide)
        if not found and not relaxed and self.blocked_s + ctx.dt >= self.p.recovery_after_s:
            # blocked for a while: relax now rather than brake once more
            self.recover_until = ctx.t + self.p.recovery_duration_s
            relaxed = True
            plan, found = self.core.evaluate(ctx, min(cap, self.p.recovery_speed), True, aim,
                                             guide)
        if found:
            self.blocked_s = 0.0
        else:
            self.blocked_s += ctx.dt
            self.stalls += 1
            plan.rejected[NO_SAMPLE] = 1
        plan.mode = mode
        return plan


class BaselinePlanner(DwaPlanner):
    """The classic DWA of Section 2: heading, dist, vel; constraints eq 11 and collision."""

    kind = "baseline"
    critic_names = tuple(CRITICS)
    weighted_critics = SCORED
    default_critics = ("heading", "dist", "vel")

    def __init__(self, params: PlannerParams, robot: RobotParams, floor=None):
        # the paper's comparison: vel weighs gamma alone, not more among other AGVs
        params = dataclasses.replace(params, vel_open_weight=None)
        super().__init__(params, robot, build_critics(
            params, robot, params.critics or self.default_critics))

    def plan(self, ctx: plan_types.PlanContext) -> plan_types.Plan:
        if self.at_goal(ctx):
            return self.stop_plan(ctx, plan_types.ARRIVED)
        return self.drive(ctx, ctx.goal, math.inf, plan_types.DRIVING)


class ImprovedPlanner(DwaPlanner):
    """The improved DWA of Section 4: eq 16 with hide, the V_d reachable-region constraint and
    the priority rules (yield at crossings, retreat from single-lane head-on conflicts), and,
    when weighted, the gap it leaves to the higher AGVs on open floor (PassingGapCritic)."""

    kind = "improved"
    critic_names = tuple(CRITICS)
    weighted_critics = SCORED
    default_critics = ("heading", "dist", "vel", "hide", "gap", "side", "agv_reach")

    def __init__(self, params: PlannerParams, robot: RobotParams, floor=None):
        super().__init__(params, robot, build_critics(
            params, robot, params.critics or self.default_critics, sensed_agv_discs))
        self.rules = PriorityRules(params, robot)
        self.nav_blocked = standing_discs

    def plan(self, ctx: plan_types.PlanContext) -> plan_types.Plan:
        heard = heard_recently(ctx.neighbours, self.p.stale_forget_s)
        if len(heard) != len(ctx.neighbours):
            ctx = dataclasses.replace(ctx, neighbours=heard)
        decision = self.rules.decide(ctx, self.nav)
        if decision.rank is not None:       # making room: it acts with the other's precedence
            ctx = dataclasses.replace(ctx, rank=decision.rank)
        if decision.hold:
            plan = self.stop_plan(ctx, decision.mode)
        elif decision.goal is not None:     # making way takes it off its goal
            self.arrived = False
            plan = self.drive(ctx, decision.goal, decision.v_cap, decision.mode)
        elif self.at_goal(ctx):
            plan = self.stop_plan(ctx, plan_types.ARRIVED)
        else:
            plan = self.drive(ctx, ctx.goal, decision.v_cap, decision.mode)
        plan.rank = decision.rank
        return plan


def discs(neighbours) -> np.ndarray:
    """Neighbours as discs (N, 3): x, y, radius."""
    return np.asarray([(nb.pose[0], nb.pose[1], nb.radius) for nb in neighbours],
                      dtype=float).reshape(-1, 3)


def heard_recently(neighbours, forget_s: float) -> list:
    """The neighbours whose information is at most `forget_s` old. An older state says nothing
    any more about where that AGV is: the link keeps the last state of an AGV that left radio
    range for good, and used as a disc, a hide point or a priority conflict it is a ghost. In
    warehouse-8 seed 3 an AGV yielded 25 s to a higher one's 16-40 s old state, then stood
    35 s pinned between a rack corner and that state's disc (the other AGV had arrived 12 m
    away). A vanished AGV is no ghost: the link hands it on as stopped, with age 0, where
    the world brakes it; the camera map shows any AGV the radio does not."""
    return [nb for nb in neighbours if nb.age_s <= forget_s]


def sensed_agv_discs(ctx: plan_types.PlanContext) -> np.ndarray:
    """Neighbours within r_s as discs: what the camera shows of them."""
    return discs(nb for nb in ctx.neighbours if math.hypot(
        nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1]) <= ctx.sense_range)


def standing_discs(ctx: plan_types.PlanContext,
                   standing_speed: float = plan_types.STANDING_SPEED) -> np.ndarray:
    """Neighbours the path should go round, as discs: those stopped for good (a vanished
    process's AGV, braked by the world; a collided one) or arrived, and those standing still
    within r_s. The map never shows AGVs (the camera mapper masks them, a prior map never had
    them), so the path ran straight through an AGV parked in the way and the heading term
    held the planner against it."""
    passive = (plan_types.STOPPED, plan_types.ARRIVED)
    return discs(nb for nb in ctx.neighbours if nb.mode in passive or (
        abs(nb.v) < standing_speed and math.hypot(nb.pose[0] - ctx.pose[0],
                                                  nb.pose[1] - ctx.pose[1]) <= ctx.sense_range))


def make_planner(kind: str, params: PlannerParams | None = None,
                 robot: RobotParams | None = None, floor=None):
    """A planner by registry name ("baseline", "improved", "orca") or `module:Class`
    (agv_agent.planner.registry). Raises registry.PlannerConfigError on a bad kind."""
    from agv_agent.planner import registry

    return registry.make(kind, params or PlannerParams(), robot or RobotParams(), floor)
