"""ORCA (van den Berg et al., RVO2) as a planner of this fleet: the reference other
multi-robot local planners are compared with, run in each agent process like the DWAs.

Each cycle the planner builds an RVO2 problem (the `pyrvo` binding; the linear program is
RVO2's own) from what this AGV knows and asks it for one velocity:
- itself at its pose, with its velocity v (cos theta, sin theta), radius + safety_margin
  (the effective radius that absorbs the (v, w) rule's tracking error, holonomic.py), and
  v_max;
- the neighbours the link layer delivered (the radio's range, loss, delay and faults already
  applied), by the DWA's staleness rules: a state older than stale_forget_s counts for nothing
  (`heard_recently`); a younger one is moved on along its reported (v, w) for its age, and
  past stale_after_s it is held there with no velocity and a radius grown by v_max for the
  time beyond (it may have gone anywhere within that). Neighbours that will not move (arrived,
  stopped) cannot take their half of an avoidance: they are static obstacles instead;
- static obstacles as polygons: the floor plan's (`--map prior`: pillars as circumscribed
  polygons, boxes, the world's edge), or the contours of the occupied cells of the AGV's own
  2D map (`--map camera`), rebuilt when the map changes;
- the preferred velocity towards the carrot of the same navigation cost-to-go the DWA's
  heading critic aims at (navigation.py), at v_max capped by sqrt(2 a d_goal) so it stops on
  the goal point: ORCA and the DWAs share the global guidance and differ in the local decision.
The velocity RVO2 picks becomes (v, w) by holonomic.py's rule; the plan's trajectory is that
rule's rollout, which the agent's MPC tracks as it tracks a DWA's.
"""
from __future__ import annotations

import math
import zlib

import numpy as np

from agv_agent.planner import types as plan_types
from agv_agent.planner.dwa import heard_recently
from agv_agent.planner.holonomic import track
from agv_agent.planner.navigation import NavigationFunction
from agv_agent.planner.params import PlannerParams
from agv_agent.planner.polygons import (bounds_polygon, disc_polygon, occupancy_polygons,
                                        table_polygons)
from agv_agent.planner.priority import PASSIVE
from agv_agent.planner.window import dynamic_window
from agv_agent.robot import RobotParams


def neighbour_estimate(nb: plan_types.NeighbourState, stale_after_s: float, v_max: float):
    """(x, y, vx, vy, radius) of a neighbour now, from its state of age nb.age_s."""
    x, y, th = nb.pose
    a = min(nb.age_s, stale_after_s)
    if abs(nb.w) > 1e-9:       # exact unicycle arc for the extrapolated time
        th1 = th + nb.w * a
        x += nb.v / nb.w * (math.sin(th1) - math.sin(th))
        y -= nb.v / nb.w * (math.cos(th1) - math.cos(th))
    else:
        th1 = th
        x += nb.v * a * math.cos(th)
        y += nb.v * a * math.sin(th)
    if nb.age_s > stale_after_s:
        return x, y, 0.0, 0.0, nb.radius + v_max * (nb.age_s - stale_after_s)
    return x, y, nb.v * math.cos(th1), nb.v * math.sin(th1), nb.radius


