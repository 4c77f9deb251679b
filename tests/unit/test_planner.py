"""Unit tests of the DWA planners: window, admissible set, sigma, hide, reach region, rules."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner import PlannerParams, make_planner
from agv_agent.planner import types as plan_types
from agv_agent.planner.critics import Candidates, Critic
from agv_agent.planner.dwa import DwaCore
from agv_agent.planner.multi_agv import HideCritic, ReachRegion, hide_value
from agv_agent.planner.priority import PriorityRules, earliest_arrival, goes_first
from agv_agent.planner.window import admissible, dynamic_window, sample_grid
from agv_agent.robot import RobotParams, rollout, unicycle_step
from agv_agent.obstacles import Bounds, Box, Cylinder
from world_sim.geometry import rasterize

ROBOT = RobotParams()


def field_of(obstacles, bounds=Bounds(-5, -5, 15, 15)):
    occ, origin = rasterize(obstacles, bounds, 0.05)
    return DistanceField.from_occupancy(occ, origin, 0.05)


EMPTY = field_of([])


def ctx_at(pose, v=0.0, w=0.0, goal=(8.0, 0.0), field=EMPTY, **kw):
    return plan_types.PlanContext(pose=np.asarray(pose, dtype=float), v=v, w=w,
                         goal=np.asarray(goal, dtype=float), field=field, **kw)


def neighbour(pose, v=0.0, w=0.0, prio=1, nid="b", goal=(0.0, 0.0), age=0.1,
              mode=plan_types.DRIVING):
    return plan_types.NeighbourState(nid, tuple(pose), v, w, dynamic_window(v, w, ROBOT, 0.1),
                            ROBOT.radius, prio, mode, goal, age)


# ---------------------------------------------------------------- eq 9-11 and the grid
def test_dynamic_window_is_eq10_clipped_by_eq9():
    assert dynamic_window(0.5, 0.0, ROBOT, 0.1) == pytest.approx((0.4, 0.6, -0.3, 0.3))
    v_lo, v_hi, w_lo, w_hi = dynamic_window(0.75, 1.4, ROBOT, 0.1)
    assert (v_lo, v_hi) == pytest.approx((0.65, ROBOT.v_max))
    assert (w_lo, w_hi) == pytest.approx((1.1, ROBOT.w_max))
    assert dynamic_window(0.0, 0.0, ROBOT, 0.1)[0] == ROBOT.v_min


def test_admissible_is_eq11():
    v = np.array([0.40, 0.50, 0.0, 0.0])
    w = np.array([0.0, 0.0, 1.0, 1.2])
    d = np.array([0.1, 0.1, 0.2, 0.2])         # sqrt(2*0.1*1)=0.447; sqrt(2*0.2*3)=1.095
    assert admissible(v, w, d, ROBOT).tolist() == [True, False, True, False]


def test_sample_grid_has_enough_samples_and_honours_the_cap():
    p = PlannerParams()
    vd = dynamic_window(0.5, 0.0, ROBOT, 0.1)
    v, w = sample_grid(vd, p.v_samples, p.w_samples)
    assert v.size >= 400 and v.min() == pytest.approx(0.4) and v.max() == pytest.approx(0.6)
    v, _ = sample_grid(vd, p.v_samples, p.w_samples, v_cap=0.45)
    assert v.max() == pytest.approx(0.45)
    v, _ = sample_grid(vd, p.v_samples, p.w_samples, v_cap=0.0)   # cannot brake below v_lo
    assert v.max() == pytest.approx(0.4)


# ---------------------------------------------------------------- sigma normalisation
class Prefer(Critic):
    def __init__(self, name, scale, fn, illegal_fn=None):
        super().__init__(scale)
        self.name, self.fn, self.illegal_fn = name, fn, illegal_fn

    def score(self, ctx, cand):
        return self.fn(cand)

    def illegal(self, ctx, cand):
        return {} if self.illegal_fn is None else {self.name: self.illegal_fn(cand)}


def test_sigma_normalisation_makes_scores_unit_free():
    fast = lambda c: c.v + 0.1                        # noqa: E731
    slow = lambda c: (1.0 - c.v) * 0.5                # noqa: E731
    ctx = ctx_at([0, 0, 0], v=0.5, want_scores=True)
    p = PlannerParams()
    a, _ = DwaCore(p, ROBOT, [Prefer("fast", 0.5, fast), Prefer("slow", 0.5, slow)]).evaluate(ctx)
    scaled = lambda c: slow(c) * 1000.0               # noqa: E731
    b, _ = DwaCore(p, ROBOT, [Prefer("fast", 0.5, fast), Prefer("slow", 0.5, scaled)]).evaluate(ctx)
    assert a.v == pytest.approx(b.v)                  # the unit of a critic does not matter
    # hand-computed: total = 0.5 f/sum(f) + 0.5 s/sum(s), maximised over the samples
    v = a.samples[:, 0]
    total = 0.5 * (v + 0.1) / (v + 0.1).sum() + 0.5 * (1 - v) / (1 - v).sum()
    assert a.v == pytest.approx(v[np.argmax(total)])


def test_a_plan_asked_for_scores_records_the_terms_that_picked_it():
    fast = lambda c: c.v + 0.1                        # noqa: E731
    left = lambda c: c.w + 2.0                        # noqa: E731
    core = DwaCore(PlannerParams(), ROBOT, [Prefer("fast", 0.3, fast),
                                            Prefer("left", 0.7, left, illegal_fn=lambda c:
                                                   c.w > 0.2)])
    plan, found = core.evaluate(ctx_at([0, 0, 0], v=0.5, want_scores=True))
    choice = plan.choice
    assert found and choice.by == "scores" and set(choice.terms) == {"fast", "left"}
    ok = choice.admissible
    assert not ok[plan.samples[:, 1] > 0.2].any() and ok.sum() == plan.n_admissible
    # each term is the weight over the critic's sum on the admissible samples (eq 13)
    v, w = plan.samples[:, 0], plan.samples[:, 1]
    assert choice.terms["left"] == pytest.approx(0.7 * (w + 2.0) / (w + 2.0)[ok].sum())
    # and which constraint cut which sample (`agv-fleet trace --samples`)
    assert set(plan.cuts) == {"left"} and plan.cuts["left"].tolist() == (~ok).tolist()
    assert core.evaluate(ctx_at([0, 0, 0], v=0.5))[0].cuts is None    # not asked: not kept
    total = choice.terms["fast"] + choice.terms["left"]
    assert choice.index == int(np.argmax(np.where(ok, total, -np.inf)))
    assert (plan.v, plan.w) == (v[choice.index], w[choice.index])
    plain, _ = core.evaluate(ctx_at([0, 0, 0], v=0.5))
    assert plain.choice is None and (plain.v, plain.w) == (plan.v, plan.w)


def test_illegal_samples_are_counted_and_never_chosen():
    ctx = ctx_at([0, 0, 0], v=0.5)
    core = DwaCore(PlannerParams(), ROBOT, [
        Prefer("fast", 1.0, lambda c: c.v, illegal_fn=lambda c: c.v > 0.55)])
    plan, found = core.evaluate(ctx)
    assert found and plan.v <= 0.55
    assert plan.rejected["fast"] == int(np.count_nonzero(
        sample_grid(plan.vd, 20, 21)[0] > 0.55))


# ---------------------------------------------------------------- hide, eq 17
def test_hide_matches_eq17_by_hand():
    pose = np.array([0.0, 0.0, 0.3])
    v, t = 0.5, 2.0
    other = np.array([1.0, 3.0])
    d_s = float(np.hypot(*other))
    th_s = math.atan2(other[1], other[0])
    eq17 = math.sqrt(d_s ** 2 + (v * t) ** 2 - 2 * d_s * v * t * math.cos(abs(pose[2] - th_s)))
    assert hide_value(pose, np.array([v]), np.array([0.0]), t, [other])[0] == pytest.approx(eq17)
    # per sample: turning towards the other AGV lowers hide, turning away raises it
    h = hide_value(pose, np.array([v, v, v]), np.array([-0.5, 0.0, 0.5]), t, [other])
    assert h[0] > h[1] > h[2]


def test_hide_is_constant_H_without_agvs_in_comm_range():
    crit = HideCritic(0.2, 2.0, 10.0, predict=False)
    ctx = ctx_at([0, 0, 0], neighbours=[neighbour((9.0, 0.0, 0.0))], comm_range=6.0)
    from agv_agent.planner.critics import Candidates
    cand = Candidates(np.array([0.1, 0.5]), np.array([0.0, 0.3]), np.zeros((2, 3, 3)), 0.1)
    assert crit.score(ctx, cand).tolist() == [10.0, 10.0]
    ctx.neighbours = [neighbour((4.0, 0.0, 0.0))]
    # the line is as long as the current speed makes it (at least min_speed), not the
    # sample's: samples that differ only in speed score alike, so hide never pays to slow down
    assert crit.score(ctx, cand)[0] == pytest.approx(4.0 - 0.3 * 2.0)
    slow_fast = Candidates(np.array([0.1, 0.7]), np.array([0.0, 0.0]), np.zeros((2, 3, 3)), 0.1)
    assert crit.score(ctx, slow_fast)[0] == pytest.approx(crit.score(ctx, slow_fast)[1])


# ---------------------------------------------------------------- reachable region
def test_reach_region_contains_every_control_history_inside_vd():
    rng = np.random.default_rng(1)
    nb = neighbour((1.0, 2.0, 0.7), v=0.5, w=0.4)
    region = ReachRegion.from_neighbour(nb, stale_after_s=10.0, v_max=ROBOT.v_max)
    v_lo, v_hi, w_lo, w_hi = nb.vd
    for _ in range(200):                             # piecewise-constant controls within V_d
        x, y, th = nb.pose
        tau = 0.0
        for _ in range(10):
            x, y, th = unicycle_step(x, y, th, rng.uniform(v_lo, v_hi), rng.uniform(w_lo, w_hi),
                                     0.1)
            tau += 0.1
            assert region.distance(np.array([[x]]), np.array([[y]]), np.array([tau]))[0, 0] \
                < 1e-9
    tri = region.triangle_at(1.0)                    # the paper's triangle contains the sector
    c, h, r = (float(a[0]) for a in region.shape_at([1.0]))
    for a in np.linspace(c - h, c + h, 7):
        p = np.array([1.0 + 0.999 * r * math.cos(a), 2.0 + 0.999 * r * math.sin(a)])
        assert inside_triangle(p, tri)


def inside_triangle(p, tri):
    s = [float(np.linalg.det(np.stack([tri[(i + 1) % 3] - tri[i], p - tri[i]]))) for i in range(3)]
    return all(x >= -1e-9 for x in s) or all(x <= 1e-9 for x in s)


def test_samples_entering_the_region_are_discarded():
    # a higher AGV comes straight at us 1.6 m ahead: driving on fast is illegal
    planner = make_planner("improved")
    ctx = ctx_at([0, 0, 0], v=0.5, goal=(8, 0), agent_id="a", priority=1,
                 neighbours=[neighbour((1.6, 0.0, math.pi), v=0.5, prio=5)], want_scores=True)
    plan = planner.plan(ctx)
    assert plan.rejected["agv_reach"] > 0 and plan.n_admissible > 0
    region = ReachRegion.from_neighbour(ctx.neighbours[0], 0.5, ROBOT.v_max)
    tau = 0.1 * np.arange(1, 11) + 0.1
    d = region.distance(plan.trajectory[None, :10, 0], plan.trajectory[None, :10, 1], tau)
    assert d.min() >= 2 * ROBOT.radius + PlannerParams().agv_margin - 1e-9


def test_the_higher_agv_keeps_clear_of_where_a_lower_one_can_brake_to():
    """Prioritised regions: the lower AGV keeps out of the higher one's whole reachable
    region; the higher one only out of where the lower one is while it brakes."""
    nb = neighbour((1.6, 0.0, math.pi), v=0.5, prio=1)
    full = ReachRegion.from_neighbour(nb, 0.5, ROBOT.v_max)
    braking = ReachRegion.braking(nb, ROBOT.brake_v)
    tau = np.array([0.2, 0.5, 1.0, 2.0])
    r_full, r_brake = full.shape_at(tau)[2], braking.shape_at(tau)[2]
    assert np.all(r_brake <= r_full)
    assert r_brake[-1] == pytest.approx(0.5 ** 2 / (2 * ROBOT.brake_v))   # stopped by then
    plan = make_planner("improved").plan(ctx_at([0, 0, 0], v=0.5, goal=(8, 0), agent_id="a",
                                                priority=5, neighbours=[nb]))
    gap = np.hypot(plan.trajectory[:10, 0] - 1.6, plan.trajectory[:10, 1]).min()
    assert gap >= 2 * ROBOT.radius + PlannerParams().agv_margin - 1e-9


def test_stale_information_grows_the_region():
    pt_x, pt_y = np.array([[1.2]]), np.array([[0.8]])
    tau = np.array([0.5])
    d = []
    for age in (0.0, 0.3, 0.6, 1.5):
        nb = neighbour((0.0, 0.0, 0.0), v=0.5, age=age)
        region = ReachRegion.from_neighbour(nb, stale_after_s=0.5, v_max=ROBOT.v_max)
        d.append(float(region.distance(pt_x, pt_y, tau + age)[0, 0]))
    assert d[0] > d[1] > d[2] > d[3] and d[3] < 0.0      # at 1.5 s the point is inside
    behind = ReachRegion.from_neighbour(neighbour((0, 0, 0), v=0.5, age=0.6), 0.5, ROBOT.v_max)
    assert behind.disc                                # stale: direction no longer trusted


# ---------------------------------------------------------------- priority rules
def test_priority_order_is_total_and_deterministic():
    assert goes_first(2, "agv9", 1, "agv1")
    assert goes_first(1, "agv1", 1, "agv2") and not goes_first(1, "agv2", 1, "agv1")


def narrow_crossroad():
    """Two 0.8 m lanes crossing at (0, 0): four blocks leave a '+' (one AGV per arm)."""
    return field_of([Box((sx * 2.4, sy * 2.4), (4.0, 4.0)) for sx in (-1, 1) for sy in (-1, 1)])


def test_crossing_lower_priority_yields_higher_drives():
    a = dict(pose=(0.0, -2.0, math.pi / 2), v=0.6)   # goes north through (0, 0)
    b = dict(pose=(-2.0, 0.0, 0.0), v=0.6)           # goes east through (0, 0)
    low = make_planner("improved")
    high = make_planner("improved")
    cross = narrow_crossroad()
    ctx_low = ctx_at(a["pose"], v=0.6, goal=(0, 5), agent_id="low", priority=1, field=cross,
                     neighbours=[neighbour(b["pose"], v=0.6, prio=2, nid="high", goal=(5, 0))])
    ctx_high = ctx_at(b["pose"], v=0.6, goal=(5, 0), agent_id="high", priority=2, field=cross,
                      neighbours=[neighbour(a["pose"], v=0.6, prio=1, nid="low", goal=(0, 5))])
    p_low, p_high = low.plan(ctx_low), high.plan(ctx_high)
    assert p_low.mode == plan_types.YIELDING and p_high.mode == plan_types.DRIVING
    cap = low.rules.decide(ctx_low).v_cap     # stops short of the crossing: v^2/2a <= s - gap
    assert cap < math.sqrt(2 * PlannerParams().yield_decel * 2.0)
    assert high.rules.decide(ctx_high).v_cap == math.inf
    # once the higher one is past the crossing, the lower one resumes
    ctx_low.neighbours = [neighbour((1.5, 0.0, 0.0), v=0.6, prio=2, nid="high", goal=(5, 0))]
    ctx_low.t = 1.0
    assert low.plan(ctx_low).mode == plan_types.DRIVING


def test_the_crossing_is_where_the_paths_meet_not_where_the_heading_rays_do():
    """A higher AGV turning out of its start faced north-east while its way ran east across
    the crossroad; its heading ray crossed the lower one's lane just ahead of the lower one,
    which the rays read as already in the crossing, and it drove on into it (crossroad-
    single-lane seed 0; mirrored here). The paths say where the two meet: the lower one
    yields."""
    high = neighbour((-2.0, 0.0, -0.25), v=0.6, prio=2, nid="high", goal=(5.0, 0.0))
    ctx = ctx_at((0.0, -0.9, math.pi / 2), v=0.6, goal=(0.0, 5.0), agent_id="low",
                 priority=1, field=narrow_crossroad(), neighbours=[high])
    dec = PriorityRules(PlannerParams(), ROBOT).decide(ctx)
    assert dec.mode == plan_types.YIELDING
    meet = 0.9 - (2 * ROBOT.radius + PlannerParams().agv_margin)   # its way is y = 0
    assert dec.v_cap <= math.sqrt(2 * PlannerParams().yield_decel * meet) + 1e-9
    # a higher AGV ahead on our own way, going our way, is no crossing
    ahead = neighbour((0.0, 1.0, math.pi / 2), v=0.6, prio=2, nid="high", goal=(0.0, 6.0))
    ctx.neighbours = [ahead]
    assert PriorityRules(PlannerParams(), ROBOT).decide(ctx).mode == plan_types.DRIVING


def test_a_higher_agv_held_up_short_of_a_narrow_crossing_counts_as_starting_now():
    """Standing 2.5 m short of the crossroad (waiting for a third AGV, turned aside), the
    higher one can be in the crossing 3 s later; taken at 0.3 m/s it came 7 s off, and the
    lower one drove in ahead of it (door1-3-4, in a one-lane door)."""
    held = neighbour((-2.5, 0.0, -math.pi / 2), v=0.0, prio=2, nid="high", goal=(5.0, 0.0))
    ctx = ctx_at((0.0, -0.9, math.pi / 2), v=0.6, goal=(0.0, 5.0), agent_id="low",
                 priority=1, field=narrow_crossroad(), neighbours=[held])
    assert PriorityRules(PlannerParams(), ROBOT).decide(ctx).mode == plan_types.YIELDING
    assert earliest_arrival(0.32, 0.0, ROBOT) == pytest.approx(0.8)    # 0 -> v_max at 1 m/s^2
    assert earliest_arrival(2.0, 0.0, ROBOT) == pytest.approx(0.8 + 1.68 / 0.8)
    assert earliest_arrival(0.8, 0.8, ROBOT) == pytest.approx(1.0)


def test_on_open_ground_nobody_waits_at_a_crossing():
    """Where there is room to pass, V_d and hide get the two past each other: the crossing
    rule is for junctions too narrow for that (the paper's 'terrain limits')."""
    me = ctx_at((0.0, -2.0, math.pi / 2), v=0.6, goal=(0, 5), agent_id="low", priority=1,
                neighbours=[neighbour((-2.0, 0.0, 0.0), v=0.6, prio=2, nid="high", goal=(5, 0))])
    assert make_planner("improved").plan(me).mode == plan_types.DRIVING


def corridor_field():
    walls = [Box((4.0, -0.85), (6.0, 0.2)), Box((4.0, 0.85), (6.0, 0.2))]   # 1.5 m free
    return field_of(walls)


def test_head_on_in_single_lane_lower_retreats_higher_continues():
    fld = corridor_field()
    r = RobotParams(radius=0.45)
    rules_low = PriorityRules(PlannerParams(), r)
    low = ctx_at((3.0, 0.0, 0.0), v=0.5, goal=(9, 0), field=fld, agent_id="low", priority=1,
                 neighbours=[neighbour((5.5, 0.0, math.pi), v=0.5, prio=2, nid="high")])
    low.neighbours = [plan_types.NeighbourState("high", (5.5, 0.0, math.pi), 0.5, 0.0,
                                       dynamic_window(0.5, 0, r, 0.1), 0.45, 2, plan_types.DRIVING,
                                       (-1.0, 0.0), 0.1)]
    dec = rules_low.decide(low)
    assert dec.mode == plan_types.RETREATING
    assert dec.goal[0] < 1.0 - 0.45                   # out of the corridor (it starts at x=1)
    rules_high = PriorityRules(PlannerParams(), r)
    high = ctx_at((5.5, 0.0, math.pi), v=0.5, goal=(-1, 0), field=fld, agent_id="high",
                  priority=2, neighbours=[plan_types.NeighbourState(
                      "low", (3.0, 0.0, 0.0), 0.5, 0.0, dynamic_window(0.5, 0, r, 0.1), 0.45, 1,
                      plan_types.DRIVING, (9.0, 0.0), 0.1)])
    assert rules_high.decide(high).mode == plan_types.DRIVING
    # a wide corridor (small robots pass side by side) is no single-lane conflict
    small = PriorityRules(PlannerParams(), ROBOT)
    assert small.decide(ctx_at((3.0, 0.0, 0.0), v=0.5, goal=(9, 0), field=fld, agent_id="low",
                               priority=1, neighbours=[neighbour(
                                   (5.5, 0.0, math.pi), v=0.5, prio=2, nid="high")])).mode \
        != plan_types.RETREATING


def test_a_wall_the_camera_maps_one_cell_thick_parts_agvs_as_the_floor_plan_does():
    """Two AGVs on either side of a wall with a one-lane door below them, each bound through
    it: the wall between them means they do not meet head-on in a lane (on the floor plan the
    straight line between them runs into solid wall). A camera sees the wall's face, one cell
    thick, and the field's samples every 10 cm stepped over it: the lower AGV backed off from
    a door it was nowhere near for 12 s (doorway-4-4, camera maps)."""
    res, n = 0.05, 200
    ys = -5.0 + (np.arange(n) + 0.5) * res
    occ = np.zeros((n, n), bool)
    occ[np.abs(ys) > 0.45, n // 2] = True                  # the cells x in [0, 0.05)
    seen = DistanceField.from_occupancy(occ, (-5.0, -5.0), res)
    plan = field_of([Box((0.025, 2.725), (0.05, 4.55)), Box((0.025, -2.725), (0.05, 4.55))],
                    bounds=Bounds(-5, -5, 5, 5))
    for fld in (plan, seen):
        me = ctx_at((2.35, 1.61, math.pi), v=0.6, goal=(-2.7, 1.99), field=fld, agent_id="low",
                    priority=1, neighbours=[neighbour((-2.32, 2.30, 0.0), v=0.6, prio=2,
                                                      nid="high", goal=(2.69, 1.62))])
        assert PriorityRules(PlannerParams(), ROBOT).decide(me).mode != plan_types.RETREATING


def test_a_lane_change_in_a_wide_corridor_is_no_narrow_arm():
    """The crossing rule's arms are measured across the lane a point is in, not only across
    the path: where a path crosses a 2 m corridor sideways (a lane change), the section
    across the path runs along the corridor 0.45 m from a wall and read too narrow, and a
    lower AGV stopped for a higher one it had all the room to pass (corridor-4-2 on camera
    maps). In a one-lane aisle every way across still reads narrow."""
    rules = PriorityRules(PlannerParams(), ROBOT)
    wide = field_of([Box((0.0, 2.0), (8.0, 2.0)), Box((0.0, -2.0), (8.0, 2.0))],
                    bounds=Bounds(-5, -5, 5, 5))                    # free for |y| < 1
    lane = field_of([Box((0.0, 0.95), (8.0, 1.0)), Box((0.0, -0.95), (8.0, 1.0))],
                    bounds=Bounds(-5, -5, 5, 5))                    # free for |y| < 0.45
    other = neighbour((3.0, 0.0, math.pi))
    ctx = ctx_at((0.0, 0.5, -math.pi / 2), field=wide)
    assert not rules.no_room_beside(ctx, (1.5, 0.55), -math.pi / 2, other)
    assert not rules.no_room_beside(ctx, (1.5, 0.0), 0.0, other)
    for point, heading in (((1.5, 0.0), 0.0), ((1.5, 0.2), -math.pi / 2),
                           ((1.5, 0.1), -math.pi / 4)):
        assert rules.no_room_beside(ctx_at((0.0, 0.0, 0.0), field=lane), point, heading, other)


def lane_with_a_bay():
    """A 1 m lane along x (one AGV wide for r = 0.2: another cannot squeeze past it) with a
    1 m bay off its north side at x 1.2-2.2."""
    return field_of([Box((-0.9, 0.6), (4.2, 0.2)), Box((4.1, 0.6), (3.8, 0.2)),
                     Box((1.7, 1.6), (1.4, 0.2)), Box((1.1, 1.1), (0.2, 1.2)),
                     Box((2.3, 1.1), (0.2, 1.2)), Box((1.5, -0.6), (9.0, 0.2))])


def test_lower_agv_steps_out_of_a_blocked_higher_agvs_lane_and_waits_until_it_passed():
    # in a lane it cannot pass in, the higher AGV stands still facing east; the lower one
    # sits 0.6 m ahead in its way: it drives into the bay and waits there
    lane = lane_with_a_bay()
    rules = PriorityRules(PlannerParams(), ROBOT)
    high = neighbour((0.0, 0.0, 0.0), v=0.0, prio=2, nid="high", goal=(5.0, 0.0))
    ctx = ctx_at((0.6, 0.05, math.pi), goal=(-3.0, 0.0), agent_id="low", priority=1,
                 neighbours=[high], field=lane)
    dec = rules.decide(ctx)
    assert dec.mode == plan_types.RETREATING and dec.goal is not None
    assert 1.2 < dec.goal[0] < 2.2 and dec.goal[1] > 0.5   # in the bay, out of the way
    assert dec.rank == (2, "high")                       # acting with the higher's precedence
    # at the spot it waits, also once it is out of the lane, until the higher one is past it
    ctx.pose = np.array([dec.goal[0], dec.goal[1], -math.pi / 2])
    assert rules.decide(ctx).mode == plan_types.YIELDING
    ctx.neighbours = [neighbour((dec.goal[0] + 0.8, 0.0, 0.0), v=0.5, prio=2, nid="high",
                                goal=(5.0, 0.0))]
    ctx.t = 3.0
    assert rules.decide(ctx).mode == plan_types.DRIVING
    # the higher AGV never makes way for the lower one
    top = PriorityRules(PlannerParams(), ROBOT)
    assert top.decide(ctx_at((0.0, 0.0, 0.0), goal=(5, 0), agent_id="high", priority=2,
                             neighbours=[neighbour((0.6, 0.05, math.pi), prio=1, nid="low")],
                             field=lane)).mode == plan_types.DRIVING
    # a higher AGV driving along (not blocked) is no reason to make way: behind it, say
    fresh = PriorityRules(PlannerParams(), ROBOT)
    moving = neighbour((0.0, 0.0, 0.0), v=0.6, prio=2, nid="high", goal=(5.0, 0.0))
    assert fresh.decide(ctx_at((-1.0, 0.05, 0.0), goal=(4.0, 0.0), agent_id="low",
                               priority=1, neighbours=[moving], field=lane)).mode \
        != plan_types.RETREATING


def test_a_room_that_is_no_room_any_more_is_searched_again():
    """Found once, a room can turn out to be none: beyond a wall the camera had not seen
    yet, or on the higher AGV's way further on than it looked when it was found. An AGV
    drove to such places and stood in the higher one's way until its wait timed out."""
    from agv_agent.planner.priority import Retreat

    lane = lane_with_a_bay()
    high = neighbour((0.0, 0.0, 0.0), v=0.0, prio=2, nid="high", goal=(5.0, 0.0))
    ctx = ctx_at((0.6, 0.05, math.pi), goal=(-3.0, 0.0), agent_id="low", priority=1,
                 neighbours=[high], field=lane)
    in_bay = lambda p: 1.2 < p[0] < 2.2 and p[1] > 0.5     # noqa: E731
    # on its way on (while we wait there, even); behind the lane's wall (on the way there)
    for stale, waiting in (((3.0, 0.0), True), ((1.7, -1.5), False)):
        rules = PriorityRules(PlannerParams(), ROBOT)
        rules.retreat = Retreat("high", np.array(stale), np.array([1.0, 0.0]), 0.0,
                                waiting=waiting, rank=(2, "high"))
        dec = rules.decide(ctx)
        assert dec.mode == plan_types.RETREATING and in_bay(dec.goal), stale
    # a room that is still room is kept while waiting there
    rules.retreat.waiting, spot = True, rules.retreat.target.copy()
    ctx.pose = np.array([spot[0], spot[1], -math.pi / 2])
    ctx.t = 5.0
    assert rules.decide(ctx).mode == plan_types.YIELDING
    assert np.array_equal(rules.retreat.target, spot)


def test_in_the_open_a_blocked_higher_agv_goes_round_and_nobody_steps_aside():
    rules = PriorityRules(PlannerParams(), ROBOT)
    high = neighbour((0.0, 0.0, 0.0), v=0.0, prio=2, nid="high", goal=(5.0, 0.0))
    ctx = ctx_at((0.6, 0.05, math.pi), goal=(-5.0, 0.0), agent_id="low", priority=1,
                 neighbours=[high])
    assert rules.decide(ctx).mode == plan_types.DRIVING


def test_lower_agv_keeps_the_yield_margin_from_a_higher_one():
    from agv_agent.planner.critics import Candidates
    from agv_agent.planner.multi_agv import ReachRegionCritic
    from agv_agent.robot import rollout
    p = PlannerParams()
    crit = ReachRegionCritic(ROBOT, p.reach_time, p.agv_margin, p.stale_after_s, p.yield_margin)
    v, w = np.array([0.5, 0.0]), np.array([0.0, 0.0])    # on at 0.5 m/s, or stay
    traj = rollout(np.array([0.0, 0.0, 0.0]), v, w, 0.1, 30)
    cand = Candidates(v, w, traj, 0.1)
    # a still neighbour 0.5 m beyond the rollout's end at 1 s: clear with agv_margin only,
    # inside with the extra yield_margin
    gap = 2 * ROBOT.radius + p.agv_margin + 0.5 * p.yield_margin
    nb_pose = (0.5 + gap, 0.0, math.pi)
    for prio, illegal in ((0, False), (2, True)):
        nb = plan_types.NeighbourState("n", nb_pose, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0), ROBOT.radius,
                              prio, plan_types.DRIVING, (9.0, 9.0), 0.0)
        ctx = ctx_at((0.0, 0.0, 0.0), agent_id="me", priority=1, neighbours=[nb])
        crit.prepare(ctx, cand)
        assert crit.illegal(ctx, cand)["agv_reach"].tolist() == [illegal, False]


def test_path_keeps_clearance_where_it_can_and_falls_back_to_the_radius():
    from agv_agent.planner.navigation import NavigationFunction
    # two pillars leave a 0.5 m gap: wide enough for r=0.2 only without the extra clearance
    fld = field_of([Cylinder((2.0, 0.75), 0.5), Cylinder((2.0, -0.75), 0.5)])
    strict = NavigationFunction(ROBOT.radius, clearance=0.1)
    strict.update(fld, (4.0, 0.0), 0.0)
    c = strict.carrot(np.array([0.0, 0.0, 0.0]))
    assert c is not None and abs(c[1]) > 0.5            # goes around the pillar pair
    sealed = field_of([Cylinder((2.0, 0.75), 0.5), Cylinder((2.0, -0.75), 0.5),
                       Box((2.0, 10.5), (0.4, 20.0)), Box((2.0, -10.5), (0.4, 20.0))])
    strict.update(sealed, (4.0, 0.0), 10.0)
    c = strict.carrot(np.array([0.0, 0.0, 0.0]))
    assert c is not None and abs(c[1]) < 0.2            # only the narrow gap is left: take it


# ---------------------------------------------------------------- goal, brake
def drive_alone(planner, pose, goal, field=EMPTY, seconds=30.0, dt=0.1):
    x, y, th = pose
    v = w = 0.0
    path, turned, modes = 0.0, 0.0, []
    for k in range(int(seconds / dt)):
        p = planner.plan(ctx_at((x, y, th), v, w, goal, field, t=k * dt, dt=dt))
        modes.append(p.mode)
        v, w = p.v, p.w
        nx, ny, nth = unicycle_step(x, y, th, v, w, dt)
        path += math.hypot(nx - x, ny - y)
        turned += abs(nth - th)
        x, y, th = nx, ny, nth
    return (x, y), path, turned, modes


@pytest.mark.parametrize("kind", ["baseline", "improved"])
def test_stops_at_the_goal_without_orbiting(kind):
    goal = (3.0, 0.0)
    end, path, turned, modes = drive_alone(make_planner(kind), (0.0, 0.0, math.pi / 2), goal)
    assert math.hypot(end[0] - goal[0], end[1] - goal[1]) <= ROBOT.goal_tolerance
    # stays stopped
    assert modes[-1] == plan_types.ARRIVED and modes[-20:] == [plan_types.ARRIVED] * 20
    assert path < 1.6 * 3.0                                              # no loop around it
    assert turned < 1.5 * math.pi


def test_no_admissible_sample_brakes_and_counts_it():
    wall = field_of([Box((0.55, 0.0), (0.2, 6.0))])     # a wall 0.2 m ahead, driving at 0.8
    planner = make_planner("baseline")
    plan = planner.plan(ctx_at((0.0, 0.0, 0.0), v=0.8, goal=(5, 0), field=wall))
    assert plan.n_admissible == 0 and plan.rejected["no_admissible"] == 1
    assert plan.v == pytest.approx(0.7)                  # decelerates within eq 10


def test_plan_reports_vd_and_scores_on_request():
    planner = make_planner("improved")
    plan = planner.plan(ctx_at((0, 0, 0), v=0.3, w=0.1, want_scores=True))
    assert plan.vd == pytest.approx(dynamic_window(0.3, 0.1, ROBOT, 0.1))
    assert set(plan.scores) == {"heading", "dist", "vel", "hide"}
    assert plan.samples.shape == (plan.n_samples, 2) and plan.trajectory.shape == (30, 3)
    with pytest.raises(ValueError):
        make_planner("nope")


def test_obstacle_clearance_is_a_lower_bound_at_a_box_corner():
    """The distance field runs between cell centres; at a box corner on a cell boundary it
    overestimated the clearance by ~3.4 cm (most of the 5 cm margin), and an AGV planning along
    the margin touched the corner (corridor-single-lane seed 4). The critic's clearance must
    never exceed the true gap minus the margin."""
    from agv_agent.planner.critics import ObstacleCritic
    from world_sim.geometry import obstacle_gap
    box = Box((0.0, 0.0), (2.0, 2.0))                  # corner (1, 1) on a cell boundary
    fld = field_of([box])
    params = PlannerParams()
    crit = ObstacleCritic(0.2, ROBOT, params.dist_cap, params.safety_margin,
                          params.recovery_horizon_steps)
    # samples from a pose beside the corner, sweeping past it in every direction
    pose = np.array([1.0 + 0.45 / math.sqrt(2), 1.0 + 0.45 / math.sqrt(2), -math.pi / 2])
    v, w = sample_grid((0.0, 0.5, -1.0, 1.0), 6, 9)
    traj = rollout(pose, v, w, 0.1, 30)
    cand = Candidates(v, w, traj, 0.1)
    crit.prepare(ctx_at(pose, field=fld), cand)
    truth = obstacle_gap([box], traj[:, :, 0], traj[:, :, 1], ROBOT.radius)
    near = (truth >= 0.0) & (truth < 0.3)           # outside the box, near it
    assert near.any()
    assert np.all(crit.per_step[near] <= truth[near] - params.safety_margin + 1e-3)


def test_carrot_runs_down_a_lane_narrower_than_radius_plus_margin():
    """In a lane whose clearance is below radius + sight margin and uneven (a camera wall
    thickened by a cell here and there), the sight line straight down the lane failed the
    margin, the carrot fell onto the next path cell a few cm ahead and the AGV spun in place
    (crossroad-single-lane seed 4). A sight line no worse than the path itself is visible."""
    from agv_agent.planner.navigation import NavigationFunction
    half, bump = 0.46, 0.43                  # lane half-widths for r = 0.4 (walls at +-half)
    walls = [Box((4.0, half + 1.0), (10.0, 2.0)), Box((4.0, -half - 1.0), (10.0, 2.0)),
             Box((1.0, bump + 0.5), (0.1, 1.0))]          # a 3 cm bump 0.3 m ahead
    fld = field_of(walls, Bounds(-2.0, -3.05, 10.0, 3.0))
    nav = NavigationFunction(0.4, 0.1, 2.0, 3.0, clearance=0.1, sight_margin=0.05)
    nav.update(fld, (6.0, 0.0), 0.0)
    c = nav.carrot(np.array([0.7, 0.0, 0.0]))
    assert c is not None and c[0] > 3.0 and abs(c[1]) < 0.1


def test_too_close_to_a_stopped_agv_no_sample_creeps_towards_it():
    """Within the margin of a (turning in place) higher AGV, the least-bad tolerance let a
    lower one creep sideways into it a few mm per cycle until they touched (random-6-36)."""
    from agv_agent.planner.multi_agv import ReachRegionCritic
    p = PlannerParams()
    crit = ReachRegionCritic(ROBOT, p.reach_time, p.agv_margin, p.stale_after_s, p.yield_margin)
    gap = 0.015
    # the neighbour turns in place at the origin; we are beside it, heading past it but
    # slightly towards it (1.2 rad off the bearing to it, as in the run)
    nb = plan_types.NeighbourState("high", (0.0, 0.0, 1.5), 0.0, 0.3, (0.0, 0.1, 0.0, 0.6),
                          ROBOT.radius, 6, plan_types.DRIVING, (9.0, 9.0), 0.1)
    d = 2 * ROBOT.radius + gap
    bearing_to_nb = math.pi                      # we sit on the +x axis
    pose = np.array([d, 0.0, bearing_to_nb - 1.2])
    v, w = np.array([0.012, 0.012, 0.0, 0.0]), np.array([0.0, -0.05, 0.3, -0.3])
    cand = Candidates(v, w, rollout(pose, v, w, 0.1, 30), 0.1)
    ctx = ctx_at(pose, agent_id="low", priority=2, neighbours=[nb])
    crit.prepare(ctx, cand)
    assert crit.illegal(ctx, cand)["agv_reach"].tolist() == [True, True, False, False]


def test_navigation_refreshes_are_spread_over_the_fleet_by_agent():
    from agv_agent.planner.navigation import NavigationFunction

    occ = np.zeros((60, 100), bool)
    fields = [DistanceField.from_occupancy(occ, (0.0, 0.0), 0.05) for _ in range(2)]

    def rebuilt_at(offset: float, t: float) -> bool:
        nav = NavigationFunction(0.2, refresh_s=2.0)
        nav.refresh_offset_s = offset
        nav.update(fields[0], (4.0, 1.5), 0.0)
        before = nav.built_at
        nav.update(fields[1], (4.0, 1.5), t)          # a new map, 1.6 s later
        return nav.built_at != before

    assert not rebuilt_at(0.0, 1.6) and rebuilt_at(0.5, 1.6) and rebuilt_at(0.0, 2.0)
    # the planner gives each agent its own fixed offset, the same in every run
    offsets = []
    for agent in ("agv1", "agv2", "agv3", "agv1"):
        planner = make_planner("improved", PlannerParams())
        ctx = plan_types.PlanContext(pose=np.array([0.5, 1.5, 0.0]), v=0.0, w=0.0,
                            goal=np.array([4.0, 1.5]), field=fields[0], t=0.0, dt=0.1,
                            agent_id=agent)
        planner.plan(ctx)
        offsets.append(planner.nav.refresh_offset_s)
    assert offsets[0] == offsets[3] and len(set(offsets)) == 3
    assert all(0.0 <= o < 2.0 for o in offsets)


def test_a_path_built_before_the_first_camera_frame_goes_with_that_frame():
    """Camera frames are staggered over the fleet, so half the AGVs plan their first cycle on
    an empty map: the path was a straight line to the goal, and its carrot pointed into a block
    the next frame showed, until the refresh a second or two later (crossroad-single-lane: the
    AGV crept along its start for 4 s)."""
    from agv_agent.planner.navigation import NavigationFunction

    blind = DistanceField.from_occupancy(np.zeros((60, 100), bool), (0.0, 0.0), 0.05)
    occ = np.zeros((60, 100), bool)
    occ[20:, 40:50] = True                      # a wall from y = 1 m up, at x 2.0-2.5 m
    seen = DistanceField.from_occupancy(occ, (0.0, 0.0), 0.05)
    nav = NavigationFunction(0.2, refresh_s=2.0)
    nav.update(blind, (4.0, 1.5), 0.0)
    straight = nav.carrot((0.5, 1.5, 0.0))
    assert straight[1] > 1.2                    # on the empty map: straight on at y = 1.5
    nav.update(seen, (4.0, 1.5), 0.1)
    carrot = nav.carrot((0.5, 1.5, 0.0))
    assert carrot[1] < 1.0                      # under the wall
    assert nav.built_t == 0.1                   # what `agv-fleet trace` reads the path's age from
    # a map with something on it is kept for refresh_s as before
    built = nav.built_at
    nav.update(DistanceField.from_occupancy(occ, (0.0, 0.0), 0.05), (4.0, 1.5), 0.2)
    assert nav.built_at == built and nav.built_t == 0.1


def test_inside_a_stale_neighbours_region_no_sample_drives_at_it():
    """A blackout: the neighbour's last state is 0.9 s old, so its region (a disc growing at
    v_max) holds every sample. Clamped distances tied them all and the least-bad rule let the
    AGV drive straight at the neighbour's last position (random-5-7 + dropout)."""
    from agv_agent.planner.multi_agv import ReachRegionCritic
    p = PlannerParams()
    crit = ReachRegionCritic(ROBOT, p.reach_time, p.agv_margin, p.stale_after_s, p.yield_margin)
    nb = plan_types.NeighbourState("other", (0.0, 0.0, 0.0), 0.0, 0.3, (0.0, 0.1, -0.3, 0.6),
                          ROBOT.radius, 6, plan_types.RETREATING, (9.0, 9.0), 0.9)
    pose = np.array([0.8, 0.0, math.pi])            # 0.4 m gap, facing the neighbour
    v, w = np.array([0.4, 0.2, 0.0, 0.2]), np.array([0.0, 0.0, 0.0, 3.0])
    cand = Candidates(v, w, rollout(pose, v, w, 0.1, 30), 0.1)
    ctx = ctx_at(pose, agent_id="low", priority=2, neighbours=[nb])
    crit.prepare(ctx, cand)
    bad = crit.illegal(ctx, cand)["agv_reach"].tolist()
    assert bad[0] and bad[1] and not bad[2]     # driving at it is out, standing still is in


def test_navigation_graph_is_the_8_connected_grid_of_free_cells():
    """The CSR built straight from the grid equals the COO triplets it replaced, edge for
    edge, so the cost-to-go (and every carrot) is unchanged."""
    import math

    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from agv_agent.planner.navigation import _NEIGHBOURS, _grid_graph

    rng = np.random.default_rng(5)
    ny, nx, res = 37, 53, 0.1
    free = rng.random((ny, nx)) > 0.25
    pen = 1.0 + rng.random((ny, nx))
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, vals = [], [], []
    for dr, dc in _NEIGHBOURS:
        r0, r1 = max(0, -dr), ny - max(0, dr)
        c0, c1 = max(0, -dc), nx - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        w = 0.5 * (res * math.hypot(dr, dc)) * (pen[r0:r1, c0:c1]
                                                  + pen[r0 + dr:r1 + dr, c0 + dc:c1 + dc])
        rows.append(idx[r0:r1, c0:c1][a])
        cols.append(idx[r0 + dr:r1 + dr, c0 + dc:c1 + dc][a])
        vals.append(w[a])
    ref = csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                     shape=(ny * nx, ny * nx))
    got = _grid_graph(free, pen, res)
    assert got.nnz == ref.nnz
    assert (got != ref).nnz == 0
    start = int(np.flatnonzero(free.ravel())[0])
    assert np.array_equal(dijkstra(got, indices=start), dijkstra(ref, indices=start))


