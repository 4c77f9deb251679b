"""Robot parameters and the differential-drive kinematics of the paper (eq 2-9).

Pure code: used by the world's physics, the agent's odometry, the planner's rollouts and the MPC.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RobotParams:
    """One AGV's body, drive and limits. Scenario `[robot]` keys map 1:1 onto these fields."""

    radius: float = 0.2              # footprint disc [m]
    height: float = 0.4              # body height [m]: what other AGVs' cameras see
    wheel_radius: float = 0.05       # r in eq 2 [m]
    wheel_base: float = 0.3          # L in eq 4-6 [m]
    ticks_per_rev: int = 4096        # encoder pulses per wheel revolution (incl. gear ratio)
    v_min: float = 0.0               # eq 9 [m/s]; 0: no reversing (the DWA planners refuse < 0)
    v_max: float = 0.8               # eq 9 [m/s]
    w_max: float = 1.5               # |omega| limit [rad/s]
    acc_v: float = 1.0               # v' in eq 10 [m/s^2]
    acc_w: float = 3.0               # omega' in eq 10 [rad/s^2]
    brake_v: float = 1.0             # v_b' in eq 11 [m/s^2]
    brake_w: float = 3.0             # omega_b' in eq 11 [rad/s^2]
    goal_tolerance: float = 0.15     # arrived when the centre is this close to the goal [m]
    motion_noise: float = 0.01       # std of wheel-speed noise as a fraction of speed (eq 1, xi)
    fix_weight: float = 0.3          # how far the odometry pose moves toward each localisation fix

    def validate(self) -> None:
        positive = ("radius", "height", "wheel_radius", "wheel_base", "v_max", "w_max", "acc_v",
                    "acc_w", "brake_v", "brake_w", "goal_tolerance")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.ticks_per_rev < 1:
            raise ValueError("ticks_per_rev must be >= 1")
        if not self.v_min <= 0 <= self.v_max:
            raise ValueError("need v_min <= 0 <= v_max")
        if self.motion_noise < 0:
            raise ValueError("motion_noise must be >= 0")
        if not 0 <= self.fix_weight <= 1:
            raise ValueError(f"fix_weight must be in [0, 1], got {self.fix_weight}")

    def wheel_speeds(self, v: float, w: float) -> tuple[float, float]:
        """Body twist -> (left, right) wheel rim speeds (inverse of eq 3 and 5)."""
        half = 0.5 * self.wheel_base * w
        return v - half, v + half

    def body_twist(self, v_l: float, v_r: float) -> tuple[float, float]:
        """(left, right) rim speeds -> (v, omega). Eq 3; eq 5 with the sign that makes a positive
        omega turn left (counter-clockwise), the convention of eq 8."""
        return 0.5 * (v_l + v_r), (v_r - v_l) / self.wheel_base

    def metres_per_tick(self) -> float:
        """Eq 2: one revolution of the wheel travels 2*pi*r."""
        return 2.0 * math.pi * self.wheel_radius / self.ticks_per_rev


def wrap_angle(a):
    """Wrap an angle (scalar or array) to (-pi, pi]."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi if not np.isscalar(a) else (
        (a + math.pi) % (2.0 * math.pi) - math.pi)


def unicycle_step(x: float, y: float, th: float, v: float, w: float, dt: float):
    """Eq 8: one Euler step of the unicycle model."""
    return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th + w * dt


def rollout(pose, v, w, dt: float, steps: int, turn_steps=None) -> np.ndarray:
    """Eq 8 iterated for every (v, w) sample at once.

    pose: (3,) start pose; v, w: (S,) arrays. Returns (S, steps, 3): the poses after 1..steps
    periods of (v, w). With `turn_steps` (S,) the turn rate w holds for that many periods and
    the sample goes straight on after them; otherwise (v, w) is constant. Vectorised over
    samples and closed-form in time: each step is a cumulative sum of the eq-8 increments.
    """
    v = np.asarray(v, dtype=float)[:, None]
    w = np.asarray(w, dtype=float)[:, None]
    k = np.arange(steps, dtype=float)[None, :]
    if turn_steps is not None:
        turns = np.asarray(turn_steps, dtype=float)[:, None]
        k = np.minimum(k, turns)
    th_prev = pose[2] + w * dt * k                      # theta at the start of each step
    xs = pose[0] + np.cumsum(v * dt * np.cos(th_prev), axis=1)
    ys = pose[1] + np.cumsum(v * dt * np.sin(th_prev), axis=1)
    if turn_steps is None:
        ths = th_prev + w * dt
    else:
        ths = pose[2] + w * dt * np.minimum(np.arange(1, steps + 1)[None, :], turns)
    return np.stack([xs, ys, ths], axis=-1)
