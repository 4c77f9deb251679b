"""A holonomic velocity (what ORCA picks) turned into a differential drive's (v, w).

The rule: turn towards the heading of u at w = alpha / turn_time (alpha the heading error,
wrapped to [-pi, pi]), and drive at the part of u along the current heading,
v = |u| max(cos alpha, 0), so an AGV facing away from u turns in place before it drives.
Both are then clipped to the dynamic window (eq 10, within eq 9's limits: v_min..v_max,
|w| <= w_max, and what acc_v, acc_w allow in one period), so every command is one the robot
can execute. With ORCA's half-planes given (RVO2's lines, for this AGV), v is further the
fastest speed up to that for which the velocity the AGV really drives, v along its heading,
also lies in every half-plane (if none does, the one that violates them least): while the
AGV turns towards u, its real motion keeps ORCA's guarantees instead of cutting a corner
(an AGV starting 45 degrees off a walled lane's axis drove into the wall without this). The
error left against u is what the planner's effective radius (radius + safety_margin, as
NH-ORCA's epsilon) is for; the agent's MPC tracks the plan's trajectory, the rule's own
rollout towards u.
"""
from __future__ import annotations

import math

import numpy as np

from agv_agent.planner.window import dynamic_window
from agv_agent.robot import RobotParams, unicycle_step, wrap_angle


def unicycle_command(u, theta: float, v_now: float, w_now: float, robot: RobotParams,
                     dt: float, turn_time: float, lines=None) -> tuple[float, float]:
    """(v, w) for holonomic velocity u = (ux, uy) from heading theta, within the window of
    (v_now, w_now) over dt. lines: (L, 4) half-planes (direction x, y, point x, y) that the
    driven velocity must keep to, RVO2's: permitted where det(direction, point - vel) <= 0."""
    rows = _as_rows(lines) if lines is not None and len(lines) else None
    return _command(u, theta, v_now, w_now, robot, dt, turn_time, rows)


def _command(u, theta, v_now, w_now, robot, dt, turn_time, rows):
    v_lo, v_hi, w_lo, w_hi = dynamic_window(v_now, w_now, robot, dt)
    speed = math.hypot(u[0], u[1])
    # RVO2 can return NaN for a degenerate set of lines: that is no velocity, so brake
    if not math.isfinite(speed) or speed < 1e-6:
        v, w = 0.0, 0.0
    else:
        alpha = wrap_angle(math.atan2(u[1], u[0]) - theta)
        v, w = speed * max(math.cos(alpha), 0.0), alpha / turn_time
    v = min(max(v, v_lo), v_hi)
    if rows:
        v = speed_within(rows, theta, v_lo, v)
    return v, min(max(w, w_lo), w_hi)


def _as_rows(lines) -> list[tuple[float, float, float]]:
    """Half-planes as (dx, dy, det(d, p)) rows: a velocity t e keeps to one where
    det(d, p) - t det(d, e) <= 0."""
    return [(float(dx), float(dy), float(dx * py - dy * px)) for dx, dy, px, py in lines]


def speed_within(rows, theta: float, v_lo: float, v_top: float) -> float:
    """The fastest speed t in [v_lo, v_top] whose velocity t (cos theta, sin theta) keeps to
    every half-plane row; when none does, the speed that violates them least (the smallest
    worst violation, which is convex in t: found among the ends and the crossings)."""
    # a cap below what the AGV can brake to this period (the window's v_lo) is the brake
    v_top = max(v_top, v_lo)
    ex, ey = math.cos(theta), math.sin(theta)
    lo, hi = v_lo, v_top
    for dx, dy, c in rows:
        k = dx * ey - dy * ex
        if k > 1e-12:
            lo = max(lo, c / k)
        elif k < -1e-12:
            hi = min(hi, c / k)
        elif c > 1e-6:
            lo = math.inf            # parallel and outside: no speed keeps to it
    if lo <= hi + 1e-9:
        return max(min(hi, v_top), v_lo)
    ks = [(c, dx * ey - dy * ex) for dx, dy, c in rows]
    worst = lambda t: max(c - t * k for c, k in ks)            # noqa: E731
    cands = [v_lo, v_top] + [(c1 - c2) / (k1 - k2) for i, (c1, k1) in enumerate(ks)
                             for c2, k2 in ks[i + 1:] if abs(k1 - k2) > 1e-12]
    cands = [t for t in cands if v_lo <= t <= v_top]
    return min(cands, key=lambda t: (worst(t), -t)) if cands else v_lo


def track(pose, u, v_now: float, w_now: float, robot: RobotParams, dt: float,
          turn_time: float, steps: int, lines=None) -> tuple[float, float, np.ndarray]:
    """The rule applied for `steps` periods with u (and the half-planes) held: (first v,
    first w, (steps, 3) poses after 1..steps periods), the trajectory the MPC tracks."""
    x, y, th = (float(a) for a in pose)
    v, w = v_now, w_now
    rows = _as_rows(lines) if lines is not None and len(lines) else None
    out = np.empty((steps, 3))
    first = None
    for k in range(steps):
        v, w = _command(u, th, v, w, robot, dt, turn_time, rows)
        if first is None:
            first = (v, w)
        x, y, th = unicycle_step(x, y, th, v, w, dt)
        out[k] = (x, y, th)
    return first[0], first[1], out