def test_the_path_goes_round_an_agv_stopped_for_good():
    """A dead AGV's disc (its process vanished; the world braked it) is an obstacle of the
    path: the carrot no longer lies straight through it, and it takes effect at once, not at
    the next refresh. Neighbours that still drive are not."""
    from agv_agent.planner.dwa import standing_discs
    from agv_agent.planner.navigation import NavigationFunction

    nav = NavigationFunction(ROBOT.radius, clearance=0.1)
    pose = np.array([0.0, 0.0, 0.0])
    nav.update(EMPTY, (8.0, 0.0), 0.0)
    free = nav.carrot(pose)
    assert abs(free[1]) < 0.06 and free[0] > 2.5       # straight on (a cell centre, 0.1 m grid)
    dead = neighbour((2.0, 0.0, 0.0), mode=plan_types.STOPPED)
    live = neighbour((2.0, 0.0, 0.0), v=0.5, mode=plan_types.DRIVING, nid="c")
    ctx = ctx_at(pose, neighbours=[dead, live])
    assert standing_discs(ctx).tolist() == [[2.0, 0.0, ROBOT.radius]]
    nav.update(EMPTY, (8.0, 0.0), 0.1, standing_discs(ctx))        # well within refresh_s
    c = nav.carrot(pose)
    # the sight line to the carrot keeps the radius clear of the dead AGV's disc
    s = np.linspace(0.0, 1.0, 50)
    gap = np.hypot(s * c[0] - 2.0, s * c[1]) - ROBOT.radius
    assert gap.min() > ROBOT.radius
    r, col = nav.cell((2.0, 0.0))
    assert not np.isfinite(nav.cost[r, col])                      # the disc is off the grid
    nav.update(EMPTY, (8.0, 0.0), 0.2, standing_discs(ctx_at(pose, neighbours=[live])))
    assert np.allclose(nav.carrot(pose), free)                    # gone again: straight on


