"""Differential-drive physics of the world (eq 1-8), wheel encoders (eq 2) and collisions.

The world owns the truth. Each control period is integrated in `substeps` physics steps; the
commanded twist is limited (eq 9) and rate-limited by the accelerations (eq 10), turned into
wheel speeds, perturbed by seeded noise (eq 1's xi) and integrated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agv_agent.robot import RobotParams
from agv_agent.obstacles import Bounds


@dataclass
class Body:
    """One AGV's true state."""

    id: str
    robot: RobotParams
    x: float
    y: float
    th: float
    v: float = 0.0                 # actual body twist
    w: float = 0.0
    wheel_l: float = 0.0           # cumulative wheel travel [m] (what the encoders count)
    wheel_r: float = 0.0
    cmd_v: float = 0.0             # last command received
    cmd_w: float = 0.0
    halted: bool = False           # collided: held at rest by the world
    braking: bool = False          # its agent is gone: brake to rest, ignore commands
    path_length: float = 0.0
    sub: list = field(default_factory=list)   # (x, y, th) at each substep of the last period

    def pose(self) -> tuple[float, float, float]:
        return self.x, self.y, self.th

    def encoder_ticks(self) -> tuple[int, int]:
        """Eq 2 inverted: cumulative wheel travel -> whole encoder pulses."""
        mpt = self.robot.metres_per_tick()
        return math.floor(self.wheel_l / mpt), math.floor(self.wheel_r / mpt)


def _approach(current: float, target: float, step: float) -> float:
    return current + max(-step, min(step, target - current))


def step_body(b: Body, h: float, rng: np.random.Generator) -> None:
    """Advance one body by one physics step of h seconds."""
    r = b.robot
    if b.halted or b.braking:
        tv, tw = 0.0, 0.0
    else:  # eq 9: the robot cannot exceed its limits whatever it is told
        tv = min(max(b.cmd_v, r.v_min), r.v_max)
        tw = min(max(b.cmd_w, -r.w_max), r.w_max)
    if b.halted:
        b.v, b.w = 0.0, 0.0
    else:  # eq 10: limited torque -> limited acceleration (braking uses the brake limits)
        dv = r.brake_v if abs(tv) < abs(b.v) else r.acc_v
        dw = r.brake_w if abs(tw) < abs(b.w) else r.acc_w
        b.v = _approach(b.v, tv, dv * h)
        b.w = _approach(b.w, tw, dw * h)
    v_l, v_r = r.wheel_speeds(b.v, b.w)
    # the encoders count the wheels' rotation; slip (eq 1's xi) moves the body differently
    # from what they count, which is why odometry drifts and the fix matters
    b.wheel_l += v_l * h
    b.wheel_r += v_r * h
    if r.motion_noise > 0 and (v_l or v_r):
        v_l += rng.normal(0.0, r.motion_noise * abs(v_l))
        v_r += rng.normal(0.0, r.motion_noise * abs(v_r))
    v, w = r.body_twist(v_l, v_r)
    # midpoint form of eq 8: exact for straight lines, second-order accurate on arcs
    th_mid = b.th + 0.5 * w * h
    b.x += v * h * math.cos(th_mid)
    b.y += v * h * math.sin(th_mid)
    b.th = math.atan2(math.sin(b.th + w * h), math.cos(b.th + w * h))
    b.path_length += abs(v) * h


@dataclass(frozen=True)
class Contact:
    a: str
    b: str            # another agent's id, "obstacle" or "wall"
    x: float
    y: float


def contacts(bodies: list[Body], obstacles, bounds: Bounds) -> list[Contact]:
    """Every overlap (gap < 0) among bodies, obstacles and walls at this instant.

    Vectorised over the bodies: each obstacle's gap function runs once on all positions, and
    AGV pairs come from one broadcast distance matrix (this runs at every physics substep).
    """
    if not bodies:
        return []
    xy = np.array([(b.x, b.y) for b in bodies])
    r = np.array([b.robot.radius for b in bodies])
    found = []
    wall = bounds.gap(xy[:, 0], xy[:, 1], r) < 0
    hit = np.zeros(len(bodies), dtype=bool)
    for o in obstacles:
        hit |= o.gap(xy[:, 0], xy[:, 1], r) < 0
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    overlap = np.triu(d < r[:, None] + r[None, :], k=1)
    pairs = {i: np.flatnonzero(overlap[i]) for i in np.flatnonzero(overlap.any(axis=1))}
    for i, a in enumerate(bodies):    # the same order as before: wall, obstacle, then pairs
        if wall[i]:
            found.append(Contact(a.id, "wall", a.x, a.y))
        if hit[i]:
            found.append(Contact(a.id, "obstacle", a.x, a.y))
        for j in pairs.get(i, ()):
            b = bodies[j]
            found.append(Contact(a.id, b.id, 0.5 * (a.x + b.x), 0.5 * (a.y + b.y)))
    return found