class OrcaPlanner:
    """Optimal reciprocal collision avoidance on the fleet's own inputs (module docstring)."""

    kind = "orca"

    def __init__(self, params: PlannerParams, robot: RobotParams, floor):
        try:
            import pyrvo  # only agents that run ORCA load it
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError("the orca planner needs pyrvo, in the [orca] extra: pip "
                                      "install 'agv-fleet[orca]'", name=exc.name) from exc

        self._rvo = pyrvo
        self.p = params
        self.robot = robot
        self.floor = floor
        self.nav = NavigationFunction.from_params(params, robot.radius)
        self.last_aim = None            # for `agv-fleet trace`: where it was heading
        self.sides = params.orca_polygon_sides
        self.edge = bounds_polygon(floor.bounds)
        self.prior = (table_polygons(floor.obstacles, self.sides)
                      if floor.map_kind == "prior" else None)
        self.map_polygons: list[np.ndarray] = []
        self.map_id = None              # id of the field the camera polygons come from
        self.stalls = 0
        self.arrived = False

    # -------------------------------------------------------------- obstacles
    def static_polygons(self, field) -> list[np.ndarray]:
        if self.prior is not None:
            return self.prior
        if id(field) != self.map_id:
            self.map_id = id(field)
            self.map_polygons = occupancy_polygons(field.occupied, field.origin,
                                                   field.resolution)
        return self.map_polygons

    def simulator(self, ctx: plan_types.PlanContext, passive) -> object:
        """An RVO2 simulator with this cycle's obstacles and no agents yet, built anew every
        cycle. One kept while the obstacles stayed the same, its agents cleared each cycle,
        made the plans depend on what the process had run before: the same lockstep run
        touched or not, and arrived or not, by the runs before it in an eval's worker."""
        sim = self._rvo.RVOSimulator()
        for poly in [self.edge, *self.static_polygons(ctx.field),
                     *(disc_polygon(nb.pose[0], nb.pose[1], nb.radius, self.sides)
                       for nb in passive)]:
            sim.add_obstacle([(float(x), float(y)) for x, y in poly])
        sim.process_obstacles()
        sim.set_time_step(float(ctx.dt))
        return sim

    # -------------------------------------------------------------- plan
    def preferred_velocity(self, ctx: plan_types.PlanContext, stopped) -> np.ndarray:
        if self.nav.built_at == -math.inf:      # a fixed per-agent phase of the refreshes
            self.nav.refresh_offset_s = self.p.nav_refresh_s * (
                zlib.crc32(ctx.agent_id.encode()) % 997) / 997
        blocked = np.asarray([(nb.pose[0], nb.pose[1], nb.radius) for nb in stopped],
                             float).reshape(-1, 3)
        self.nav.update(ctx.field, ctx.goal, ctx.t, blocked, ctx.pose)
        aim = self.nav.carrot(ctx.pose)
        self.last_aim = aim
        target = ctx.goal if aim is None else aim
        d = np.asarray(target, float) - np.asarray(ctx.pose[:2], float)
        n = float(np.hypot(*d))
        if n < 1e-9:
            return np.zeros(2)
        speed = min(self.robot.v_max, math.sqrt(2.0 * self.p.goal_decel * ctx.goal_distance))
        return d / n * speed

    def stop_plan(self, ctx: plan_types.PlanContext, mode: str) -> plan_types.Plan:
        vd = dynamic_window(ctx.v, ctx.w, self.robot, ctx.dt)
        path = np.repeat(np.asarray(ctx.pose, float)[None, :], self.p.horizon_steps, 0)
        return plan_types.Plan(v=0.0, w=0.0, trajectory=path, mode=mode, vd=vd)

    def at_goal(self, ctx: plan_types.PlanContext) -> bool:
        """Arrival, and final: within half the goal tolerance, or stopped within all of it (the
        DWAs also count a braking point within the tolerance)."""
        d, tol = ctx.goal_distance, self.robot.goal_tolerance
        if d <= 0.5 * tol or (d <= tol and abs(ctx.v) < 0.05):
            self.arrived = True
        return self.arrived

    def plan(self, ctx: plan_types.PlanContext) -> plan_types.Plan:
        if self.at_goal(ctx):
            return self.stop_plan(ctx, plan_types.ARRIVED)
        heard = heard_recently(ctx.neighbours, self.p.stale_forget_s)
        passive = [nb for nb in heard if nb.mode in PASSIVE]
        moving = [nb for nb in heard if nb.mode not in PASSIVE]
        p, robot = self.p, self.robot
        margin = p.safety_margin    # the polygons hold the obstacles whole (polygons.py)
        sim = self.simulator(ctx, passive)
        x, y, th = (float(a) for a in ctx.pose)
        me = sim.add_agent((x, y), p.orca_neighbour_dist, p.orca_max_neighbours,
                           p.orca_time_horizon, p.orca_time_horizon_obst,
                           robot.radius + margin, robot.v_max,
                           (ctx.v * math.cos(th), ctx.v * math.sin(th)))
        for nb in moving:
            nx, ny, vx, vy, r = neighbour_estimate(nb, p.stale_after_s, robot.v_max)
            sim.add_agent((nx, ny), p.orca_neighbour_dist, p.orca_max_neighbours,
                          p.orca_time_horizon, p.orca_time_horizon_obst,
                          r + p.safety_margin, max(robot.v_max, math.hypot(vx, vy)), (vx, vy))
        stopped = [nb for nb in heard if nb.mode == plan_types.STOPPED]   # as the improved DWA's
        sim.set_agent_pref_velocity(me, tuple(float(c) for c in
                                              self.preferred_velocity(ctx, stopped)))
        sim.do_step()
        u = sim.get_agent_velocity(me).to_tuple()
        lines = np.array([(*d, *pt) for d, pt in (sim.get_agent_orca_line(me, i) for i in
                                                  range(sim.get_agent_num_orca_lines(me)))],
                         float).reshape(-1, 4)
        v, w, traj = track(ctx.pose, u, ctx.v, ctx.w, robot, ctx.dt, p.orca_turn_time,
                           p.horizon_steps, lines)
        vd = dynamic_window(ctx.v, ctx.w, robot, ctx.dt)
        return plan_types.Plan(v=v, w=w, trajectory=traj, mode=plan_types.DRIVING, vd=vd,
                               n_samples=1, n_admissible=1)