def test_only_the_improved_planner_routes_round_standing_agvs():
    """The classic DWA (the paper's baseline) knows no other AGVs, not even dead ones."""
    from agv_agent.planner.dwa import standing_discs

    assert make_planner("improved").nav_blocked is standing_discs
    assert make_planner("baseline").nav_blocked is None


def test_a_state_older_than_stale_forget_is_no_ghost():
    """warehouse-8 seed 3: the last state of a higher AGV heard 16-40 s before, long since
    arrived elsewhere, made an AGV yield at a crossing for 25 s and then pinned it between a
    rack corner and that state's disc. Past `stale_forget_s` a state counts for nothing; a
    fresh one at the same place still makes the AGV yield and keeps it off the disc."""
    p = PlannerParams()
    me = dict(pose=(0.0, -2.0, math.pi / 2), v=0.6, goal=(0, 5), agent_id="low", priority=1)
    crossing = dict(pose=(-2.0, 0.0, 0.0), v=0.6, prio=2, nid="high", goal=(5, 0))
    for age, mode in ((0.1, plan_types.YIELDING), (p.stale_forget_s + 0.1, plan_types.DRIVING)):
        plan = make_planner("improved").plan(
            ctx_at(**me, field=narrow_crossroad(), neighbours=[neighbour(**crossing, age=age)]))
        assert plan.mode == mode, age
    # a ghost standing right in front: its disc would make every sample ahead illegal
    ahead = dict(pose=(0.0, -1.45, -math.pi / 2), prio=2, nid="high")
    fresh = make_planner("improved").plan(ctx_at(**me, neighbours=[neighbour(**ahead)]))
    ghost = make_planner("improved").plan(
        ctx_at(**me, neighbours=[neighbour(**ahead, age=p.stale_forget_s + 5.0)]))
    cut = [sum(pl.rejected.get(k, 0) for k in ("collision", "agv_reach")) for pl in (fresh, ghost)]
    assert cut[0] > 0 and cut[1] == 0 and ghost.v > fresh.v


