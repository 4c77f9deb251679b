"""DWA local planners: the classic one (Section 2, eq 9-13) and the paper's improved multi-AGV
one (Section 4, eq 16-17, V_d exchange, priority rules).

    from agv_agent.planner import make_planner, PlannerParams
    planner = make_planner("improved", PlannerParams(), robot)   # any registry name, or
                                                                 # "module:Class" (registry.py)
    plan = planner.plan(ctx)                                     # once per control cycle

Structure (Nav2 DWB style): `window.py` samples V_m ∩ V_d (eq 9-10); `dwa.DwaCore` rolls the
samples out (eq 8), asks a list of critics (`critics.py`, `multi_agv.py`) for raw scores and
illegal masks, normalises each score by its sum over the admissible samples (sigma, eq 13),
weights and sums; `priority.py` holds the special-case rules.

Deviations from the paper, and why:
- hide (eq 17) is evaluated per sample: the straight line of length v t runs along the sample's
  chord heading theta + w t / 2 with the sample's v, not the current v_c and theta (those are the
  same for every sample, so the literal term cannot tell samples apart). Neighbours are moved
  along their communicated (v, w) for the same t (`hide_predict_neighbours`). hide stays active
  inside r_s as a soft term, on top of the hard V_d constraint.
- The "triangle" of the other AGV's reachable area: we use the circular sector it circumscribes
  (apex at the neighbour, headings theta + [min(0, w_lo) tau, max(0, w_hi) tau], radius
  v_hi tau), checked at the matching time tau of each own rollout pose up to `reach_time`, and
  inflated by both radii + `agv_margin`. The sector contains every position reachable by any
  control history inside V_d (tests check it), is tighter than the triangle, and the per-time
  check lets an AGV pass behind another. Information of age a is used at tau + a; beyond
  `stale_after_s` the region becomes a disc at max(v_hi, v_max): stale neighbours are treated
  more conservatively. Past `stale_forget_s` (3 s) the state counts for nothing (no region,
  disc, hide point, priority conflict or camera mask; `heard_recently`): the disc, by then
  >= v_max * 3 s across, says nothing about where the neighbour is, and kept at its last
  position it would be a phantom wall (an AGV that left radio range stays there for ever);
  the camera map shows a real one. Before that, depth inside a region
  is signed, so when the region holds every sample (a blackout) the least-bad samples are those
  that back away from the neighbour's last position.
- dist(v, w) for eq 11 is the trajectory's smallest clearance (the same value as the dist score
  before the cap D); trajectories touching an obstacle within the horizon are illegal.
- heading is evaluated at the trajectory end; a trajectory passing through the goal tolerance
  scores the maximum (otherwise overshooting trajectories are punished for their far end and the
  AGV orbits the goal). Speed is capped by sqrt(2 a d_goal) and, within `approach_radius`, by
  v_max cos(heading error).
- No admissible sample: brake within eq 10 (turning in place towards the goal once stopped);
  after `recovery_after_s` the constraints relax for `recovery_duration_s` (obstacles checked over
  a short horizon; a neighbour's region is where it goes at its current (v, w), no acceleration,
  still inflated by both radii + agv_margin; speed capped at `recovery_speed`). Recovering with
  bare footprints let two boxed-in AGVs drive into each other.
- Map clearances are taken half a cell diagonal smaller than the distance field says (the
  field runs between cell centres, an obstacle may fill its cell to the edge): at 5 cm cells
  the raw field overestimated a box corner's clearance by 3.4 cm of the 5 cm margin and an AGV
  touched it (corridor-single-lane seed 4). The margin is kept beyond that bound.
- Inside the obstacle safety margin already (pushed in, map noise), a sample may dip 1 cm
  deeper (a tangential pass along a pillar first gets closer) but never below half the margin;
  deeper than that, only not deeper than now. The slack is granted again every cycle: without
  the floor an AGV sank into the margin centimetre by centimetre and touched a pillar. The same
  holds for sensed AGV discs (2 mm) and the least-bad reach-region samples (5 mm).
- Priority conflicts are detected geometrically (see `priority.py`): crossing = heading rays
  cross ahead of both in free map space with similar arrival times; single-lane head-on = facing
  each other with a map cross-section between them narrower than both AGVs side by side.
- Not in the paper, needed for crowds (random fields with 4-8 AGVs crossing at the centre):
  (c) make way: a lower-priority AGV standing in the lane just ahead of a slow (blocked)
  higher-priority one (within `make_way_range`, lane half-width r1 + r2 + `make_way_gap`) drives
  to the nearest free spot beside that lane and waits there until the higher one has passed it
  (or `make_way_timeout_s`). Within `make_way_range` of its goal the higher AGV's lane runs to
  that goal, not along its heading (it turns in place to face the goal first). The paper's rules
  are pairwise and stop the lower AGV where it is;
  in a cluster of three or more at the centre the stopped ones sealed each other in (each higher
  AGV boxed in by lower ones waiting in its way). The order is total, so the highest AGV of a
  cluster never makes way and the others clear its lane: no cycle.
  Asymmetric gap: a lower-priority AGV keeps an extra `yield_margin` from a higher one's
  reachable region (the higher one keeps `agv_margin` only; arrived/stopped AGVs get no extra
  gap, they go nowhere), so clusters leave room for the
  AGV that goes first and a higher AGV approaching pushes the lower one aside (its least-bad
  samples are those moving out of the way).
- The cost-to-go keeps `nav_clearance` beyond the radius where it can, else the bare radius:
  a path grazing pillars at the bare radius led the DWA (which keeps `safety_margin`) into
  corners where every sample towards the carrot was illegal and it stood still.
"""
import importlib

# name -> the module that defines it, imported on first use: the registry and the params are
# read by every command's parser and the scenario loader, which need no planner code (loading
# dwa.py and its compiled kernels up front cost each `agv-fleet` command 1.7 s)
_EXPORTS = {"make_planner": "dwa", "BaselinePlanner": "dwa", "ImprovedPlanner": "dwa",
            "DwaCore": "dwa", "PlannerParams": "params"}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"agv_agent.planner.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'agv_agent.planner' has no attribute {name!r}")
