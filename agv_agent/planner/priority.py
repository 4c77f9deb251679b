"""Priority rules of Section 4's special cases, detected from the own map + received states.

(a) Crossing: our path and a higher AGV's way meet ahead of both, at an angle, where an arm
    leading in is too narrow to pass, and they would get there at similar times: the
    lower-priority AGV caps its speed so it stops short of the meeting point (mode
    "yielding") until the higher one's way no longer meets ours.
(b) Single-lane head-on: the other AGV is ahead, heading towards us, and the map between us has a
    cross-section too narrow for both side by side (half-width < r1 + r2 + pass_margin). The
    lower-priority AGV turns in place and drives back out of the narrow section to a free spot
    beside the higher one's way (mode "retreating"), waits there ("yielding"), and resumes when
    the higher one has passed it or no narrow section separates them any more.
(c) Make way (not in the paper, for crowds): we stand in the lane just ahead of a slow
    (blocked) higher-priority AGV: drive to the nearest free spot beside its lane ("retreating")
    and wait there ("yielding") until it has passed us, moved away, or the wait timed out.
Priority: the larger number goes first; ties go to the lexicographically smaller id. The order is
total, so waits cannot form a cycle; every wait also times out (then the conflict is ignored for
a cool-down), so nothing waits forever.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner import types as plan_types
from agv_agent.planner.critics import field_lookup
from agv_agent.planner.navigation import NavigationFunction
from agv_agent.planner.params import PlannerParams
from agv_agent.planner.room import polyline_distance, room_target
from agv_agent.robot import RobotParams, wrap_angle

PASSIVE = (plan_types.ARRIVED, plan_types.STOPPED)   # neighbours in these modes go nowhere
CARRY_HOLD_S = 1.0      # a rank we acted with still counts as ours this long after [s]
ROOM_SEARCH_S = 1.0     # on the way to a room, search for it again this often [s]


def goes_first(prio_a: int, id_a: str, prio_b: int, id_b: str) -> bool:
    """True if AGV a has precedence over b: larger priority, then smaller id."""
    return prio_a > prio_b or (prio_a == prio_b and id_a < id_b)


def ahead_of(a: tuple[int, str], b: tuple[int, str]) -> bool:
    """goes_first on (priority, id) precedences; an AGV never goes first over itself."""
    return a != b and goes_first(a[0], a[1], b[0], b[1])


def half_width(field: DistanceField, pts: np.ndarray, normal, reach: float = 1.5) -> np.ndarray:
    """Largest obstacle clearance on the free cross-section through each point (M, 2) along
    `normal` (one (2,) for all, or one per point (M, 2)): about half the local corridor
    width; 0 where the point itself is occupied."""
    step = field.resolution
    n = int(math.ceil(reach / step))
    offs = np.arange(-n, n + 1) * step
    normal = np.asarray(normal, dtype=float).reshape(-1, 2)
    px = pts[:, 0:1] + offs[None, :] * normal[:, 0:1]
    py = pts[:, 1:2] + offs[None, :] * normal[:, 1:2]
    d = field_lookup(field, px, py)
    free = d > 0.0
    right = np.logical_and.accumulate(free[:, n:], axis=1)
    left = np.logical_and.accumulate(free[:, n::-1], axis=1)
    return np.maximum(np.where(right, d[:, n:], 0.0).max(axis=1),
                      np.where(left, d[:, n::-1], 0.0).max(axis=1))


def wall_normal(field: DistanceField, p, min_slope: float = 0.7):
    """The direction straight away from the nearest wall at p (the field's gradient), or None
    near a lane's centre line, where the walls either side pull equally and the gradient says
    nothing. A cross-section along it runs across the lane the point is in, whichever way a
    path through the point goes."""
    h = field.resolution
    x, y = float(p[0]), float(p[1])
    d = field_lookup(field, np.array([x + h, x - h, x, x]), np.array([y, y, y + h, y - h]))
    g = np.array([d[0] - d[1], d[2] - d[3]]) / (2.0 * h)
    n = float(np.hypot(*g))
    return None if n < min_slope else g / n


def segment_points(p, q, step: float = 0.1):
    """Points every `step` from p towards q (up to, not at, q) and the unit normal of the
    segment, or None when p and q (2,) coincide."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    d = float(np.hypot(*(q - p)))
    if d < 1e-6:
        return None
    u = (q - p) / d
    return p[None, :] + np.arange(0.0, d, step)[:, None] * u[None, :], np.array([-u[1], u[0]])


def coming_at(pose, other, angle_deg: float) -> bool:
    """Do two AGVs at poses (x, y, theta) come at each other: headings within `angle_deg` of
    opposite, each ahead of the other?"""
    th, thj = float(pose[2]), float(other[2])
    opposite = math.cos(thj - th) < -math.cos(math.radians(angle_deg))
    to_other = math.atan2(other[1] - pose[1], other[0] - pose[0])
    ahead = math.cos(wrap_angle(to_other - th)) > 0.0
    i_ahead = math.cos(wrap_angle(to_other + math.pi - thj)) > 0.0
    return opposite and ahead and i_ahead


def lane_half_widths(field: DistanceField, path: np.ndarray) -> np.ndarray:
    """half_width at each point (M >= 2, 2) of a path, across the path's own direction there,
    taken over a few cells (grid paths zigzag)."""
    i = np.arange(len(path))
    run = path[np.minimum(i + 3, len(path) - 1)] - path[np.maximum(i - 3, 0)]
    run = run / np.maximum(np.hypot(run[:, 0], run[:, 1]), 1e-9)[:, None]
    return half_width(field, path, np.stack([-run[:, 1], run[:, 0]], axis=1))


def path_lengths(pts: np.ndarray) -> np.ndarray:
    """Arc length from the first point to each point of a polyline (K, 2)."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])


def direction_at(pts: np.ndarray, k: int, span: int = 3) -> np.ndarray:
    """The polyline's unit direction at point k, over `span` points either side (a grid
    path zigzags from cell to cell)."""
    a, b = pts[max(k - span, 0)], pts[min(k + span, len(pts) - 1)]
    d = np.subtract(b, a)
    n = float(np.hypot(*d))
    return d / n if n > 1e-9 else np.array([1.0, 0.0])


def earliest_arrival(s: float, v: float, robot: RobotParams) -> float:
    """The least time to drive s metres from speed v, accelerating at acc_v up to v_max."""
    a, v_max = robot.acc_v, robot.v_max
    t_acc = max(v_max - v, 0.0) / a
    s_acc = 0.5 * (v + v_max) * t_acc
    if s <= s_acc:
        return (math.sqrt(v * v + 2.0 * a * s) - v) / a
    return t_acc + (s - s_acc) / v_max


@dataclass
class Decision:
    """What the rules ask of this cycle: a mode, a speed cap, optionally a temporary goal."""

    mode: str = plan_types.DRIVING
    v_cap: float = math.inf
    goal: np.ndarray | None = None
    hold: bool = False            # stand still (waiting at the retreat spot)
    rank: tuple[int, str] | None = None   # the precedence of the AGV it makes room for


@dataclass
class MakeWay:
    other: str                    # the blocked higher-priority AGV we step aside for
    target: np.ndarray            # a free spot beside its lane
    since: float
    waiting: bool = False
    rank: tuple[int, str] | None = None   # its precedence: ours while we make room
    searched: float = -math.inf   # when the room was last searched for


@dataclass
class Retreat:
    other: str                    # the higher-priority AGV we make room for
    target: np.ndarray | None     # where to wait (None: wait where we are)
    away: np.ndarray              # unit vector pointing from the other AGV to us at the start
    since: float
    waiting: bool = False
    rank: tuple[int, str] | None = None   # its precedence: ours while we make room
    searched: float = -math.inf   # when the room was last searched for


class PriorityRules:
    """Stateful per-AGV rule engine; `decide(ctx)` once per cycle."""

    def __init__(self, params: PlannerParams, robot: RobotParams):
        self.p = params
        self.robot = robot
        self.retreat: Retreat | None = None
        self.make_way: MakeWay | None = None
        self.cooldown: dict[str, float] = {}        # other id -> ignore its conflicts until t
        self.yield_since: dict[str, float] = {}     # other id -> start of the current wait
        self.ways: dict[str, NavigationFunction] = {}   # other id -> its cost-to-go (way_of)
        self.guide = None                  # our own navigation function, this cycle's
        self.carried: dict[tuple[int, str], float] = {}   # rank we acted with -> until when
                                           #   it still counts as ours (see gives_way_too)

    # ------------------------------------------------------------------ helpers
    def higher(self, ctx: plan_types.PlanContext):
        """Neighbours in range that go before us and are still on their way."""
        for nb in ctx.neighbours:
            if nb.mode in PASSIVE or self.cooldown.get(nb.id, -math.inf) > ctx.t:
                continue
            if not ahead_of(nb.precedence, ctx.precedence) or self.gives_way_too(ctx, nb):
                continue
            if math.hypot(nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1]) > ctx.comm_range:
                continue
            yield nb

    def gives_way_too(self, ctx, nb) -> bool:
        """Does nb act with a rank we act with (or did within CARRY_HOLD_S), while on its own
        it goes after us? Then it makes room for the same AGV as we do, or for us, and we owe
        it nothing. In a one-lane aisle an AGV made room for a lower one that was retreating
        from it, both with the rank of a third that had passed them: each waited for the
        other 25 s (crossings aisle-1 seed 3)."""
        return nb.rank is not None and self.carried.get(nb.rank, -math.inf) >= ctx.t and \
            ahead_of(ctx.precedence, (nb.priority, nb.id))

    def narrow_between(self, ctx, nb) -> bool:
        """A cross-section on the segment between us is too narrow for both side by side, and
        no wall separates us (an occupied point or cell on the segment)."""
        seg = segment_points(ctx.pose[:2], nb.pose[:2])
        if seg is None:
            return False
        pts, normal = seg
        if np.any(field_lookup(ctx.field, pts[:, 0], pts[:, 1]) <= 0.0) or \
                ctx.field.occupied_on_segment(ctx.pose[:2], nb.pose[:2]):
            return False
        hw = half_width(ctx.field, pts, normal)
        return bool(np.any(hw < self.robot.radius + nb.radius + self.p.pass_margin))

    def no_room_beside(self, ctx, point, heading: float, nb) -> bool:
        """Is the free cross-section through `point` too narrow for this AGV and nb side by
        side, both across `heading` and straight away from the nearest wall (wall_normal)?
        Where it is wide enough they pass each other; the rules are for the places where they
        cannot (the paper's "terrain limits" the avoidance)."""
        normals = [(-math.sin(heading), math.cos(heading))]
        across = wall_normal(ctx.field, point)
        if across is not None:
            normals.append(across)
        pts = np.repeat(np.asarray(point, dtype=float)[None, :2], len(normals), axis=0)
        hw = half_width(ctx.field, pts, np.array(normals))
        return bool(np.all(hw < self.robot.radius + nb.radius + self.p.pass_margin))

    def room_to_pass(self, ctx, nb) -> bool:
        """Could nb squeeze past us where we stand, on one side or the other (the free
        span beside our body, across its lane, fits its body with a gap)? In the open it
        can, and goes round us; in a door or an aisle it cannot, and we must move. Other
        AGVs standing there take the room as a wall does: two AGVs each with room beside them
        on the map, one either side of a higher one's way, both stood in it for good
        (warehouse-16 seed 3)."""
        th = self.lane_heading(nb)
        n = np.array([-math.sin(th), math.cos(th)])
        p = np.asarray(ctx.pose[:2], dtype=float)
        need = 2.0 * nb.radius + 2.0 * self.p.agv_margin + self.p.pass_margin
        s = np.arange(self.robot.radius, self.robot.radius + need + 0.11, 0.05)
        others = [o for o in ctx.neighbours if o.id != nb.id and math.hypot(
            o.pose[0] - p[0], o.pose[1] - p[1]) < self.robot.radius + need + o.radius + 0.2]
        for side in (1.0, -1.0):
            pts = p[None, :] + side * s[:, None] * n[None, :]
            if not np.all(field_lookup(ctx.field, pts[:, 0], pts[:, 1]) > 0.0):
                continue
            if all(np.all(np.hypot(pts[:, 0] - o.pose[0], pts[:, 1] - o.pose[1]) > o.radius)
                   for o in others):
                return True
        return False

    def is_head_on(self, ctx, nb) -> bool:
        d = math.hypot(nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1])
        if d > self.p.head_on_range:
            return False
        return coming_at(ctx.pose, nb.pose, self.p.head_on_angle_deg) and \
            self.narrow_between(ctx, nb) and self.lane_shared(ctx, nb, d)

    def lane_shared(self, ctx, nb, d: float) -> bool:
        """Do the two really meet in that narrow section? nb's way runs through where we stand,
        our own path runs through where it stands, and the stretch of its way up to us has a
        cross-section too narrow for both. From the headings and the straight segment alone,
        an AGV waiting in a gap between two pillars, facing south while its way led west,
        read as coming at one that drove north-west past the gap, which backed off and stood
        12 s in the open (pillars-5-0)."""
        p = np.asarray(ctx.pose[:2], dtype=float)
        near = self.lane_half(nb)
        way = self.way_of(ctx, nb)
        gaps = np.hypot(way[:, 0] - p[0], way[:, 1] - p[1])
        k = int(np.argmin(gaps))
        if gaps[k] >= near:
            return False                   # its way does not come to us
        mine = None if self.guide is None else self.guide.path(ctx.pose, d + 1.0)
        if mine is not None and len(mine) > 1 and \
                polyline_distance(np.array(nb.pose[0]), np.array(nb.pose[1]), mine) >= near:
            return False                   # our path does not lead to it
        stretch = way[:k + 1]
        if len(stretch) < 2:
            return True
        return bool(lane_half_widths(ctx.field, stretch).min()
                    < self.robot.radius + nb.radius + self.p.pass_margin)

    def way_of(self, ctx, nb) -> np.ndarray:
        """Where nb drives next, on our map: its cost-to-go path towards its goal from where
        it stands, way_length metres (straight along its heading if we see no way)."""
        nav = self.ways.get(nb.id)
        if nav is None or nav.radius != nb.radius:
            nav = self.ways[nb.id] = NavigationFunction.from_params(self.p, nb.radius)
        nav.update(ctx.field, nb.goal, ctx.t, None, nb.pose)
        pts = nav.path(nb.pose, self.p.way_length)
        if pts is None or len(pts) < 2:
            th = nb.pose[2]
            pts = np.array([nb.pose[:2], (nb.pose[0] + self.p.way_length * math.cos(th),
                                          nb.pose[1] + self.p.way_length * math.sin(th))])
        return pts

    def in_way(self, ctx, nb, way) -> bool:
        """We stand in the stretch of nb's way just ahead of it (within make_way_range)."""
        along = path_lengths(way)
        ahead = way[(along >= nb.radius) & (along <= self.p.make_way_range)]
        if len(ahead) == 0:
            return False
        d = polyline_distance(np.array(ctx.pose[0]), np.array(ctx.pose[1]), ahead)
        return bool(d < self.lane_half(nb))

    def room(self, ctx, nb, way):
        """The nearest place out of nb's way for us (room.room_target), or None."""
        others = [(o.pose[0], o.pose[1], o.radius) for o in ctx.neighbours if o.id != nb.id]
        return room_target(ctx.field, ctx.pose[:2], self.robot.radius, nb.pose[:2], nb.radius,
                           way, others, margin=self.p.safety_margin + 0.05,
                           gap=self.p.make_way_gap, reach=self.p.retreat_search)

    # ------------------------------------------------------------------ the rules
    def decide(self, ctx: plan_types.PlanContext, guide=None) -> Decision:
        """This cycle's decision. `guide`: our own navigation function (its path tells where
        we head better than our heading does, e.g. while we still face off it)."""
        dec = self._decide(ctx, guide)
        if dec.rank is not None:
            # held a moment beyond: the one that took the rank from us shows it a cycle later
            self.carried[dec.rank] = ctx.t + CARRY_HOLD_S
        self.carried = {r: t for r, t in self.carried.items() if t >= ctx.t}
        return dec

    def _decide(self, ctx: plan_types.PlanContext, guide=None) -> Decision:
        self.guide = guide
        dec = self.continue_retreat(ctx)
        if dec is not None:
            return dec
        for nb in self.higher(ctx):
            if self.is_head_on(ctx, nb):
                target = self.room(ctx, nb, self.way_of(ctx, nb))
                away = np.subtract(ctx.pose[:2], nb.pose[:2])
                away = away / max(float(np.hypot(*away)), 1e-6)
                self.retreat = Retreat(nb.id, target, away, ctx.t, rank=nb.precedence,
                                       searched=ctx.t)
                dec = self.continue_retreat(ctx)
                if dec is not None:
                    return dec
        dec = self.continue_make_way(ctx)
        if dec is not None:
            return dec
        for nb in self.higher(ctx):
            if nb.v >= self.p.make_way_speed or math.hypot(
                    nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1]) > \
                    self.p.make_way_range + self.robot.radius + nb.radius:
                continue
            way = self.way_of(ctx, nb)
            on_goal = math.hypot(nb.goal[0] - ctx.pose[0], nb.goal[1] - ctx.pose[1]) < \
                self.robot.radius + nb.radius + self.p.make_way_gap
            if self.in_way(ctx, nb, way) and (on_goal or not self.room_to_pass(ctx, nb)):
                target = self.room(ctx, nb, way)
                if target is not None:
                    self.make_way = MakeWay(nb.id, target, ctx.t, rank=nb.precedence,
                                           searched=ctx.t)
                    dec = self.continue_make_way(ctx)
                    if dec is not None:
                        return dec
        return self.crossing(ctx)

    # ------------------------------------------------------------------ (c) make way
    def lane_heading(self, nb) -> float:
        """Where nb's lane runs: along its heading, or straight to its goal when that is
        within make_way_range (it turns in place to face it first). From the heading alone,
        an AGV backing off its goal column read a higher one's lane as pointing away from
        the goal it was about to turn to, waited in its way, and the two stood 60 s
        (warehouse-8 seed 5 with the big-fleet profile)."""
        gx, gy = nb.goal
        dx, dy = gx - nb.pose[0], gy - nb.pose[1]
        if 1e-3 < math.hypot(dx, dy) < self.p.make_way_range:
            return math.atan2(dy, dx)
        return nb.pose[2]

    def lane_coords(self, p, nb):
        """(along, lateral) of point p in nb's lane frame (origin nb, x along its lane)."""
        th = self.lane_heading(nb)
        c, s = math.cos(th), math.sin(th)
        rx, ry = p[0] - nb.pose[0], p[1] - nb.pose[1]
        return rx * c + ry * s, c * ry - s * rx

    def lane_half(self, nb) -> float:
        return self.robot.radius + nb.radius + self.p.make_way_gap

    def _wait_over(self, ctx, other: str, since: float, timeout_s: float):
        """Shared end of every give-way: the other AGV is gone or passive, or we waited long
        enough (then it gets no priority over us for a cooldown, so waits cannot deadlock).
        Returns (the other AGV's state or None, whether the wait is over)."""
        nb = next((n for n in ctx.neighbours if n.id == other), None)
        if nb is None or nb.mode in PASSIVE or self.gives_way_too(ctx, nb) or \
                not ahead_of(nb.precedence, ctx.precedence):
            return nb, True
        if ctx.t - since > timeout_s:
            self.cooldown[other] = ctx.t + self.p.priority_cooldown_s
            return nb, True
        return nb, False

    def continue_make_way(self, ctx) -> Decision | None:
        m = self.make_way
        if m is None:
            return None
        nb, done = self._wait_over(ctx, m.other, m.since, self.p.make_way_timeout_s)
        if not done:
            along, _ = self.lane_coords(ctx.pose, nb)
            d = math.hypot(nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1])
            # it has passed us (we are behind it) or moved on out of range
            done = along < -(self.robot.radius + nb.radius) or d > self.p.make_way_range + 1.0
        if done:
            self.make_way = None
            return None
        m.rank = nb.precedence     # the rank it acts with now (it may have dropped one)
        self.keep_room(ctx, nb, m)
        if m.target is None:
            self.make_way = None
            return None
        return self._drive_out(ctx, m)

    def continue_retreat(self, ctx) -> Decision | None:
        r = self.retreat
        if r is None:
            return None
        nb, done = self._wait_over(ctx, r.other, r.since, self.p.yield_timeout_s)
        if not done:
            rel = np.array([nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1]])
            passed = float(rel @ r.away) > 0.0 or float(np.hypot(*rel)) > self.p.head_on_range
            # waiting where we stand, the conflict may also dissolve (it turned off); from
            # the room we drove to the section looks wide, but its way still runs back past
            # us: going back before it has passed drove the two into the same lane again
            done = passed or (r.target is None and not self.narrow_between(ctx, nb))
        if done:
            self.retreat = None
            return None
        r.rank = nb.precedence
        self.keep_room(ctx, nb, r)
        if r.target is None:
            return Decision(mode=plan_types.YIELDING, v_cap=0.0, hold=abs(ctx.v) < 0.05,
                            rank=r.rank)
        return self._drive_out(ctx, r)

    def keep_room(self, ctx, nb, move) -> None:
        """Search the room again once it is no room any more: nb's way, seen from where nb is
        now, runs through it, or our map now shows it too close to an obstacle. Found once,
        the room was off the first way_length of nb's way and on what the camera had not yet
        seen: an AGV drove into a block's unseen face, another to an aisle's mouth on the
        higher one's way on, and each stood there in that way until the wait timed out."""
        if move.target is None:
            return
        t = np.asarray(move.target, dtype=float)
        way = self.way_of(ctx, nb)
        # half the gap in hand: the way bends a little from cycle to cycle
        off = self.robot.radius + nb.radius + 0.5 * self.p.make_way_gap
        clear = float(field_lookup(ctx.field, t[0:1], t[1:2])[0])
        valid = polyline_distance(t[0:1], t[1:2], way)[0] >= off and \
            clear >= self.robot.radius + self.p.safety_margin
        # on the way there, the search again now and then: the map may have closed the way
        # to it (the room's own clearance says nothing of a block's face seen on the way)
        if valid and (move.waiting or ctx.t - move.searched < ROOM_SEARCH_S):
            return
        move.searched = ctx.t
        move.target = self.room(ctx, nb, way)
        move.waiting = False

    def _drive_out(self, ctx, move) -> Decision:
        """Make-way and retreat alike: drive to `move.target` (turning in place first), then
        wait there until the conflict is over."""
        d = math.hypot(move.target[0] - ctx.pose[0], move.target[1] - ctx.pose[1])
        if move.waiting or d <= self.robot.goal_tolerance:
            move.waiting = True
            return Decision(mode=plan_types.YIELDING, v_cap=0.0, goal=move.target,
                            hold=abs(ctx.v) < 0.05, rank=move.rank)
        err = wrap_angle(math.atan2(move.target[1] - ctx.pose[1], move.target[0] - ctx.pose[0])
                         - ctx.pose[2])
        cap = self.robot.v_max * max(math.cos(err), 0.0)
        return Decision(mode=plan_types.RETREATING, v_cap=cap,
                        goal=move.target, rank=move.rank)

    def own_path(self, ctx) -> np.ndarray:
        """Where we drive next: down our own cost-to-go (its path tells where we head better
        than our heading does, e.g. while we still face off it), else straight ahead."""
        length = self.p.crossing_lookahead + 2.0
        way = None if self.guide is None else self.guide.path(ctx.pose, length)
        if way is not None and len(way) > 1:
            return way
        th = float(ctx.pose[2])
        s = np.arange(0.0, length + 0.05, 0.1)[:, None]
        return np.asarray(ctx.pose[:2], dtype=float)[None, :] + s * [math.cos(th), math.sin(th)]

    def crossing(self, ctx) -> Decision:
        """Rule (a): slow down to stop before where our path meets a higher AGV's way.

        Where they meet is read off the two paths (ours down our cost-to-go, its way on our
        map): the first point of ours within both radii and agv_margin of its way. From the
        heading rays, an AGV turning out of its start into a lane pointed its ray at the
        lane of a lower one coming down the crossroad's other arm, the rays crossed beside
        the lower one, the rule read it as in the crossing already, and it drove on into
        the crossroad the higher one was about to enter (crossroad-single-lane seed 0)."""
        mine = self.own_path(ctx)
        s_mine = path_lengths(mine)
        sin_min = math.sin(math.radians(self.p.crossing_min_angle_deg))
        cap = math.inf
        active = set()
        for nb in self.higher(ctx):
            near = self.robot.radius + nb.radius + self.p.agv_margin
            reach = self.p.crossing_lookahead + near
            if math.hypot(nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1]) > 2.0 * reach:
                continue
            way = self.way_of(ctx, nb)
            inside = np.flatnonzero(polyline_distance(mine[:, 0], mine[:, 1], way) < near)
            if inside.size == 0 or inside[0] == 0:
                continue               # its way misses ours, or we are in it already
            k = int(inside[0])
            s_i = float(s_mine[k])
            s_way = path_lengths(way)
            jj = int(np.argmin(np.hypot(way[:, 0] - mine[k, 0], way[:, 1] - mine[k, 1])))
            s_j = float(s_way[jj])
            if s_i > reach or s_j > reach:
                continue
            u, uj = direction_at(mine, k), direction_at(way, jj)
            if abs(float(u[0] * uj[1] - u[1] * uj[0])) < sin_min:
                continue               # following it, or head-on: not a crossing
            t_i = s_i / max(ctx.v, 0.3)
            t_j = s_j / max(nb.v, 0.3)
            if nb.v < self.p.make_way_speed:
                # held up, it may go any moment: at 0.3 m/s an AGV waiting beside a one-lane
                # door for a third one came 5 s off, the lower one drove into the door, and
                # they met in it (door1-3-4)
                t_j = min(t_j, earliest_arrival(s_j, max(nb.v, 0.0), self.robot))
            if t_j - t_i > self.p.crossing_time_gap:
                continue               # we are through long before it arrives
            # the arms leading in, a little before the crossing (the junction itself is its
            # widest spot): on open ground V_d and hide pass them, and nobody waits
            kb = int(np.searchsorted(s_mine, s_i - min(0.6, 0.5 * s_i)))
            jb = int(np.searchsorted(s_way, s_j - min(0.6, 0.5 * s_j)))
            ub, ujb = direction_at(mine, kb), direction_at(way, jb)
            if not (self.no_room_beside(ctx, mine[kb], math.atan2(ub[1], ub[0]), nb)
                    or self.no_room_beside(ctx, way[jb], math.atan2(ujb[1], ujb[0]), nb)):
                continue
            since = self.yield_since.setdefault(nb.id, ctx.t)
            if ctx.t - since > self.p.yield_timeout_s:
                self.cooldown[nb.id] = ctx.t + self.p.priority_cooldown_s
                continue
            active.add(nb.id)
            stop = max(s_i - self.p.pass_margin, 0.0)
            cap = min(cap, math.sqrt(2.0 * self.p.yield_decel * stop))
        for k in list(self.yield_since):
            if k not in active:
                del self.yield_since[k]
        if active:
            return Decision(mode=plan_types.YIELDING, v_cap=cap)
        return Decision()
