"""The improved DWA's multi-AGV terms (Section 4): hide (eq 17) and the V_d reachable region.

Zones by the centre distance d_s to a neighbour (r_c: comm range, r_s: sense range):
  d_s > r_c        -> the neighbour is ignored; with nobody in r_c, hide = H (constant).
  r_s < d_s <= r_c -> hide (eq 17) counts it, per sample.
  d_s <= r_s       -> hide still counts it (soft), AND its reachable region for the next interval
                      (from its communicated V_d, inflated by both radii) is a hard constraint.

On open floor (the map at least `open_room` from the AGV's centre) the `gap` critic scores
how widely each sample passes the higher AGVs, and on a floor plan's open floor hide weighs
more (`hide_open_weight`); in tight quarters the priority rules settle who goes first, and
both keep out of their way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agv_agent.planner.critics import (Candidates, Critic, VelocityCritic, field_lookup,
                                       is_floor_plan)
from agv_agent.planner.priority import (PASSIVE, ahead_of, coming_at, half_width,
                                       lane_half_widths, segment_points)
from agv_agent.planner.types import STANDING_SPEED, NeighbourState, PlanContext
from agv_agent.robot import RobotParams


def hide_value(pose, v, w, t, others, heading=None):
    """Eq 17 per sample: sum over neighbours of the distance from the point the AGV reaches
    after time t on a straight line (length v t along the sample's heading) to each neighbour
    position. The heading is the sample's `heading` (S,) when given, else its chord heading
    theta + w t / 2. With w = 0 and the current v this is the paper's literal
    sqrt(d^2 + (v t)^2 - 2 d v t cos|theta - theta_s|) (law of cosines).

    pose (3,), v (S,) or scalar, w (S,), others (N, 2) positions. Returns (S,).
    """
    th = pose[2] + 0.5 * np.asarray(w) * t if heading is None else np.asarray(heading)
    px = pose[0] + np.asarray(v) * t * np.cos(th)
    py = pose[1] + np.asarray(v) * t * np.sin(th)
    total = np.zeros(np.shape(px))
    for ox, oy in np.asarray(others, dtype=float).reshape(-1, 2):
        total += np.hypot(px - ox, py - oy)
    return total


@dataclass(frozen=True)
class ReachRegion:
    """Where a neighbour can be after time tau: a circular sector with apex at its position.

    The sector spans headings theta + [min(0, w_lo) tau, max(0, w_hi) tau] and radius
    v_hi tau: any control history that stays inside V_d (eq 10) for tau seconds ends inside it
    (the displacement direction is an average of headings, each within that span). It is the
    tight core of the paper's triangle (the triangle circumscribing this sector also contains
    it). `disc` drops the heading information (stale or reversing neighbours).
    """

    x: float
    y: float
    theta: float
    v_reach: float          # speed bound [m/s]
    w_lo: float
    w_hi: float
    disc: bool = False
    brake: float = 0.0      # > 0: the region of the neighbour braking at this rate [m/s^2]

    @classmethod
    def braking(cls, nb: NeighbourState, brake: float):
        """Where a neighbour can be while it brakes from its speed now, turning within its
        V_d: what a higher-priority AGV keeps clear of (the lower one keeps clear of it)."""
        _, _, w_lo, w_hi = nb.vd
        return cls(nb.pose[0], nb.pose[1], nb.pose[2], abs(nb.v), min(w_lo, nb.w),
                   max(w_hi, nb.w), disc=nb.v < 0.0, brake=brake)

    @classmethod
    def from_neighbour(cls, nb: NeighbourState, stale_after_s: float, v_max: float):
        v_lo, v_hi, w_lo, w_hi = nb.vd
        stale = nb.age_s > stale_after_s
        v_reach = max(abs(v_lo), abs(v_hi), abs(nb.v))
        if stale:
            v_reach = max(v_reach, v_max)   # it may have sped up since: assume the worst
        return cls(nb.pose[0], nb.pose[1], nb.pose[2], v_reach, min(w_lo, nb.w),
                   max(w_hi, nb.w), disc=stale or v_lo < 0.0)

    def shape_at(self, tau):
        """(centre angle, half span, radius) at times tau (K,) after the information."""
        tau = np.asarray(tau, dtype=float)
        a_lo = self.theta + min(0.0, self.w_lo) * tau
        a_hi = self.theta + max(0.0, self.w_hi) * tau
        half = 0.5 * (a_hi - a_lo)
        if self.disc:
            half = np.full_like(tau, np.pi)
        radius = self.v_reach * tau
        if self.brake > 0.0:
            stop = self.v_reach / self.brake
            radius = np.where(tau < stop, radius - 0.5 * self.brake * tau * tau,
                              0.5 * self.v_reach * stop)
        return 0.5 * (a_lo + a_hi), np.minimum(half, np.pi), radius

    def triangle_at(self, tau: float) -> np.ndarray:
        """The paper's triangle at time tau: apex plus two vertices on the sector's edges pushed
        out so the triangle contains the sector (valid while the span is below 120 deg)."""
        c, h, r = (float(a[0]) for a in self.shape_at([tau]))
        far = r / max(math.cos(h), 0.5)
        return np.array([[self.x, self.y],
                         [self.x + far * math.cos(c - h), self.y + far * math.sin(c - h)],
                         [self.x + far * math.cos(c + h), self.y + far * math.sin(c + h)]])

    def distance(self, px, py, tau):
        """Distance from points (S, K) to the region at the matching times tau (K,); negative
        inside the sector's radius (by how much the point is inside)."""
        c, h, r = self.shape_at(tau)
        rx, ry = px - self.x, py - self.y
        dist_apex = np.hypot(rx, ry)
        phi = np.abs((np.arctan2(ry, rx) - c + np.pi) % (2.0 * np.pi) - np.pi)
        inside = (phi <= h) | (h >= np.pi)
        # signed inside the radius: how deep a point is still ranks samples when the region
        # (say, of a stale neighbour, growing at v_max) swallows all of them; clamped at 0,
        # every sample tied and the least-bad rule let an AGV in a blackout drive straight at
        # the neighbour's last known position (random-5-7 + dropout)
        d_in = dist_apex - r
        d_out = None
        for side in (-1.0, 1.0):
            ex, ey = np.cos(c + side * h), np.sin(c + side * h)
            t = np.clip(rx * ex + ry * ey, 0.0, r)
            d = np.hypot(rx - t * ex, ry - t * ey)
            d_out = d if d_out is None else np.minimum(d_out, d)
        return np.where(inside, d_in, d_out)


