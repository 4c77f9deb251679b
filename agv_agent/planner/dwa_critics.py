"""The DWA critics by name, each with its paper weight: what the [planner] table's `critics`
and `weights` keys select (as Nav2 DWB loads critics by name, each with its `<name>.scale`).

    [planner]
    critics = ["heading", "dist", "vel", "hide", "gap", "side", "agv_reach"]   # the improved's
    weights = { heading = 0.5, dist = 0.2, vel = 0.1, hide = 0.2, gap = 0.2, side = 0.0 }

`agv_reach` is a constraint (the V_d reachable regions of close neighbours): it has no score
and takes no weight. `gap` and `side` are not the paper's (docs/planner.md); a weight of 0
turns one off, and `side` is off unless weighted (`weights = { side = 0.1 }`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from agv_agent.planner.critics import Critic, HeadingCritic, ObstacleCritic
from agv_agent.planner.multi_agv import (HideCritic, OpenFloorVelocity, PassingGapCritic,
                                         PassingSideCritic, ReachRegionCritic)


@dataclass(frozen=True)
class CriticSpec:
    weight: float | None     # the default weight (eq 13 / 16: the paper's); None: a constraint
    build: Callable          # (params, robot, weight, agv_discs) -> Critic


def _dist(p, robot, weight, agv_discs):
    return ObstacleCritic(weight, robot, p.dist_cap, p.safety_margin, p.recovery_horizon_steps,
                          p.dist_mode, extra_discs=agv_discs, brake_share=p.brake_share,
                          reaction_s=p.brake_reaction_s, margin_min=p.safety_margin_min,
                          margin_min_own_map=p.safety_margin_min_own_map)


CRITICS = {
    "heading": CriticSpec(0.5, lambda p, robot, weight, _: HeadingCritic(
        weight, robot, p.turn_distance, p.tight_clearance, p.tight_lookahead_s,
        p.turn_distance_min)),
    "dist": CriticSpec(0.2, _dist),
    "vel": CriticSpec(0.1, lambda p, robot, weight, _: OpenFloorVelocity(
        weight, p.vel_open_weight, p.open_room, p.head_on_range, robot.radius, p.pass_margin)),
    "hide": CriticSpec(0.2, lambda p, robot, weight, _: HideCritic(
        weight, p.hide_time, p.hide_constant, p.hide_predict_neighbours,
        open_scale=p.hide_open_weight, room=p.open_room)),
    "gap": CriticSpec(0.2, lambda p, robot, weight, _: PassingGapCritic(
        weight, robot.radius, p.gap_cap, p.gap_horizon_s, p.open_room,
        p.open_floor_camera_map)),
    "side": CriticSpec(0.0, lambda p, robot, weight, _: PassingSideCritic(
        weight, robot.radius, p.side_range, p.head_on_angle_deg, p.side_room)),
    "agv_reach": CriticSpec(None, lambda p, robot, weight, _: ReachRegionCritic(
        robot, p.reach_time, p.agv_margin, p.stale_after_s, p.yield_margin, p.stale_forget_s,
        p.prioritised_regions, p.brake_share, p.least_bad_tol, p.approach_tol,
        away_tol=p.away_tol, escape_speed=p.make_way_speed)),
}
SCORED = tuple(name for name, spec in CRITICS.items() if spec.weight is not None)


def weight_of(params, name: str) -> float:
    """The [planner] weights entry for a critic, else its default weight."""
    return float(params.weights.get(name, CRITICS[name].weight or 0.0))


def build_critics(params, robot, names, agv_discs=None) -> list[Critic]:
    """The named critics in the given order (the order the core sums their scores in).
    agv_discs(ctx) -> (N, 3): other AGVs the `dist` critic treats as obstacles, or None."""
    return [CRITICS[n].build(params, robot, weight_of(params, n), agv_discs) for n in names]
