"""Critics of the classic DWA (eq 11, 13): heading, dist, vel.

A critic (Nav2 DWB style) has a `name` and a `scale` (its weight); `prepare(ctx, cand)` runs once
per cycle, `score(ctx, cand)` returns a raw per-sample array (larger is better, before the sigma
normalisation) and `illegal(ctx, cand)` returns {constraint name: bool mask} of samples it forbids.
The core multiplies by `weight(ctx)` (the scale, unless the critic weighs itself by where the AGV
is) and sums; a critic never sees the other critics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agv_agent.mapping.bilinear import sample_edge_padded
from agv_agent.planner.types import PlanContext
from agv_agent.robot import RobotParams
from agv_agent.planner.window import admissible

_HALF_DIAG = 0.5 ** 0.5      # half a cell's diagonal, in cells


@dataclass
class Candidates:
    """The cycle's samples and their rollouts, shared by every critic."""

    v: np.ndarray            # (S,)
    w: np.ndarray            # (S,)
    traj: np.ndarray         # (S, K, 3) poses after 1..K periods
    dt: float
    relaxed: bool = False    # recovery mode: constraints may loosen
    aim: np.ndarray | None = None   # point the heading term aims at (default: ctx.goal)
    guide: object | None = None     # the navigation function (path_heading), when there is one
    turn_steps: np.ndarray | None = None   # (S,) periods each sample turns before going straight


class Critic:
    """Base class: no score, no constraint. Subclasses override what they need."""

    name = "critic"

    def __init__(self, scale: float = 0.0):
        self.scale = float(scale)

    def prepare(self, ctx: PlanContext, cand: Candidates) -> None:
        pass

    def weight(self, ctx: PlanContext) -> float:
        """The weight of this cycle's score: the scale."""
        return self.scale

    def score(self, ctx: PlanContext, cand: Candidates) -> np.ndarray | None:
        return None

    def illegal(self, ctx: PlanContext, cand: Candidates) -> dict[str, np.ndarray]:
        return {}

    def brake_preference(self, ctx: PlanContext, cand: Candidates) -> np.ndarray | None:
        """When no sample is legal, which way to turn while braking (larger is better)."""
        return None

    def turn_preference(self, ctx: PlanContext, cand: Candidates) -> np.ndarray | None:
        """When only turning on the spot is legal, which way to face (larger is better)."""
        return None

    def escape(self, ctx: PlanContext, cand: Candidates) -> np.ndarray | None:
        """Where the AGV must first get out of (deep in an obstacle's margin, say): a
        per-sample preference the core picks by instead of the scores; None otherwise."""
        return None


def field_lookup(field, x, y):
    """Bilinear DistanceField.distance_at for arrays of any shape; outside the grid -> 0.

    Interpolating between cell centres keeps clearances smooth along a rollout: with the
    nearest-cell lookup a trajectory's clearance jumps by up to ~0.7 cell, which flips
    samples in and out of legality near obstacles. (A compiled loop: mapping/bilinear.py.)
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    out = np.empty(x.shape)
    h, w = field.dist.shape
    sample_edge_padded(field.edge_padded(), h, w, float(field.origin[0]),
                       float(field.origin[1]), 1.0 / field.resolution,
                       np.ascontiguousarray(x).reshape(-1), np.ascontiguousarray(y).reshape(-1),
                       out.reshape(-1))
    return out


def is_floor_plan(field) -> bool:
    """A floor plan states its error (mapping/prior.py); the AGV's own camera map does not."""
    return getattr(field, "error", None) is not None


def map_cell_error(field) -> float:
    """How much nearer than `field_lookup` says an obstacle surface can be [m]: the field's
    own figure, else half a cell diagonal (a field measured between cell centres, where an
    occupied cell may be full to its edge)."""
    error = getattr(field, "error", None)
    return field.resolution * _HALF_DIAG if error is None else float(error)