def test_the_lane_of_a_higher_agv_near_its_goal_runs_to_that_goal():
    """warehouse-8 seed 5 (big-fleet profile): the higher AGV, 0.77 m from its goal, faced
    away from it; the lower one waited between it and the goal, outside the lane its heading
    drew, and neither moved for 60 s. Near its goal the lane runs to the goal."""
    goal = (0.25, 0.75)                                      # 0.79 m, facing away (east-south)
    high = neighbour((0.0, 0.0, -0.35), v=0.0, prio=2, nid="high", goal=goal)
    low_pose = (0.15, 0.45, math.pi)                         # on the way to that goal
    rules = PriorityRules(PlannerParams(), ROBOT)
    dec = rules.decide(ctx_at(low_pose, goal=(-5.0, 5.0), agent_id="low", priority=1,
                              neighbours=[high]))
    assert dec.mode == plan_types.RETREATING and dec.goal is not None
    # the spot it drives to is clear of the higher AGV's way to its goal (its path on the
    # 0.1 m navigation grid, within a cell of the straight segment here)
    from agv_agent.planner.room import polyline_distance
    clear = polyline_distance(dec.goal[0], dec.goal[1], np.array([(0.0, 0.0), goal]))
    assert clear >= 2 * ROBOT.radius + PlannerParams().make_way_gap - 0.1
    # beyond the goal (the lower AGV parked at its own, next in the column) nothing to do
    past = ctx_at((0.5, 1.6, 0.0), goal=(0.5, 1.6), agent_id="low", priority=1,
                  neighbours=[high])
    assert PriorityRules(PlannerParams(), ROBOT).decide(past).mode == plan_types.DRIVING


