"""The lower bound against paths computed by hand (world_sim.lower_bound)."""
import math

import pytest

from agv_agent.obstacles import Bounds, Box, Cylinder
from world_sim.lower_bound import LowerBound

OPEN = Bounds(-5.0, -5.0, 10.0, 5.0)


def test_a_straight_line_is_its_length():
    lb = LowerBound([], OPEN)
    assert lb.path_length((0.0, 0.0), (6.0, 0.0), 0.2) == pytest.approx(6.0)
    # the bound subtracts the goal tolerance: the AGV has arrived when within it
    assert lb.time_s((0.0, 0.0), (6.0, 0.0), 0.2, v_max=0.8, goal_tolerance=0.15) == \
        pytest.approx(5.85 / 0.8)


def test_one_pillar_in_the_way_is_tangent_arc_tangent():
    # a pillar of radius 0.5 centred between start and goal, AGV radius 0.2: the shortest way
    # runs on tangents to the grown circle (R = 0.7) and along its arc
    R, d = 0.7, 3.0
    exact = 2.0 * math.sqrt(d * d - R * R) + R * (math.pi - 2.0 * math.acos(R / d))
    got = LowerBound([Cylinder((3.0, 0.0), 0.5)], OPEN).path_length((0, 0), (6, 0), 0.2)
    # the grown pillar is a polygon inscribed in the circle: never longer, and close
    assert exact - 0.02 <= got <= exact + 1e-9


def _wrap_over(p, c, r, top):
    """Tangent length from p to the circle (c, r) and the arc from the tangent point to the
    circle's top (the way climbs over the circle to y = c.y + r)."""
    d = math.hypot(p[0] - c[0], p[1] - c[1])
    phi = math.atan2(p[1] - c[1], p[0] - c[0])
    side = -1.0 if p[0] < c[0] else 1.0               # left of it: tangent on its upper left
    touch = phi + side * math.acos(r / d)
    return math.sqrt(d * d - r * r) + r * abs(math.remainder(touch - top, 2 * math.pi))


def test_a_wall_with_a_gap_goes_through_the_gap():
    # a wall along x = 3 (0.2 thick) from y = -5 to 5 with a 1 m gap from y = 1.5 to 2.5
    wall = [Box((3.0, -1.75), (0.2, 6.5)), Box((3.0, 3.75), (0.2, 2.5))]
    lb = LowerBound(wall, OPEN)
    r = 0.2
    # the way climbs over the gap's lower corners (2.9, 1.5) and (3.1, 1.5), grown by r
    by_hand = (_wrap_over((0.0, 0.0), (2.9, 1.5), r, math.pi / 2) + 0.2
               + _wrap_over((6.0, 0.0), (3.1, 1.5), r, math.pi / 2))
    got = lb.path_length((0.0, 0.0), (6.0, 0.0), r)
    assert by_hand - 0.02 <= got <= by_hand + 1e-9
    # an AGV too wide for the gap has no way at all
    assert lb.path_length((0.0, 0.0), (6.0, 0.0), 0.55) == math.inf


def test_the_bounds_are_walls():
    # a pillar that leaves no room between itself and the floor's edge on one side
    lb = LowerBound([Cylinder((3.0, 0.5), 0.5)], Bounds(-1.0, -1.0, 7.0, 1.2))
    assert lb.path_length((0, 0), (6, 0), 0.2) > 6.0
