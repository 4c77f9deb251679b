"""Benchmark of the MPC tracker: the full step (in-place update + warm-started OSQP solve) in a
closed loop on an S-curve, as the runtime calls it each control cycle.

    agv-fleet bench mpc [--horizon 20] [--control-horizon 10] [--cycles 500]
"""
from __future__ import annotations

import time

import numpy as np

from agv_agent.robot import RobotParams, unicycle_step
from agv_agent.tracker import MpcParams, MpcTracker

DT = 0.1                 # control period [s]


def add_arguments(parser):
    parser.add_argument("--horizon", type=int, default=20, help="prediction horizon P")
    parser.add_argument("--control-horizon", type=int, default=None,
                        help="control horizon M (default: P // 2)")
    parser.add_argument("--cycles", type=int, default=500, help="timed control cycles")
    parser.add_argument("--no-warm-start", action="store_true", help="cold-start every solve")


def s_curve(steps: int, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Reference inputs (steps, 2) of an S-curve at 0.5 m/s and its eq-8 poses (steps + 1, 3)."""
    t = np.arange(steps) * dt
    u = np.stack([np.full(steps, 0.5), 0.6 * np.sin(2.0 * np.pi * t / 8.0)], axis=1)
    poses = np.empty((steps + 1, 3))
    poses[0] = 0.0
    for k in range(steps):
        poses[k + 1] = unicycle_step(*poses[k], *u[k], dt)
    return poses, u


def run(args) -> dict:
    horizon = args.horizon
    control = args.control_horizon or max(1, horizon // 2)
    cycles = args.cycles
    params = MpcParams(horizon=horizon, control_horizon=control,
                       warm_start=not getattr(args, "no_warm_start", False))
    tracker = MpcTracker(params, RobotParams(), DT)
    # The reference loops every 8 s; a long one keeps the closed loop honest for any --cycles.
    poses, u_ref = s_curve(cycles + horizon + 1)
    pose = poses[0] + np.array([0.0, 0.2, 0.3])          # start off the reference
    u_prev = np.zeros(2)
    times, iters, errors = [], [], []
    for k in range(cycles):
        ref_p, ref_u = poses[k + 1:k + 1 + horizon], u_ref[k:k + horizon]
        t0 = time.perf_counter()
        res = tracker.step(pose, u_prev, ref_p, ref_u)
        times.append(time.perf_counter() - t0)
        iters.append(res.iterations)
        u_prev = np.array([res.v, res.w])
        pose = np.array(unicycle_step(*pose, res.v, res.w, DT))
        errors.append(float(np.hypot(*(pose[:2] - poses[k + 1, :2]))))
    ms = np.asarray(times) * 1e3
    tail = errors[len(errors) // 2:]
    return {
        "p50_ms": round(float(np.percentile(ms, 50)), 4),
        "p99_ms": round(float(np.percentile(ms, 99)), 4),
        "max_ms": round(float(ms.max()), 4),
        "horizon": horizon,
        "control_horizon": control,
        "cycles": cycles,
        "iterations_p50": float(np.percentile(iters, 50)),
        "iterations_p99": float(np.percentile(iters, 99)),
        "fallbacks": tracker.stats["fallbacks"],
        "warm_start": params.warm_start,
        "tracking_error_m_max_second_half": round(max(tail), 5) if tail else 0.0,
    }


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser()
    add_arguments(ap)
    print(json.dumps(run(ap.parse_args())))