# ---------------------------------------------------------------- stand-offs at rest
def test_two_agvs_at_rest_inside_each_others_margin_may_drive_apart():
    """Two AGVs standing 2 cm apart (inside agv_margin): braking is standing still, and
    least-bad alone left only turning on the spot to both, for good (warehouse-16 seed 2).
    Each may now drive straight away from the other, and only away."""
    p = PlannerParams()
    for prio_me, prio_nb in ((1, 2), (2, 1)):                 # the lower one and the higher
        planner = make_planner("improved", p)
        me = (0.0, 0.0, 0.0)                                   # facing away from the other
        nb = neighbour((-0.42, 0.0, 0.0), prio=prio_nb, goal=(-8.0, 0.0))
        plan = planner.plan(ctx_at(me, goal=(8.0, 0.0), priority=prio_me, neighbours=[nb],
                                   want_scores=True))
        assert plan.v > 0.0, (prio_me, plan.v)
        # facing the other, nothing drives: every forward sample would close on it
        planner = make_planner("improved", p)
        plan = planner.plan(ctx_at((0.0, 0.0, math.pi), goal=(-8.0, 0.0), priority=prio_me,
                                   neighbours=[nb]))
        assert plan.v == pytest.approx(0.0, abs=1e-9), (prio_me, plan.v)