def clearance_limit(here, margin, rest):
    """(deep, limit): how far below the margin (negative) a way may take the footprint, for a
    clearance beyond the margin `here` now. Inside the margin already (pushed in, or map
    noise) a way may dip 1 cm deeper (a tangential pass along a pillar first gets a little
    closer), but never below half of what the margin adds to the `rest` margin: the slack is
    granted anew every cycle, so without the floor the AGV sinks in step by step, and the rest
    margin is the bound on the pose belief's error, which no slack may eat (with half of it,
    a belief 3 cm off let AGVs touch a door post and a rack corner). Deeper than the floor
    (pushed in, `deep`): only not deeper than now."""
    margin = np.asarray(margin, dtype=float)
    floor = -0.5 * (margin - rest)
    below = here < floor
    limit = np.where(below, here - 0.002, np.minimum(0.0, np.maximum(here - 0.01, floor)))
    return here < -0.5 * margin, limit


class HeadingCritic(Critic):
    """heading(v, w) = pi - |angle between the end heading and the bearing to the goal|.

    Evaluated at the trajectory end (classic DWA); the bearing is taken to `cand.aim` (a carrot
    on the map's shortest path, see navigation.py) when the planner sets one. A trajectory that
    passes within the goal tolerance scores the maximum pi: evaluating the far end of a
    trajectory that overshoots the goal would reward swinging around it (orbiting).
    """

    name = "heading"

    def __init__(self, scale: float, robot: RobotParams, distance: float = 0.0,
                 tight_clearance: float = 0.0, tight_time: float = 1.0,
                 tight_min: float = 0.5):
        super().__init__(scale)
        # the AGV counts as arrived within half the tolerance (DwaPlanner.at_goal): a sample
        # that passes that close to the goal has done all heading can ask of it
        self.capture = 0.5 * robot.goal_tolerance
        self.distance = distance
        self.radius = robot.radius
        self.tight_clearance = tight_clearance
        self.tight_time = tight_time
        self.tight_min = tight_min

    def distance_for(self, ctx) -> float:
        """How far on the samples are judged this cycle: `distance`, and in tight quarters
        (the map within `tight_clearance` of the footprint) the travel of `tight_time` at the
        speed now, down to `tight_min`. Judged a metre on, the path already pointed round an
        aisle's end: a slow AGV off the centre line turned early into the inner wall's margin
        and crept round the corner (12 s for 1.4 m); at speed it needs the metre to brake."""
        if self.tight_clearance <= 0.0:
            return self.distance
        clear = float(field_lookup(ctx.field, np.array([ctx.pose[0]]),
                                   np.array([ctx.pose[1]]))[0]) - self.radius
        if clear >= self.tight_clearance:
            return self.distance
        return min(self.distance, max(self.tight_min, abs(ctx.v) * self.tight_time))

    def judged_pose(self, cand, ctx) -> tuple[np.ndarray, np.ndarray]:
        """(S, 3) where each sample is judged: `distance_for(ctx)` of travel along its way
        (the rollout, then straight on), so that fast and slow samples are compared at one
        place ahead; the rollout's end without a distance. Also the (S, 3) poses where the
        straight run begins (the same poses without a distance)."""
        if self.distance <= 0.0 or cand.turn_steps is None:
            end = cand.traj[:, -1, :]
            return end, end
        distance = self.distance_for(ctx)
        if ctx.goal_final:
            # judged beyond the goal, a run through it looks back at it and scored as if it
            # faced away: samples that curled past the goal won, and an AGV 5 cm off its line
            # swung round the goal and turned back on the spot. Not for a spot it makes way
            # to: reaching that one exactly only made it wait there
            distance = min(distance, max(ctx.goal_distance - self.capture, self.capture))
        idx = np.arange(len(cand.v))
        speed = np.maximum(np.abs(cand.v) * cand.dt, 1e-9)        # travel per period
        k = np.minimum(np.ceil(distance / speed), cand.turn_steps).astype(int) - 1
        base = cand.traj[idx, k, :]
        pose = base.copy()
        run = np.maximum(distance - speed * (k + 1), 0.0)        # straight on past the turn
        sign = np.where(cand.v < 0.0, -1.0, 1.0)
        pose[:, 0] += sign * run * np.cos(pose[:, 2])
        pose[:, 1] += sign * run * np.sin(pose[:, 2])
        return pose, base

    def score(self, ctx, cand):
        end, base = self.judged_pose(cand, ctx)
        aim = ctx.goal if cand.aim is None else cand.aim
        bearing = np.arctan2(aim[1] - end[:, 1], aim[0] - end[:, 0])
        if cand.guide is not None:
            along = cand.guide.path_heading(end[:, 0], end[:, 1])
            # where the straight run to the judged place goes through an obstacle, the path's
            # direction there says nothing of this sample: the bearing to the carrot from
            # where the run begins does. Beside a rack corner an AGV faced along the aisle
            # past the corner, a way it could not drive, and stood 32 s (aisle-1 seed 1)
            f = np.linspace(0.0, 1.0, 5)[None, :]
            sx = base[:, 0:1] + f * (end[:, 0:1] - base[:, 0:1])
            sy = base[:, 1:2] + f * (end[:, 1:2] - base[:, 1:2])
            through = (field_lookup(ctx.field, sx, sy) < self.radius).any(axis=1)
            from_base = np.arctan2(aim[1] - base[:, 1], aim[0] - base[:, 0])
            bearing = np.where(through, from_base, np.where(np.isnan(along), bearing, along))
        gx, gy = float(ctx.goal[0]), float(ctx.goal[1])
        err = np.abs((bearing - end[:, 2] + np.pi) % (2.0 * np.pi) - np.pi)
        h = np.pi - err
        d2 = (cand.traj[:, :, 0] - gx) ** 2 + (cand.traj[:, :, 1] - gy) ** 2
        h[d2.min(axis=1) <= self.capture ** 2] = np.pi
        return h