def moving_away(centre: np.ndarray, d_s: float, tol: float) -> np.ndarray:
    """Samples, from their rollout poses' distances (S, K) to where a neighbour stands, that
    end at least a centimetre farther from it than the AGV is now (d_s) and on the way never
    come closer than `tol` (a curve that turns away first comes a hair closer)."""
    return (centre.min(axis=1) >= d_s - tol) & (centre[:, -1] > d_s + 0.01)


def neighbour_distance(ctx: PlanContext, nb: NeighbourState) -> float:
    return math.hypot(nb.pose[0] - ctx.pose[0], nb.pose[1] - ctx.pose[1])


def gives_way_to(ctx: PlanContext, nb: NeighbourState) -> bool:
    """Does this AGV give way to the neighbour: one under way that goes first?"""
    return nb.mode not in PASSIVE and ahead_of(nb.precedence, ctx.precedence)


def room_at(ctx: PlanContext, points) -> np.ndarray:
    """The map's clearance from points (N, 2) (an AGV's centre: how open the floor is there)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return field_lookup(ctx.field, pts[:, 0], pts[:, 1])


def judges_open_floor(ctx: PlanContext, camera_map: bool) -> bool:
    """Whether the gap critic reads open floor off this map: a floor plan, and the AGV's own
    camera map with `camera_map`. Much of what looks open on a camera map is floor the camera
    has not seen, yet on most camera-map suites the gap critic made the fleets faster there
    too, and asking for floor the camera had observed undid most of that where racks hide
    the floor."""
    return camera_map or is_floor_plan(ctx.field)


class HideCritic(Critic):
    """hide(v, w), eq 17, evaluated per sample; H when no AGV is within r_c. It weighs
    `open_scale` on open floor of a floor plan (the map at least `room` from the AGV's
    centre), its scale elsewhere: keeping away from neighbours lets AGVs pass each other
    where there is room, and in front of a one-lane aisle or door it pushed them into the
    corners the rules wait at. On the AGV's own camera map it keeps its scale: the heavier
    hide there sent a lower AGV dodging into floor the camera had not seen, a row of pillars,
    and it crept out of their margin for 9 s (paper-corridor seed 1, efficiency 1.44
    without, 2.31 with)."""

    name = "hide"

    def __init__(self, scale: float, t: float, constant: float, predict: bool,
                 min_speed: float = 0.3, open_scale: float | None = None,
                 room: float = math.inf):
        super().__init__(scale)
        self.min_speed = min_speed     # at rest the line still points somewhere [m/s]
        self.t = t
        self.constant = constant
        self.predict = predict
        self.open_scale = self.scale if open_scale is None else float(open_scale)
        self.room = room

    def weight(self, ctx):
        if self.open_scale == self.scale or not is_floor_plan(ctx.field) \
                or room_at(ctx, ctx.pose[:2])[0] < self.room:
            return self.scale
        return self.open_scale

    def score(self, ctx, cand):
        pts = []
        for nb in ctx.neighbours:
            if neighbour_distance(ctx, nb) > ctx.comm_range:
                continue
            x, y, th = nb.pose
            if self.predict:   # where it will be when we are at the end of our straight line
                tt = self.t + nb.age_s
                x += nb.v * tt * math.cos(th + 0.5 * nb.w * tt)
                y += nb.v * tt * math.sin(th + 0.5 * nb.w * tt)
            pts.append((x, y))
        if not pts:
            return np.full(cand.v.shape, self.constant)
        # The line's length is the current speed's, as in the paper (v_c): judged with each
        # sample's own speed, hide paid every AGV to slow down whenever another came towards
        # it. Each sample's heading (after its turn) is what tells samples apart.
        heading = None
        if cand.turn_steps is not None:
            heading = cand.traj[np.arange(len(cand.v)), cand.turn_steps - 1, 2]
        length_v = max(abs(ctx.v), self.min_speed)
        return hide_value(ctx.pose, length_v, cand.w, self.t, pts, heading)


class OpenFloorVelocity(VelocityCritic):
    """vel(v, w), weighing `open_scale` on a floor plan's open floor (the map at least `room`
    from the AGV's centre) while other AGVs are in radio range and no one-lane section (half
    its width below two radii and `pass_margin`) lies on the AGV's path within `lane_ahead`.
    Among others on open floor, the paper's vel weight let hide and gap trade too much speed
    for distance: lower AGVs crawled round higher ones they had room to pass at speed. Before
    a one-lane door or aisle the rules make one AGV wait, and an approach at speed only
    brought both there sooner and pressed them closer."""

    def __init__(self, scale: float, open_scale: float | None, room: float, lane_ahead: float,
                 radius: float, pass_margin: float):
        super().__init__(scale)
        self.open_scale = self.scale if open_scale is None else float(open_scale)
        self.room = room
        self.lane_ahead = lane_ahead
        self.radius = radius
        self.pass_margin = pass_margin
        self.open = False

    def prepare(self, ctx, cand):
        self.open = self.open_scale != self.scale and self._open_floor(ctx, cand.guide)

    def _open_floor(self, ctx, guide) -> bool:
        if not is_floor_plan(ctx.field) or room_at(ctx, ctx.pose[:2])[0] < self.room:
            return False
        near = [nb for nb in ctx.neighbours if neighbour_distance(ctx, nb) <= ctx.comm_range]
        if not near or guide is None:
            return False
        path = guide.path(ctx.pose, self.lane_ahead)
        if path is None or len(path) < 2:
            return False
        widest = max(nb.radius for nb in near)
        return bool(lane_half_widths(ctx.field, path).min()
                    >= self.radius + widest + self.pass_margin)

    def weight(self, ctx):
        return self.open_scale if self.open else self.scale


class PassingGapCritic(Critic):
    """gap(v, w): the least gap between footprints by which a sample passes the higher AGVs
    near it, capped at `cap`, both driving on as they do now for `horizon_s`: the sample along
    its rollout and then straight on at its speed, the neighbour straight on at its (v,
    heading), as a velocity obstacle assumes. The hard region looks one interval ahead only;
    two AGVs closing at 1.6 m/s met it 1.5 m apart and the lower one had to stop, where a
    sample that passes beside or behind wins early. Without the straight run past the rollout,
    slowing down scored better just because the meeting fell beyond the horizon. Behind a
    moving neighbour (where it has been) a sample passes as widely as it likes: judged by the
    distance alone, running alongside a crossing AGV kept the widest gap, and lower AGVs were
    swept along with a crossing flow, one 6 m off its way (crossings cross-8-3).

    Open floor only, ours and the neighbour's (the map at least `room` from both centres, on
    a map that `judges_open_floor`): in tight quarters the priority rules settle who goes
    first."""

    name = "gap"

    def __init__(self, scale: float, radius: float, cap: float = 1.0, horizon_s: float = 4.0,
                 room: float = 0.0, camera_map: bool = False):
        super().__init__(scale)
        self.camera_map = camera_map
        self.radius = radius
        self.cap = cap
        self.horizon_s = horizon_s
        self.room = room

    def score(self, ctx, cand):
        if not judges_open_floor(ctx, self.camera_map):
            return None
        near = [nb for nb in ctx.neighbours
                if gives_way_to(ctx, nb) and neighbour_distance(ctx, nb) <= ctx.comm_range]
        if not near:
            return None
        room = room_at(ctx, [ctx.pose[:2]] + [nb.pose[:2] for nb in near])
        if room[0] < self.room:
            return None
        near = [nb for nb, r in zip(near, room[1:], strict=True) if r >= self.room]
        if not near:
            return None
        k = cand.traj.shape[1]
        extra = max(0, int(round(self.horizon_s / cand.dt)) - k)
        t = cand.dt * np.arange(1, k + extra + 1)
        end = cand.traj[:, -1, :]
        run = cand.v[:, None] * cand.dt * np.arange(1, extra + 1)[None, :]
        px = np.concatenate([cand.traj[:, :, 0], end[:, :1] + run * np.cos(end[:, 2:3])], axis=1)
        py = np.concatenate([cand.traj[:, :, 1], end[:, 1:2] + run * np.sin(end[:, 2:3])], axis=1)
        best = np.full(cand.v.shape, self.cap)
        for nb in near:
            x, y, th = nb.pose
            tt = t + nb.age_s
            dx = px - (x + nb.v * tt * math.cos(th))
            dy = py - (y + nb.v * tt * math.sin(th))
            d = np.hypot(dx, dy) - (self.radius + nb.radius)
            if nb.v > STANDING_SPEED:
                # behind a moving AGV is where it has been: passing there costs it nothing
                d = np.where(dx * math.cos(th) + dy * math.sin(th) < 0.0, self.cap, d)
            gap = d.min(axis=1)
            best = np.minimum(best, gap)
        return np.clip(best, 0.0, self.cap)


class ReachRegionCritic(Critic):
    """Hard constraint `agv_reach`: discard samples whose rollout enters a close neighbour's
    reachable region (inflated by both radii + margin) during the next interval.

    Each own pose at time tau_k is compared with the region at tau_k + age (the information is
    already `age` old), so the region grows with staleness and an AGV may still pass behind.
    When no sample keeps clear of a neighbour (already too close, e.g. both pushed together),
    only the samples with the least penetration (the best worst-case separation, within 5 mm)
    stay legal, so the constraint steers apart instead of freezing the AGV.
    While recovering the region shrinks to where the neighbour goes at its current (v, w).
    """

    name = "agv_reach"

    def __init__(self, robot: RobotParams, reach_time: float, margin: float,
                 stale_after_s: float, yield_margin: float = 0.0,
                 stale_forget_s: float = 3.0, prioritised: bool = True,
                 brake_share: float = 0.75, least_bad_tol: float = 0.005,
                 approach_tol: float = 0.001, rest_speed: float = 0.02,
                 away_tol: float = 0.01, standing_speed: float = STANDING_SPEED,
                 escape_speed: float = 0.25):
        super().__init__(0.0)
        self.escape_speed = escape_speed
        self.away_tol = away_tol
        self.standing_speed = standing_speed
        self.prioritised = prioritised
        self.brake_share = brake_share
        self.robot = robot
        self.reach_time = reach_time
        self.margin = margin
        self.yield_margin = yield_margin
        self.stale_after_s = stale_after_s
        self.stale_forget_s = stale_forget_s
        self.least_bad_tol = least_bad_tol
        self.approach_tol = approach_tol
        self.rest_speed = rest_speed
        self.mask = None
        self.away = None        # (S,) turn preference away from AGVs we stand too close to

    def prepare(self, ctx, cand: Candidates):
        k = max(1, min(cand.traj.shape[1], int(round(self.reach_time / cand.dt))))
        px, py = cand.traj[:, :k, 0], cand.traj[:, :k, 1]
        tau = cand.dt * np.arange(1, k + 1)
        bad = np.zeros(cand.v.shape, dtype=bool)
        self.away = None
        for nb in ctx.neighbours:
            region = ReachRegion.from_neighbour(nb, self.stale_after_s, self.robot.v_max)
            d_s = neighbour_distance(ctx, nb)
            # The region grows with the age of the information, up to stale_forget_s: beyond
            # it the disc (>= v_max * 3 s across) says nothing any more about where the
            # neighbour is, and held at its last position it would be a phantom wall (an AGV
            # that left radio range stays there for ever); the camera map sees a real one
            age = nb.age_s
            if age > self.stale_forget_s or d_s > ctx.sense_range + region.v_reach * age:
                continue
            need = self.robot.radius + nb.radius + self.margin
            if gives_way_to(ctx, nb):
                need += self.yield_margin     # give way: keep farther from those who go first
            elif self.prioritised and age <= self.stale_after_s:
                # it gives way to us and keeps out of our reachable region (this constraint,
                # on its side): we need keep clear only of where it is while it brakes. Both
                # keeping clear of all the other can do froze clusters in the open.
                region = ReachRegion.braking(nb, self.robot.brake_v * self.brake_share)
            if cand.relaxed:
                # recovering: the neighbour as it moves now (no acceleration), both footprints
                # plus the margin; it is the sampled region that relaxes, never the margin
                region = ReachRegion(region.x, region.y, region.theta, abs(nb.v),
                                     min(0.0, nb.w), max(0.0, nb.w), disc=nb.v < 0.0)
                need = self.robot.radius + nb.radius + self.margin
            # cheap reject: points farther than the largest region radius + need are safe
            reach = region.v_reach * (tau[-1] + age) + need
            near = (np.abs(px - region.x) < reach) & (np.abs(py - region.y) < reach)
            rows = near.any(axis=1)
            if not rows.any():
                continue
            depth = np.full(cand.v.shape, -np.inf)
            depth[rows] = (need - region.distance(px[rows], py[rows], tau + age)).max(axis=1)
            worst_case_best = float(depth.min())
            if worst_case_best > 0.0:
                # nobody stays clear (we are already too close): brake as hard as eq 10
                # allows, and of the braking samples keep the least bad, those that
                # maximise the worst-case separation, rather than none. Braking is what the
                # other AGV counts on when it goes first (ReachRegion.braking); a cornered
                # AGV that sped up along its least-bad way ran into one (cross-4, seed 1)
                braking = cand.v <= float(cand.v.min()) + 1e-9
                floor_best = float(depth[braking].min())
                allowed = braking & (depth <= floor_best + self.least_bad_tol)
                if abs(nb.v) < self.escape_speed:
                    # it is held up itself, often by us inside its way: braking alone kept us
                    # turning on the spot while it crept round us at 4 cm, both for 10 s
                    # (swap-7-4); driving out of its region ends that
                    allowed |= self.escaping(region, need, px, py, tau + age, ctx.pose, cand)
                radii = self.robot.radius + nb.radius
                gap = d_s - radii
                # we can stop now, and it stands (or creeps: one that drives apart from us
                # at 1-3 cm/s left the other at rest with nothing but turns, swap-7-3)
                at_rest = float(cand.v.min()) < self.rest_speed and \
                    abs(nb.v) < self.standing_speed
                # every rollout pose's distance to where nb stands, for the two rules below
                centre = np.hypot(cand.traj[:, :, 0] - nb.pose[0],
                                  cand.traj[:, :, 1] - nb.pose[1]) \
                    if at_rest or gap < self.margin else None
                if at_rest:
                    # both stand: braking is standing still, and least-bad alone held both
                    # for good (warehouse-16 seed 2: two AGVs 2 cm apart turned on the spot
                    # for 100 s). Driving straight away from where the other stands never
                    # closes on it, and ends the stand-off. A curve that turns away first
                    # comes a little closer (facing across the other, only the slowest
                    # samples kept within a millimetre); the floor below still holds.
                    allowed |= moving_away(centre, d_s, self.away_tol)
                    if gap < self.margin:
                        # facing it, no sample drives away: turn towards where driving
                        # leads away (if nothing else moves, see below). No one turn of a
                        # cycle reaches a free way, so the free way could not tell the
                        # turns apart, the scores held the heading, and two AGVs stood
                        # nose to nose 20 s (warehouse-16 seed 4)
                        out = math.atan2(ctx.pose[1] - nb.pose[1], ctx.pose[0] - nb.pose[0])
                        turn = np.cos(cand.traj[:, -1, 2] - out)
                        self.away = turn if self.away is None else self.away + turn
                bad |= ~allowed
                # ... and closer than the bare margin, never towards where it is now: the
                # tolerance above is granted anew each cycle relative to the best sample, so
                # a blocked AGV crept sideways into a stopped one by ~3 mm/s until they
                # touched (random-6-36). Turning in place never approaches.
                # Down to half the margin a sample may still come closer (as the obstacle
                # critic allows): without that slack an AGV stopped just inside the margin of
                # a dead one could only turn in place, and the heading term kept it facing
                # through it for ever.
                floor = 0.5 * self.margin
                if gap < self.margin:
                    sep = centre.min(axis=1) - radii
                    bad |= sep < (floor if gap >= floor else gap - self.approach_tol)
            else:
                bad |= depth > 0.0
        self.mask = bad
        if self.away is not None and np.any(~bad & (np.abs(cand.v) >= self.rest_speed)):
            self.away = None                  # a sample drives: the scores choose

    def escaping(self, region, need, px, py, tau, pose, cand) -> np.ndarray:
        """Samples that drive out of a neighbour's region (inflated by `need`): at every
        time tau no deeper in the region as it is then than standing here would be, and at
        the end of the interval a centimetre less deep. Compared time by time, not by the
        deepest point: already inside, that point is where the AGV stands now, the same for
        every sample, and a deepest-point rule admits driving on beside the neighbour."""
        per = need - region.distance(px, py, tau)                       # (S, K)
        now = need - region.distance(np.array([[pose[0]]]), np.array([[pose[1]]]), tau)[0]
        return (np.abs(cand.v) >= self.rest_speed) & np.all(per <= now[None, :] + 1e-4, axis=1) \
            & (per[:, -1] < now[-1] - 0.01)

    def escape(self, ctx, cand):
        """Inside the margin of an AGV at rest with nothing that drives away from it: the
        turns that face away from it, whatever the scores say."""
        return self.away

    def illegal(self, ctx, cand):
        return {self.name: self.mask}


class PassingSideCritic(Critic):
    """side(v, w): the side on which to pass an oncoming AGV. Two AGVs coming at each other
    each move sideways away from the other, and where neither is clearly off the other's line
    (within `tie`) each keeps to its right: both see the same offset, so they agree on the
    side without a word, as drivers do. hide and gap are symmetric about the line between
    them: on a two-lane corridor's centre line two AGVs chose the same side and met nose to
    nose, and a third one beside them left no room to step aside (crossings corridor-4-505,
    efficiency 1.91; 1.17 with this critic).

    Only where there is room to pass: the free cross-section on the line between the two, at
    the neighbour and along our path up to it is at least both radii + `room` to a side.
    Pushed to one side of a door wide enough for two, an AGV stood at its post. The nearest
    oncoming AGV counts. Score: how far the sample's rollout ends to that side (S,), from 0;
    None when no AGV is oncoming with room to pass."""

    name = "side"

    def __init__(self, scale: float, radius: float, range_m: float, angle_deg: float,
                 room: float, tie: float = 0.1):
        super().__init__(scale)
        self.radius = radius
        self.range = range_m
        self.angle_deg = angle_deg
        self.room = room
        self.tie = tie

    def side(self, ctx, guide) -> float | None:
        """+1: pass keeping right, -1: keeping left, None: nobody to pass."""
        x, y, th = (float(a) for a in ctx.pose)
        c, s = math.cos(th), math.sin(th)
        want, nearest = None, math.inf
        for nb in ctx.neighbours:
            dx, dy = nb.pose[0] - x, nb.pose[1] - y
            d = math.hypot(dx, dy)
            if nb.mode in PASSIVE or not 1e-6 < d <= min(self.range, nearest) or \
                    not coming_at(ctx.pose, nb.pose, self.angle_deg):
                continue
            need = self.radius + nb.radius + self.room
            line, normal = segment_points((x, y), nb.pose[:2])
            thj = nb.pose[2]
            if half_width(ctx.field, line, normal).min() < need or half_width(
                    ctx.field, np.array([nb.pose[:2]]), (-math.sin(thj), math.cos(thj)))[0] < need:
                continue
            # the path query last: it is the dearest of the three cross-sections
            way = None if guide is None else guide.path(ctx.pose, d)
            if way is not None and len(way) > 1 and lane_half_widths(ctx.field, way).min() < need:
                continue
            nearest = d
            right = dx * s - dy * c          # > 0: it is to our right
            want = 1.0 if right < self.tie else -1.0
        return want

    def score(self, ctx, cand):
        want = self.side(ctx, cand.guide)
        if want is None:
            return None
        x, y, th = (float(a) for a in ctx.pose)
        end = cand.traj[:, -1, :2]
        lateral = ((end[:, 0] - x) * math.sin(th) - (end[:, 1] - y) * math.cos(th)) * want
        return lateral - float(lateral.min())
