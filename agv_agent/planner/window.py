"""The velocity space of the DWA: limits (eq 9), dynamic window (eq 10) and the sample grid."""
from __future__ import annotations

import numpy as np

from agv_agent.robot import RobotParams


def dynamic_window(v: float, w: float, robot: RobotParams, t: float):
    """Eq 10 window around the current (v, w), intersected with the eq 9 limits V_m.

    Returns (v_lo, v_hi, w_lo, w_hi): the velocities reachable within time t. This is the V_d an
    AGV publishes. If the current velocity lies outside V_m, the window is clamped into V_m.
    """
    v_lo = min(max(v - robot.acc_v * t, robot.v_min), robot.v_max)
    v_hi = max(min(v + robot.acc_v * t, robot.v_max), robot.v_min)
    w_lo = min(max(w - robot.acc_w * t, -robot.w_max), robot.w_max)
    w_hi = max(min(w + robot.acc_w * t, robot.w_max), -robot.w_max)
    return (float(v_lo), float(v_hi), float(w_lo), float(w_hi))


def sample_grid(vd, n_v: int, n_w: int, v_cap: float = np.inf):
    """A regular n_v x n_w grid over V_d, with the top of the v range lowered to v_cap.

    v_cap (goal approach, yielding) never goes below the window's floor: the AGV decelerates as
    hard as eq 10 allows. Returns flat (S,) arrays v, w.
    """
    v_lo, v_hi, w_lo, w_hi = vd
    v_top = min(v_hi, max(v_lo, v_cap))
    vs = np.linspace(v_lo, v_top, n_v) if v_top > v_lo else np.array([v_lo])
    ws = np.linspace(w_lo, w_hi, n_w) if w_hi > w_lo else np.array([w_lo])
    vv, ww = np.meshgrid(vs, ws, indexing="ij")
    return vv.ravel(), ww.ravel()


def admissible(v, w, dist, robot: RobotParams, brake_share: float = 1.0,
               reaction_s: float = 0.0):
    """Eq 11: (v, w) may be kept only if the AGV can still brake within the distance `dist`.

    v, w, dist: (S,) arrays; dist is the free length along the sample's way [m]. The AGV first
    drives on for `reaction_s` (the period the command acts for), and the braking counts on
    `brake_share` of the braking deceleration. Returns a bool mask of admissible samples (V_a).
    """
    d = np.maximum(np.asarray(dist) - np.abs(v) * reaction_s, 0.0)
    return (np.abs(v) <= np.sqrt(2.0 * d * robot.brake_v * brake_share)) & \
        (np.abs(w) <= np.sqrt(2.0 * d * robot.brake_w * brake_share))