def test_facing_across_a_creeping_agv_inside_the_margin_it_may_still_drive_apart():
    """Facing nearly across the other (a little towards it), a curve that turns away first
    comes a few millimetres closer; with a millimetre's slack only samples of under 2 cm/s
    were left, the other crept at 1-3 cm/s and so never counted as standing, and two AGVs
    stood 16 s 5 cm apart (swap-7-3)."""
    for prio_me, prio_nb in ((1, 2), (2, 1)):
        planner = make_planner("improved")
        nb = neighbour((-0.45, 0.0, -math.pi / 2), v=0.03, prio=prio_nb, goal=(-8.0, 0.0))
        me = (0.0, 0.0, -math.pi / 2 - 0.2)               # 11 degrees towards the other
        plan = planner.plan(ctx_at(me, goal=(3.0, -8.0), priority=prio_me, neighbours=[nb]))
        assert plan.v > 0.02, (prio_me, plan.v)
        gap = np.hypot(plan.trajectory[:, 0] + 0.45, plan.trajectory[:, 1])
        assert gap.min() >= 0.45 - PlannerParams().away_tol and gap[-1] > 0.45


def test_nose_to_nose_inside_the_margin_an_agv_turns_away_and_drives_off():
    """Two AGVs at rest facing each other 2 cm inside the margin: no turn of one cycle reaches
    a free way, so the scores held the heading and both stood (warehouse-16 seed 4). Each
    turns away, one way all along, and then drives off without closing on the other."""
    for prio_me, prio_nb in ((1, 2), (2, 1)):
        planner = make_planner("improved")
        nb = neighbour((0.45, 0.0, math.pi), prio=prio_nb, goal=(-8.0, 0.0))
        pose, v, w, turns = np.array([0.0, 0.0, 0.0]), 0.0, 0.0, set()
        for k in range(60):
            plan = planner.plan(ctx_at(pose, v=v, w=w, goal=(8.0, 0.0), priority=prio_me,
                                       neighbours=[nb], t=0.1 * k))
            if plan.v > 0.02:
                break
            assert plan.w != 0.0, (prio_me, k)
            turns.add(math.copysign(1.0, plan.w))
            v, w = plan.v, plan.w
            pose = np.array(unicycle_step(*pose, v, w, 0.1))
        assert plan.v > 0.02 and len(turns) == 1, (prio_me, k, turns)
        gap = np.hypot(plan.trajectory[:, 0] - 0.45, plan.trajectory[:, 1])
        assert gap.min() >= np.hypot(*pose[:2] - (0.45, 0.0)) - PlannerParams().away_tol


def test_inside_the_region_of_a_creeping_higher_agv_the_lower_one_drives_out_of_it():
    """swap-7-4: the highest AGV crept round a lower one at rest 4 cm apart, both for 10 s;
    braking alone (standing still) was all the lower one might do. It now drives out of the
    region, never deeper in it at any time than standing would be; beside a fast one, it
    still only brakes."""
    from agv_agent.planner.multi_agv import ReachRegion

    p = PlannerParams()
    me = (0.0, 0.0, 0.0)                                  # facing away from its way
    need = 2 * ROBOT.radius + p.agv_margin + p.yield_margin
    for v_nb, drives in ((0.15, True), (0.6, False)):
        nb = neighbour((-0.45, -0.1, math.pi / 2), v=v_nb, prio=2, nid="hi", goal=(-0.45, 8.0))
        plan = make_planner("improved", p).plan(ctx_at(me, goal=(8.0, 0.0), priority=1,
                                                       neighbours=[nb]))
        assert (plan.v > 0.0) == drives, (v_nb, plan.v)
        if drives:
            region = ReachRegion.from_neighbour(nb, p.stale_after_s, ROBOT.v_max)
            k = int(round(p.reach_time / 0.1))
            tau = 0.1 * np.arange(1, k + 1) + nb.age_s
            traj = plan.trajectory[None, :k]
            deep = need - region.distance(traj[..., 0], traj[..., 1], tau)[0]
            stand = need - region.distance(np.zeros((1, k)), np.zeros((1, k)), tau)[0]
            assert stand[0] > 0.0                          # it starts inside the region
            assert (deep <= stand + 1e-4).all() and deep[-1] < stand[-1] - 0.01


def test_moving_away_never_closes_on_the_other():
    from agv_agent.planner.multi_agv import moving_away
    pose = np.array([0.0, 0.0, 0.0])
    v, w = sample_grid((0.0, 0.1, -0.3, 0.3), 5, 7)
    traj = rollout(pose, v, w, 0.1, 30)
    away = moving_away(np.hypot(traj[:, :, 0] + 0.42, traj[:, :, 1]), 0.42, 0.001)
    assert away.any() and not away[v == 0.0].any()
    d = np.hypot(traj[away, :, 0] + 0.42, traj[away, :, 1])
    assert (d.min(axis=1) >= 0.42 - 0.001).all() and (d[:, -1] > 0.43).all()


def test_another_agv_beside_us_takes_the_room_a_higher_one_would_pass_by():
    """Two lower AGVs stood one either side of a higher one's way, each with room on the map
    beside itself, and neither made way (warehouse-16 seed 3): the other's body is a wall."""
    rules = PriorityRules(PlannerParams(), ROBOT)
    higher = neighbour((1.0, 0.0, math.pi), prio=5, nid="hi", goal=(-8.0, 0.0))
    rack = field_of([Box((0.0, 1.5), (6.0, 1.5))])        # a rack 0.5 m north of us
    me = (0.0, 0.25, 0.0)
    alone = ctx_at(me, priority=1, neighbours=[higher], field=rack)
    assert rules.room_to_pass(alone, higher)               # south of us, it fits
    other = neighbour((0.0, -0.42, 0.0), prio=1, nid="c")
    crowded = ctx_at(me, priority=1, neighbours=[higher, other], field=rack)
    assert not rules.room_to_pass(crowded, higher)


