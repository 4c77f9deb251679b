"""The planner's tunables: one frozen dataclass, mapped from the scenario's `[planner]` table."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class PlannerParams:
    # --- sampling (V_m ∩ V_d grid) and rollout -------------------------------------------------
    v_samples: int = 20              # linear velocity samples across the window
    w_samples: int = 21              # angular velocity samples (odd keeps the current w exact)
    horizon_steps: int = 30          # rollout length in control periods (predict horizon)
    window_time: float = 0.0         # t in eq 10 [s]; 0 -> the control period ctx.dt
    replan_every: int = 1            # plan every n-th control cycle; the MPC tracks the last
                                     #   plan in between (2 for big fleets on few cores)

    # --- DWA critics and their weights (eq 13 / eq 16; planner/dwa_critics.py) -----------------
    critics: tuple[str, ...] = ()    # by name, in order; () = the planner's own list (the paper's)
    weights: dict[str, float] = field(default_factory=dict)   # critic -> weight; a critic not
                                     #   named keeps its default (the paper's heading 0.5
                                     #   alpha, dist 0.2 beta, vel 0.1 gamma, hide 0.2 lambda;
                                     #   gap 0.2, ours)
    dist_cap: float = 2.0            # D: dist value when no obstacle is on the arc [m]
    dist_mode: str = "arc"           # "arc": free path length on the arc; "clearance": min gap
    hide_constant: float = 10.0      # H: hide value when no AGV is within r_c [m]
    hide_time: float = 2.0           # t of eq 17: look-ahead of the straight-line approximation [s]
    hide_predict_neighbours: bool = True   # move neighbours along their own (v, w) for hide
    open_room: float = 0.9           # open floor: the map at least this far from the centre [m]
    open_floor_camera_map: bool = True  # the gap critic judges open floor on the AGV's own
                                     #   camera map too; false: on a floor plan only
    hide_open_weight: float | None = 0.35  # hide's weight on a floor plan's open floor (on a
                                     #   camera map it keeps its `weights` entry); None:
                                     #   that entry there too
    vel_open_weight: float | None = 0.15  # vel's weight there, while other AGVs are about and
                                     #   no one-lane section lies on the path within
                                     #   head_on_range; None: its `weights` entry
    gap_cap: float = 1.0             # gap: passing a higher AGV by more than this is as good [m]
    gap_horizon_s: float = 4.0       # ...judged over this much of both driving on as now [s]
    side_range: float = 4.0          # side: pass AGVs coming at us within this... [m]
    side_room: float = 0.5           # ...where the cross-section has both radii + this a side [m]

    # --- where heading aims ---------------------------------------------------------------------
    heading_aim: str = "path"        # "path": carrot on the map's shortest path; "goal": bearing
    turn_distance: float = 1.0       # a sample turns at its w for this far, then goes straight [m]
    turn_time: float = 1.5           #   ...or for this long if that comes first [s]
    tight_clearance: float = 0.1     # heading judges a sample turn_distance on, but with the map
                                     #   within this of the footprint [m]...
    tight_lookahead_s: float = 1.0   # ...only as far as the AGV drives in this time now [s]...
    turn_distance_min: float = 0.5   # ...and at least this far [m]
    turn_in_place_deg: float = 35.0  # facing further off the path: turn on the spot first...
    turn_until_deg: float = 10.0     #   ...until this close to its heading (180: never)...
    turn_in_place_speed: float = 0.25  # ...when slower than this (faster, the DWA curves) [m/s]
    turn_at_rest_deg: float = 15.0   # ...and from rest already beyond this, where the map is
    turn_room: float = 0.7           #   within this of the footprint [m]; it turns towards
    turn_aim_min: float = 0.4        #   the carrot if this far, else along the path [m]
    nav_resolution: float = 0.1      # cost-to-go grid cell [m]
    nav_refresh_s: float = 2.0       # rebuild the cost-to-go at most this often for a new map [s]
    nav_lookahead: float = 3.0       # carrot distance along the path [m]
    nav_clearance: float = 0.1       # the path keeps this gap beyond the radius where it can [m]
    nav_window: float = 14.0         # on a larger floor the fine grid is this window round the
                                     #   AGV, seeded by a coarse grid; 0 = always whole [m]
    nav_coarse_resolution: float = 0.4   # that coarse grid's cell [m]

    # --- obstacles ----------------------------------------------------------------------------
    safety_margin: float = 0.05      # extra clearance kept from map obstacles at full speed...
    safety_margin_min: float = 0.03  #   ...shrinking with the speed to this at rest on the
                                     #   floor plan (it covers the pose belief's error) [m]...
    safety_margin_min_own_map: float = 0.015  # ...and on the AGV's own camera map [m]
    brake_share: float = 0.75        # eq 11 counts on this share of the braking deceleration...
    brake_reaction_s: float = 0.2    # ...after driving on for this long [s]

    # --- goal approach -------------------------------------------------------------------------
    goal_decel: float = 0.8          # cap v by sqrt(2 a d_goal): the AGV stops at the goal [m/s^2]
    approach_radius: float = 1.0     # inside it, v is also scaled by cos(heading error) [m]

    # --- no admissible sample: brake, then recover ---------------------------------------------
    recovery_after_s: float = 2.0    # braking this long without a sample -> recovery mode [s]
    recovery_duration_s: float = 2.0 # relaxed constraints during recovery [s]
    recovery_horizon_steps: int = 10 # obstacle check horizon while recovering
    recovery_speed: float = 0.3      # speed cap while recovering [m/s]

    # --- other AGVs (improved planner) ---------------------------------------------------------
    reach_time: float = 1.0          # "next interval" of the neighbour's reachable region [s]
    agv_margin: float = 0.065        # extra gap kept to the inflated reachable region [m]
    stale_after_s: float = 0.5       # older neighbour info -> full-disc region at max speed [s]
    stale_forget_s: float = 3.0      # older neighbour info gives no hard region any more [s]
    yield_margin: float = 0.135      # extra gap a lower-priority AGV keeps to a higher one [m]
    prioritised_regions: bool = True # keep clear of a lower AGV's braking region only (it keeps
                                     #   clear of our whole reachable one); False: both whole
    least_bad_tol: float = 0.005     # no sample clear of a neighbour: keep those within this
                                     #   of the best separation (granted anew each cycle) [m]
    approach_tol: float = 0.001      # inside the margin, how much closer a sample may get [m]
    away_tol: float = 0.01           # ...and one that drives apart from an AGV at rest, on
                                     #   its way (a curve turning away) [m]

    # --- priority rules (improved planner) -----------------------------------------------------
    crossing_lookahead: float = 3.0  # both AGVs within this path distance of the crossing [m]
    crossing_min_angle_deg: float = 30.0   # headings closer than this are not a crossing
    crossing_time_gap: float = 4.0   # arrival times at the crossing closer than this conflict [s]
    yield_decel: float = 0.6         # deceleration used to stop before a crossing [m/s^2]
    head_on_range: float = 5.0       # look for single-lane head-on conflicts up to here [m]
    head_on_angle_deg: float = 60.0  # headings within this of opposite count as head-on
    pass_margin: float = 0.1         # two AGVs pass side by side if half-width >= r1+r2+this [m]
    retreat_search: float = 8.0      # how far round itself an AGV looks for room to give [m]
    way_length: float = 6.0          # how much of a higher AGV's way it keeps out of [m]
    make_way_range: float = 1.6      # a higher AGV this close (centre) with us in its way... [m]
    make_way_gap: float = 0.25       # ...its lane is r1 + r2 + this wide on each side [m]
    make_way_speed: float = 0.25     # ...and it is this slow (blocked): step out of its lane;
                                     #   inside the region of one this slow, drive out of it [m/s]
    make_way_timeout_s: float = 15.0 # give up making way for one neighbour after this [s]
    yield_timeout_s: float = 25.0    # give up waiting/retreating for one neighbour after this [s]
    priority_cooldown_s: float = 5.0 # ...and ignore that conflict for this long [s]

    # --- ORCA planner (planner/orca.py) ----------------------------------------------------------
    orca_time_horizon: float = 2.0   # tau of the velocity obstacles of other AGVs [s]
    orca_time_horizon_obst: float = 1.0   # ... of static obstacles [s]
    orca_neighbour_dist: float = 6.0 # other AGVs farther than this are left out [m]
    orca_max_neighbours: int = 10    # at most this many other AGVs, the nearest
    orca_turn_time: float = 0.4      # (v, w) rule: turn towards the holonomic velocity's
                                     #   heading in this time, w = error / turn_time [s]
    orca_polygon_sides: int = 16     # a pillar as a polygon of this many sides (circumscribed)

    def __post_init__(self):
        for name, w in self.weights.items():
            if not w >= 0.0:
                raise ValueError(f"weights.{name} must be >= 0, got {w}")
        if not (self.orca_time_horizon > 0 and self.orca_time_horizon_obst > 0
                and self.orca_turn_time > 0 and self.orca_neighbour_dist >= 0):
            raise ValueError("planner orca_time_horizon, orca_time_horizon_obst and "
                             "orca_turn_time must be > 0, orca_neighbour_dist >= 0")
        if self.orca_max_neighbours < 0 or self.orca_polygon_sides < 3:
            raise ValueError("planner orca_max_neighbours must be >= 0, orca_polygon_sides >= 3")
        if not (isinstance(self.replan_every, int) and 1 <= self.replan_every <= 5):
            raise ValueError("planner replan_every must be an integer from 1 to 5 (control "
                             "cycles per plan; the rollout must outlast the wait)")
        if not (self.nav_resolution > 0 and self.nav_coarse_resolution > 0):
            raise ValueError("planner nav_resolution and nav_coarse_resolution must be > 0")
        if self.nav_window < 0:
            raise ValueError("planner nav_window must be >= 0 (0 = the whole floor)")