class ObstacleCritic(Critic):
    """dist(v, w) and the obstacle constraints.

    dist (eq 13): the free path length along the sample's way (Fox et al.'s "distance to the
    closest obstacle on the trajectory") before the footprint + margin touches an obstacle, and
    the constant D when nothing lies on it within D metres. The way is the timed rollout
    followed by a straight line along its end heading, traced to D metres whatever the speed:
    slow samples near an obstacle still tell "towards it" from "past it", and a turn in place is
    judged by the way out along its final heading, so a stopped AGV facing an obstacle turns
    away from it instead of waiting (classic DWA's local minimum). `dist_mode = "clearance"` uses
    instead the smallest clearance of the timed rollout, capped at D.

    Constraints: `collision` (the timed rollout touches an obstacle within the horizon) and
    `admissible` (eq 11: braking within dist). While recovering only the first
    `recovery_steps` poses are checked for collision, so a boxed-in AGV can creep out.
    """

    name = "dist"

    def __init__(self, scale: float, robot: RobotParams, cap: float, margin: float,
                 recovery_steps: int, mode: str = "arc", arc_step: float = 0.1,
                 extra_discs=None, brake_share: float = 1.0, reaction_s: float = 0.0,
                 margin_min: float | None = None, margin_min_own_map: float | None = None):
        super().__init__(scale)
        self.margin_min = margin if margin_min is None else min(margin_min, margin)
        self.margin_min_own_map = self.margin_min if margin_min_own_map is None else \
            min(margin_min_own_map, margin)
        self.rest_margin = self.margin_min
        self.brake_share = brake_share
        self.reaction_s = reaction_s
        # extra_discs(ctx) -> (N, 3) [x, y, radius]: more obstacles on the arcs (the improved
        # planner passes the AGVs its camera would see within r_s); None for the classic DWA
        self.extra_discs = extra_discs
        self.robot = robot
        self.cap = cap
        self.margin = margin
        self.recovery_steps = recovery_steps
        self.mode = mode
        n = max(1, int(np.ceil(cap / arc_step)))
        self.arc_s = np.linspace(cap / n, cap, n)          # path lengths along the arc

    def margins(self, v: np.ndarray) -> np.ndarray:
        """The safety margin each sample keeps [m]: `margin` at full speed, down to
        `margin_min` at rest. A margin is for what the AGV cannot hold exactly while it drives
        (tracking, odometry); crawling it holds its line, and a one-lane aisle with 10 cm to
        spare a side has no room for 5 cm of margin and 3.5 cm of map doubt together."""
        share = np.clip(np.abs(v) / self.robot.v_max, 0.0, 1.0)
        return self.rest_margin + (self.margin - self.rest_margin) * share

    def rest_margin_for(self, field) -> float:
        """The margin at rest on this map: an exact floor plan is absolute and the pose
        belief is not; the AGV's own map was built from that same belief, so most of its
        error is shared with the map's (a floor plan states its error)."""
        return self.margin_min if is_floor_plan(field) else self.margin_min_own_map

    def way_clear(self, ctx, x, y) -> bool:
        """Could a slow sample drive through the points (x, y), as far as the map goes? The
        rule of `prepare` at the rest margin: turning on the spot to face a way the samples
        may not take left an AGV beside a rack corner creeping at 1 cm/s and turning back."""
        margin = self.rest_margin_for(ctx.field)
        inflate = self.robot.radius + margin + map_cell_error(ctx.field)
        here = float(field_lookup(ctx.field, np.array([ctx.pose[0]]),
                                  np.array([ctx.pose[1]]))[0]) - inflate
        _, limit = clearance_limit(here, margin, margin)
        return bool(np.all(field_lookup(ctx.field, x, y) - inflate >= limit))

    def prepare(self, ctx, cand):
        self.rest_margin = self.rest_margin_for(ctx.field)
        margin = self.margins(cand.v)                                   # (S,)
        inflate = self.robot.radius + margin
        # The field measures to the nearest occupied cell *centre*; the obstacle may fill that
        # cell's square, so its surface can be up to half a cell diagonal nearer (res/sqrt 2,
        # 3.5 cm at 5 cm cells). At a box corner the raw field overestimated the clearance by
        # 3.4 cm, most of the 5 cm margin, and an AGV planning along the margin touched it.
        # Map obstacles are kept at the margin beyond that bound; sensed AGV discs are exact.
        map_inflate = inflate + map_cell_error(ctx.field)
        x0, y0, th0 = (float(a) for a in ctx.pose)
        here = float(field_lookup(ctx.field, np.array([x0]), np.array([y0]))[0]) - map_inflate
        self.here = here                                                # (S,) each its margin
        self.deep, self.limit = clearance_limit(here, margin, self.rest_margin)
        self.per_step = (field_lookup(ctx.field, cand.traj[:, :, 0], cand.traj[:, :, 1])
                         - map_inflate[:, None])
        self.clear = self.per_step.min(axis=1)
        self.gap_now, self.gap_steps = self.here, self.per_step
        self.dip = np.zeros(cand.v.shape)
        if self.mode == "clearance":
            self.dist = np.clip(self.clear, 0.0, self.cap)
            return
        # the way the sample leads: its timed rollout, then straight on along the end heading
        end = cand.traj[:, -1, :]
        run = np.abs(cand.v) * cand.dt * cand.traj.shape[1]             # rollout length (S,)
        sign = np.where(cand.v < 0.0, -1.0, 1.0)[:, None]
        ext = self.arc_s[None, :]
        ex = end[:, 0:1] + sign * ext * np.cos(end[:, 2:3])
        ey = end[:, 1:2] + sign * ext * np.sin(end[:, 2:3])
        s_traj = np.abs(cand.v)[:, None] * cand.dt * np.arange(1, cand.traj.shape[1] + 1)
        s_all = np.concatenate([s_traj, run[:, None] + ext], axis=1)
        c = np.concatenate([self.per_step,
                            field_lookup(ctx.field, ex, ey) - map_inflate[:, None]], axis=1)
        limit = self.limit
        discs = None if self.extra_discs is None else self.extra_discs(ctx)
        px = np.concatenate([cand.traj[:, :, 0], ex], axis=1)
        py = np.concatenate([cand.traj[:, :, 1], ey], axis=1)
        gaps, self.gap_now = c, self.here                  # the way's clearance: map and AGVs
        if discs is not None and len(discs):
            now = np.min(np.hypot(discs[:, 0] - x0, discs[:, 1] - y0)[None, :]
                         - (discs[None, :, 2] + inflate[:, None]), axis=1)
            limit = np.minimum(limit, np.maximum(now - 0.002, -margin))
            to_discs = np.min(np.hypot(px[..., None] - discs[:, 0], py[..., None] - discs[:, 1])
                              - discs[:, 2], axis=2) - inflate[:, None]
            gaps = np.minimum(c, to_discs)
            self.gap_now = np.minimum(self.here, now)
        self.gap_steps = gaps[:, :cand.traj.shape[1]]
        # the deepest the way's first metre dips below where we are (0: it never comes closer)
        self.dip = np.minimum(np.where(s_all <= 1.0, gaps, np.inf).min(axis=1)
                              - self.gap_now, 0.0)
        hit = c < limit[:, None]
        if discs is not None and len(discs):
            for dx, dy, dr in discs:
                reach = (dr + inflate + limit)[:, None]
                hit |= (px - dx) ** 2 + (py - dy) ** 2 < reach * reach
        hit &= s_all <= self.cap
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        s_hit = np.take_along_axis(s_all, np.maximum(first, 0)[:, None], axis=1)[:, 0]
        self.dist = np.where(first >= 0, np.minimum(s_hit, self.cap), self.cap)

    def score(self, ctx, cand):
        return self.dist

    @staticmethod
    def second(cand) -> int:
        """Rollout steps in one second (at least one, at most the horizon)."""
        return max(1, min(cand.traj.shape[1], int(round(1.0 / cand.dt))))

    def brake_preference(self, ctx, cand):
        """The free way; of equally free ones, the way that gains clearance within a second
        and never comes closer to the map or a sensed AGV in its first metre (ties otherwise
        went to the first sample: the sharpest turn, or the way that only just missed)."""
        k = self.second(cand)
        gain = np.clip(self.gap_steps[:, k - 1] - self.gap_now, -0.5, 0.5)
        return self.dist + 0.1 * gain + 0.1 * np.maximum(self.dip, -0.5)

    def turn_preference(self, ctx, cand):
        """Turning on the spot: the free way, where a way that dips 2 cm towards something
        counts as 0.4 m less free (facing the way that only just missed a stopped AGV, no
        forward sample was legal from there, and the AGV held that heading)."""
        return self.dist + 20.0 * np.maximum(self.dip, -0.1)

    def escape(self, ctx, cand):
        """Pushed in below the margin's floor: the samples that gain the most clearance
        within a second. Scored as usual, heading kept an AGV facing the pillar it was
        pressed against, and it took 13 s to crawl out (paper-random, camera map)."""
        if not np.any(self.deep[np.abs(cand.v) < 1e-9]) and not self.deep.all():
            return None
        k = self.second(cand)
        return self.per_step[:, k - 1] - self.here

    def illegal(self, ctx, cand):
        if cand.relaxed:
            hit = self.per_step[:, :self.recovery_steps].min(axis=1) < self.limit
            return {"collision": hit}
        # eq 11 alone: a sample may head for an obstacle it can still brake short of (the
        # whole rollout clear of obstacles, as well, kept fast samples out of every bend and
        # lane). The command acts for a period and the next plan's way bends a little
        # differently: the bound keeps a reaction time and a share of the braking in hand.
        out = {"admissible": ~admissible(cand.v, cand.w, self.dist, self.robot,
                                         self.brake_share, self.reaction_s)}
        if self.deep.any():
            # pushed in below the floor: nothing that comes closer in the period it acts for,
            # nor more than 2 mm within a second. Eq 11 alone let a crawling AGV (1 cm/s, its
            # braking distance nil) follow the 2 mm slack a cycle into a rack.
            k = self.second(cand)
            out["sinking"] = self.deep & ((self.per_step[:, 0] < self.here - 1e-4) | (
                self.per_step[:, :k].min(axis=1) < self.limit))
        return out


class VelocityCritic(Critic):
    """vel(v, w): forward speed of the sample."""

    name = "vel"

    def score(self, ctx, cand):
        return cand.v.copy()