def test_two_agvs_that_make_room_for_the_same_one_never_wait_for_each_other():
    """An AGV that made room for a higher one lent its rank to a lower one, which retreated
    from it; when its own wait ended, it saw the lower one still acting with that rank and
    made room for it in turn: each waited for the other 25 s in a one-lane aisle (crossings
    aisle-1 seed 3). A rank we act with ourselves buys nothing from us, and a wait follows
    the rank the other acts with now."""
    from agv_agent.planner.priority import Retreat

    lent = (3, "a")
    lower = neighbour((1.0, 0.0, math.pi), prio=1, nid="c", mode=plan_types.RETREATING)
    lower = dataclasses.replace(lower, rank=lent)
    ctx = ctx_at((0.0, 0.0, 0.0), agent_id="b", priority=2, neighbours=[lower], t=10.0)
    rules = PriorityRules(PlannerParams(), ROBOT)
    assert [nb.id for nb in rules.higher(ctx)] == ["c"]          # it outranks us by the loan
    rules.carried[lent] = 10.5                                   # ... which is ours as well
    assert list(rules.higher(ctx)) == []
    rules.retreat = Retreat("c", None, np.array([-1.0, 0.0]), 9.0, rank=lent)
    assert rules.continue_retreat(ctx) is None and rules.retreat is None
    # the lower one, retreating from us, acts with the rank we act with now: our own
    mine = neighbour((0.0, 0.0, 0.0), prio=2, nid="b")
    theirs = PriorityRules(PlannerParams(), ROBOT)
    theirs.retreat = Retreat("b", None, np.array([1.0, 0.0]), 9.0, rank=lent)
    dec = theirs.continue_retreat(ctx_at((1.0, 0.0, math.pi), agent_id="c", priority=1,
                                         neighbours=[mine], t=10.0,
                                         field=field_of([Box((0.5, 0.7), (4.0, 1.0)),
                                                         Box((0.5, -0.7), (4.0, 1.0))])))
    assert dec is not None and dec.rank == (2, "b")



def test_turning_on_the_spot_faces_only_a_way_the_samples_may_drive():
    """Turning in place checked the way at the bare radius while the samples keep the margin
    and half a cell more: beside a rack corner the AGV turned to face a way it could not take,
    crept at 1 cm/s and turned back (warehouse-16, camera maps). A way that dips into the
    margin is not free; one that keeps the clearance it has is, even inside the margin."""
    wall = Box((0.0, 0.5), (6.0, 1.0))                 # its face along y = 0
    fld = field_of([wall])
    planner = make_planner("improved")
    dip = math.atan2(0.03, 0.6)                        # 3 cm closer over the 0.6 m way
    outside = ctx_at((0.0, -0.26, 0.0), field=fld)     # just beyond radius + margin + error
    assert planner.way_free(outside, 0.0)
    assert not planner.way_free(outside, dip)          # beyond the bare radius all the way
    inside = ctx_at((0.0, -0.22, 0.0), field=fld)      # pushed into the margin already
    assert planner.way_free(inside, 0.0)
    assert not planner.way_free(inside, dip)
    assert planner.way_free(inside, -0.3)              # away from the wall


def test_no_free_way_along_a_wall_eats_the_rest_margin_kept_for_the_pose_belief():
    """The margin at rest bounds the pose belief's error (3 cm on a floor plan). Inside the
    margin a way could dip towards half the whole margin, 1 cm a cycle: with a belief 3 cm
    off, AGVs slid along a door post, a pillar and a rack corner until they touched. Driving
    along a wall already inside its speed margin, the free way of every sample (what eq 11
    brakes within) ends before it comes within the rest margin; straight on stays legal."""
    from agv_agent.planner.critics import field_lookup, map_cell_error
    wall = Box((0.0, 0.5), (8.0, 1.0))                  # its face along y = 0
    fld = dataclasses.replace(field_of([wall]), error=0.05 * math.sqrt(0.5))   # a floor plan
    params = PlannerParams()
    crit = make_planner("improved").core.critic("dist")
    v, w = sample_grid((0.5, 0.7, -0.6, 0.6), 5, 25)
    for y in (-0.295, -0.30, -0.305):                   # inside the margin at 0.6 m/s
        pose = np.array([0.0, y, 0.0])
        traj = rollout(pose, v, w, 0.1, 30)
        cand = Candidates(v, w, traj, 0.1)
        ctx = ctx_at(pose, v=0.6, field=fld)
        crit.prepare(ctx, cand)
        legal = ~np.logical_or.reduce(list(crit.illegal(ctx, cand).values()))
        assert legal[np.abs(w) < 1e-9].all()            # straight on along the wall
        # the gap as the planner knows it (the field less its error bound) on the free way
        known = field_lookup(fld, traj[:, :, 0], traj[:, :, 1]) - ROBOT.radius \
            - map_cell_error(fld)
        run = np.abs(v)[:, None] * 0.1 * np.arange(1, 31)
        assert params.safety_margin_min < float(known[:, 0].min()) < params.safety_margin
        assert known[run < crit.dist[:, None] - 1e-9].min() >= params.safety_margin_min - 1e-3


def test_stopped_short_of_the_goal_counts_as_arrived_only_within_the_belief_error():
    """Stopped within the goal tolerance by its belief, an AGV latched `arrived` 15.2 cm from
    its goal by the world's (tolerance 15 cm) and stood there for good, never counted. A stop
    counts only within the tolerance less the pose belief's error bound; closer, it does."""
    planner = make_planner("improved")
    tol, err = ROBOT.goal_tolerance, PlannerParams().safety_margin_min
    assert not planner.at_goal(ctx_at((tol - 0.5 * err, 0.0, 0.0), goal=(0.0, 0.0)))
    assert planner.at_goal(ctx_at((tol - 1.5 * err, 0.0, 0.0), goal=(0.0, 0.0)))
    assert planner.at_goal(ctx_at((5.0, 0.0, 0.0), goal=(0.0, 0.0)))   # arrival is final


def test_a_moving_agv_counts_as_arrived_where_its_brakes_stop_it_within_the_tolerance():
    """Driving through the goal disc 8-12 cm off the goal, an AGV never counted (it needed
    7.5 cm, or to stand still); it swung round and turned back on the spot for 3 s. It counts
    when braking now stops it within the tolerance less the belief error; not when the stop
    lands beyond."""
    tol, err = ROBOT.goal_tolerance, PlannerParams().safety_margin_min
    inner = tol - err
    behind = ctx_at((-0.1, 0.0, 0.0), v=0.3, goal=(0.0, 0.0))      # stops 5.5 cm short
    assert 0.5 * tol < 0.1 < inner
    assert make_planner("improved").at_goal(behind)
    fast = ctx_at((-0.1, 0.0, 0.0), v=0.8, goal=(0.0, 0.0))        # stops 22 cm past
    assert -0.1 + 0.8 ** 2 / (2 * ROBOT.brake_v) > tol
    assert not make_planner("improved").at_goal(fast)


def test_an_agv_that_drove_through_the_goal_disc_counts_when_it_stops_within_the_tolerance():
    """Driving 10 cm past its goal point (beside a wall the distance critic pulls it off the
    line), an AGV turned round on the spot to come back for the last centimetres, seconds after
    the world had counted it. With the goal behind it and its braking point within the
    tolerance it has arrived; driving on too fast, or still short of the goal, it has not."""
    tol, err = ROBOT.goal_tolerance, PlannerParams().safety_margin_min
    inner = tol - err
    passed = ctx_at((0.1, 0.0, 0.0), v=0.27, goal=(0.0, 0.0))      # stops 13.6 cm past
    assert inner < 0.1 + 0.27 ** 2 / (2 * ROBOT.brake_v) <= tol
    assert make_planner("improved").at_goal(passed)
    too_fast = ctx_at((0.1, 0.0, 0.0), v=0.5, goal=(0.0, 0.0))     # stops 22.5 cm past
    assert not make_planner("improved").at_goal(too_fast)
    ahead = ctx_at((-0.1, 0.0, 0.0), v=0.68, goal=(0.0, 0.0))      # goal ahead, stops 13.1 cm past
    assert inner < -0.1 + 0.68 ** 2 / (2 * ROBOT.brake_v) <= tol
    assert not make_planner("improved").at_goal(ahead)


def test_heading_judges_a_run_no_further_than_the_goal():
    """With the goal nearer than the judging distance, a run past it looked back at it and
    scored as facing away, and a sample that curled away from the goal beat the straight one.
    Judged short of the goal, the straight run beats the curl away, and the gentle turn onto
    the goal scores best. A spot it only makes way to keeps the full distance."""
    from agv_agent.planner.critics import HeadingCritic
    p = PlannerParams()
    crit = HeadingCritic(1.0, ROBOT, distance=p.turn_distance)
    v = np.full(4, 0.5)
    w = np.array([0.0, 0.6, -0.6, -0.3])               # straight, away, sharp and gentle onto it
    steps = DwaCore(p, ROBOT, []).turn_steps(v, 0.1)
    start = np.array([0.0, 0.1, 0.0])                  # 10 cm left of its line to the goal
    cand = Candidates(v, w, rollout(start, v, w, 0.1, 30, steps), 0.1, turn_steps=steps)
    ctx = ctx_at(tuple(start), v=0.5, goal=(0.6, 0.0))
    straight, away, sharp, gentle = crit.score(ctx, cand)
    assert straight > away and straight > sharp
    assert gentle == pytest.approx(math.pi)
    straight, away, sharp, gentle = crit.score(dataclasses.replace(ctx, goal_final=False), cand)
    assert away > straight                             # judged a metre on, past the goal


# ---------------------------------------------------------------- open floor: gap, hide weight
def plan_of(obstacles):
    """A floor plan: a field that states its error, as the prior map's does."""
    return dataclasses.replace(field_of(obstacles), error=0.005)


OPEN = plan_of([])


def gap_case(nb_prio=5, field=OPEN, nb_pose=(3.5, 0.0, math.pi), nb_v=0.6, camera_map=True):
    """Our AGV at the origin facing +x at 0.6 m/s, a neighbour 3.5 m ahead coming head-on."""
    from agv_agent.planner.multi_agv import PassingGapCritic
    p = PlannerParams()
    crit = PassingGapCritic(0.2, ROBOT.radius, p.gap_cap, p.gap_horizon_s, p.open_room,
                            camera_map)
    ctx = ctx_at((0.0, 0.0, 0.0), v=0.6, field=field, priority=1, agent_id="a",
                 neighbours=[neighbour(nb_pose, v=nb_v, prio=nb_prio)])
    v = np.array([0.6, 0.3, 0.6, 0.6])
    w = np.array([0.0, 0.0, 0.4, -0.4])
    steps = DwaCore(p, ROBOT, []).turn_steps(v, 0.1)
    cand = Candidates(v, w, rollout(np.zeros(3), v, w, 0.1, 30, steps), 0.1, turn_steps=steps)
    return crit.score(ctx, cand)


def test_the_gap_critic_scores_passing_a_higher_agv_beside_not_slowing_down():
    """Head-on to a higher AGV in the open: turning aside leaves a gap, driving on straight
    leaves none, and slowing down straight leaves none either (judged over the whole meeting,
    not only where the rollout ends)."""
    s = gap_case()
    straight, slow, left, right = s
    assert straight == pytest.approx(0.0) and slow == pytest.approx(0.0)
    assert left > 0.3 and right > 0.3


def test_the_gap_critic_ignores_lower_agvs_and_tight_quarters():
    assert gap_case(nb_prio=0) is None                       # it gives way to us
    walls = plan_of([Box((2.0, 0.7), (8.0, 0.6)), Box((2.0, -0.7), (8.0, 0.6))])
    assert gap_case(field=walls) is None                     # a 0.8 m lane: the rules decide
    room = plan_of([Box((4.0, 3.0), (1.0, 1.0))])            # a box 2.5 m off our way
    assert gap_case(field=room) is not None


def test_on_a_camera_map_the_gap_critic_acts_and_hide_keeps_the_paper_weight():
    """An AGV's own camera map shows unseen floor as open: the gap critic still judges open
    floor there (unless `open_floor_camera_map` is off), hide weighs more only on a floor
    plan's open floor."""
    assert gap_case(field=EMPTY) is not None
    assert gap_case(field=EMPTY, camera_map=False) is None
    assert gap_case(field=OPEN, camera_map=False) is not None
    hide = make_planner("improved").core.critic("hide")
    assert hide.weight(ctx_at((0.0, 0.0, 0.0), field=EMPTY)) == pytest.approx(0.2)
    assert hide.weight(ctx_at((0.0, 0.0, 0.0), field=OPEN)) == pytest.approx(0.35)
    off = make_planner("improved", PlannerParams(open_floor_camera_map=False))
    assert off.core.critic("gap").camera_map is False


def test_the_gap_critic_counts_passing_behind_a_moving_higher_agv_as_wide():
    """A higher AGV crossing our way 1.5 m ahead is just over it: driving on, we pass
    where it has been, which costs it nothing, so the straight sample scores the full gap;
    judged by distance alone, running alongside it scored better, and lower AGVs were swept
    along with a crossing flow. The same AGV standing there is in the way."""
    crossing = (1.5, 0.1, math.pi / 2)
    straight = gap_case(nb_pose=crossing)[0]
    assert straight == pytest.approx(PlannerParams().gap_cap)
    assert gap_case(nb_pose=crossing, nb_v=0.0)[0] < 0.1


def side_case(nb_pose=(3.0, 0.0, math.pi), field=OPEN, nb_mode=plan_types.DRIVING):
    """side's scores for our AGV at the origin facing +x and a neighbour `nb_pose`: samples
    straight, turning left (w > 0) and turning right."""
    from agv_agent.planner.multi_agv import PassingSideCritic
    p = PlannerParams()
    crit = PassingSideCritic(0.1, ROBOT.radius, p.side_range, p.head_on_angle_deg, p.side_room)
    ctx = ctx_at((0.0, 0.0, 0.0), v=0.6, field=field, priority=5, agent_id="a",
                 neighbours=[neighbour(nb_pose, v=0.6, prio=1, mode=nb_mode)])
    v = np.array([0.6, 0.6, 0.6])
    w = np.array([0.0, 0.4, -0.4])
    steps = DwaCore(p, ROBOT, []).turn_steps(v, 0.1)
    cand = Candidates(v, w, rollout(np.zeros(3), v, w, 0.1, 30, steps), 0.1, turn_steps=steps)
    return crit.score(ctx, cand)


def test_two_agvs_coming_at_each_other_on_one_line_both_keep_right():
    """Whatever their precedence, each AGV passes an oncoming one on the same side, its
    right: seen from either, the other is on its line, and both choose right, so they part."""
    straight, left, right = side_case()
    assert right > straight > left == pytest.approx(0.0)
    # the other AGV's view of the same meeting: it too scores its right (w < 0) best
    mirrored = side_case(nb_pose=(-3.0, 0.0, 0.0))
    assert mirrored is None                    # behind us and driving away: nobody to pass


def test_an_oncoming_agv_off_our_line_is_passed_on_the_side_away_from_it():
    """0.5 m to our right it passes on our left: both moving right would cross their lines."""
    straight, left, right = side_case(nb_pose=(3.0, -0.5, math.pi))
    assert left > straight > right == pytest.approx(0.0)
    straight, left, right = side_case(nb_pose=(3.0, 0.5, math.pi))
    assert right > straight > left == pytest.approx(0.0)


def test_the_side_critic_keeps_out_of_doors_lanes_and_parked_agvs():
    """No preference where two cannot pass side by side (a 1.4 m door: pushed to one side an
    AGV stood at its post), for a neighbour that goes our way or away from us, or one that
    has arrived."""
    door = plan_of([Box((1.5, 2.7), (0.2, 4.0)), Box((1.5, -2.7), (0.2, 4.0))])
    assert side_case(field=door) is None
    assert side_case(field=door, nb_pose=(1.0, 0.0, math.pi)) is None   # before the door
    assert side_case(nb_pose=(3.0, 0.0, 0.0)) is None                    # same direction
    assert side_case(nb_mode=plan_types.ARRIVED) is None
    assert side_case(nb_pose=(5.0, 0.0, math.pi)) is None                # beyond side_range
    assert make_planner("improved").core.critic("side") is not None
    assert make_planner("baseline").core.critic("side") is None


def vel_weight(field, neighbours, goal=(8.0, 0.0), params=None, kind="improved"):
    """vel's weight this cycle for our AGV at the origin facing +x, its path to `goal`."""
    from agv_agent.planner.navigation import NavigationFunction
    vel = make_planner(kind, params or PlannerParams()).core.critic("vel")
    nav = NavigationFunction(ROBOT.radius, clearance=0.1)
    nav.update(field, goal, 0.0)
    ctx = ctx_at((0.0, 0.0, 0.0), goal=goal, field=field, neighbours=neighbours)
    v, w = np.array([0.5]), np.array([0.0])
    vel.prepare(ctx, Candidates(v, w, rollout(np.zeros(3), v, w, 0.1, 30), 0.1, guide=nav))
    return vel.weight(ctx)


def test_vel_weighs_more_on_open_floor_among_agvs_but_not_before_a_one_lane_door():
    """Among other AGVs on a floor plan's open floor, vel weighs more; alone, on a camera
    map, or with a one-lane door on the path within head_on_range it keeps the paper's
    weight (the rules make one AGV wait there, and a fast approach only costs)."""
    other = [neighbour((3.0, 3.0, math.pi), v=0.5)]
    assert vel_weight(OPEN, other) == pytest.approx(0.15)
    assert vel_weight(OPEN, []) == pytest.approx(0.1)
    assert vel_weight(EMPTY, other) == pytest.approx(0.1)
    # a wall across x = 3.5 with a 0.6 m door: one AGV at a time
    door = plan_of([Box((3.5, 3.3), (0.2, 6.0)), Box((3.5, -3.3), (0.2, 6.0))])
    assert vel_weight(door, other) == pytest.approx(0.1)
    wide = plan_of([Box((3.5, 3.8), (0.2, 6.0)), Box((3.5, -3.8), (0.2, 6.0))])   # 1.6 m
    assert vel_weight(wide, other) == pytest.approx(0.15)
    far = plan_of([Box((7.0, 3.3), (0.2, 6.0)), Box((7.0, -3.3), (0.2, 6.0))])
    assert vel_weight(far, other, goal=(9.0, 0.0)) == pytest.approx(0.15)   # 7 m on
    off = PlannerParams(vel_open_weight=None)
    assert vel_weight(OPEN, other, params=off) == pytest.approx(0.1)
    assert vel_weight(OPEN, other, kind="baseline") == pytest.approx(0.1)   # the paper's DWA


def test_hide_may_weigh_more_on_open_floor_than_in_tight_quarters():
    hide = make_planner("improved").core.critic("hide")
    assert hide.weight(ctx_at((0.0, 0.0, 0.0), field=OPEN)) == pytest.approx(0.35)
    lane = plan_of([Box((0.0, 0.7), (8.0, 0.6)), Box((0.0, -0.7), (8.0, 0.6))])
    assert hide.weight(ctx_at((0.0, 0.0, 0.0), field=lane)) == pytest.approx(0.2)
