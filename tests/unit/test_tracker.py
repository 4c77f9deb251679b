"""MPC tracker (eq 18-25): closed-loop tracking, bounds, warm start, fallback."""
from __future__ import annotations

import numpy as np
import pytest

from agv_agent.robot import RobotParams, unicycle_step, wrap_angle
from agv_agent.tracker import (
    MpcParams,
    MpcTracker,
    TrackResult,
    control_effort,
    pad_reference,
    rollout_inputs,
)

DT = 0.1
ROBOT = RobotParams()
BOUND_TOL = 1e-9      # the command is clipped as a last guard, so bounds hold to rounding


def reference(kind: str, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Feasible references: inputs (steps, 2) within the u and Delta u bounds, and their eq-8
    poses (steps + 1, 3) with theta left unwrapped (the arc passes +-pi several times)."""
    t = np.arange(steps) * DT
    v = np.full(steps, 0.5)
    if kind == "line":
        w = np.zeros(steps)
    elif kind == "arc":
        w = np.full(steps, 0.5)
    elif kind == "s-curve":
        w = 0.6 * np.sin(2.0 * np.pi * t / 8.0)      # |dw/dt| <= 0.47 rad/s^2 < acc_w
    else:
        raise ValueError(kind)
    u = np.stack([v, w], axis=1)
    poses = np.empty((steps + 1, 3))
    poses[0] = (1.0, -2.0, 0.5)
    for k in range(steps):
        poses[k + 1] = unicycle_step(*poses[k], *u[k], DT)
    return poses, u


def closed_loop(tracker: MpcTracker, kind: str, steps: int, offset=(0.0, 0.2, 0.3)):
    """Simulate eq 8 at DT, applying each command and shifting the reference along.
    Returns per-step position error, heading error, commands (steps, 2) and results."""
    P = tracker.params.horizon
    poses, u_ref = reference(kind, steps + P)
    th0 = poses[0, 2]
    # The offset is lateral/heading in the reference's own frame.
    pose = poses[0] + np.array([-np.sin(th0) * offset[1], np.cos(th0) * offset[1], offset[2]])
    u_prev = np.zeros(2)
    pos_err, th_err, cmds, results = [], [], [], []
    for k in range(steps):
        res = tracker.step(pose, u_prev, poses[k + 1:k + 1 + P], u_ref[k:k + P])
        results.append((res, u_prev.copy()))
        u_prev = np.array([res.v, res.w])
        cmds.append(u_prev)
        x, y, th = unicycle_step(*pose, res.v, res.w, DT)
        pose = np.array([x, y, wrap_angle(th)])          # the world reports wrapped headings
        pos_err.append(float(np.hypot(*(pose[:2] - poses[k + 1, :2]))))
        th_err.append(abs(float(wrap_angle(pose[2] - poses[k + 1, 2]))))
    return np.array(pos_err), np.array(th_err), np.array(cmds), results


def assert_within_bounds(tracker: MpcTracker, results):
    du_max = np.array([ROBOT.acc_v, ROBOT.acc_w]) * DT
    for res, u_prev in results:
        u = np.array([res.v, res.w])
        assert ROBOT.v_min - BOUND_TOL <= u[0] <= ROBOT.v_max + BOUND_TOL
        assert abs(u[1]) <= ROBOT.w_max + BOUND_TOL
        assert np.all(np.abs(u - u_prev) <= du_max + BOUND_TOL), (u, u_prev)


@pytest.mark.parametrize("kind", ["line", "arc", "s-curve"])
def test_closed_loop_tracking_converges_from_an_offset(kind):
    tracker = MpcTracker(MpcParams(), ROBOT, DT)
    pos_err, th_err, _, results = closed_loop(tracker, kind, steps=100)
    # The reference is feasible and the LTV model is exact on it, so the closed loop's
    # equilibrium is zero error; what remains is OSQP's tolerance (eps 1e-3 -> ~mm) and the
    # linearisation while converging. Starting 0.2 m / 0.3 rad off at 0.5 m/s, the error must be
    # below 1 cm / 0.02 rad within 6 s (measured: < 1 mm) and must never grow past the start.
    assert pos_err[60:].max() < 0.01
    assert th_err[60:].max() < 0.02
    assert pos_err.max() < 0.25
    assert pos_err[20] < 0.5 * 0.2                       # half the offset gone within 2 s
    assert all(r.ok and not r.fallback for r, _ in results)
    assert_within_bounds(tracker, results)
    assert tracker.stats["fallbacks"] == 0 and tracker.stats["solves"] == 100


def test_predicted_poses_start_at_the_first_command():
    tracker = MpcTracker(MpcParams(), ROBOT, DT)
    poses, u_ref = reference("arc", 20)
    pose = poses[0] + np.array([0.0, 0.1, 0.0])
    res = tracker.step(pose, u_ref[0], poses[1:21], u_ref[:20])
    assert isinstance(res, TrackResult)
    assert res.predicted.shape == (20, 3)
    np.testing.assert_allclose(res.predicted[0], unicycle_step(*pose, res.v, res.w, DT))


def test_bounds_hold_when_the_reference_asks_for_too_much():
    # Reference far beyond the limits: v 1.5 > v_max, w flipping +-3 > w_max, from standstill.
    tracker = MpcTracker(MpcParams(), ROBOT, DT)
    P = tracker.params.horizon
    u_ref = np.stack([np.full(80, 1.5), 3.0 * np.sign(np.sin(np.arange(80) * 0.7))], axis=1)
    poses = np.empty((81, 3))
    poses[0] = 0.0
    for k in range(80):
        poses[k + 1] = unicycle_step(*poses[k], *u_ref[k], DT)
    pose, u_prev, results = poses[0].copy(), np.zeros(2), []
    for k in range(60):
        res = tracker.step(pose, u_prev, poses[k + 1:k + 1 + P], u_ref[k:k + P])
        results.append((res, u_prev.copy()))
        u_prev = np.array([res.v, res.w])
        pose = np.array(unicycle_step(*pose, res.v, res.w, DT))
    assert_within_bounds(tracker, results)
    assert max(r.v for r, _ in results) == pytest.approx(ROBOT.v_max, abs=1e-6)   # bound active


def test_warm_start_reduces_iterations():
    warm = MpcTracker(MpcParams(warm_start=True), ROBOT, DT)
    cold = MpcTracker(MpcParams(warm_start=False), ROBOT, DT)
    *_, res_warm = closed_loop(warm, "s-curve", steps=100)
    closed_loop(cold, "s-curve", steps=100)
    assert warm.stats["iterations_total"] == sum(r.iterations for r, _ in res_warm)
    # Measured: ~875 warm vs ~1985 cold iterations over these 100 cycles.
    assert warm.stats["iterations_total"] < 0.8 * cold.stats["iterations_total"]
    assert warm.stats["fallbacks"] == cold.stats["fallbacks"] == 0


@pytest.mark.parametrize("params", [MpcParams(max_iter=1), MpcParams(time_limit_s=1e-9)],
                         ids=["max_iter", "time_limit"])
def test_fallback_on_impossible_settings_respects_bounds(params):
    tracker = MpcTracker(params, ROBOT, DT)
    _, _, cmds, results = closed_loop(tracker, "s-curve", steps=30)
    assert all(r.fallback and not r.ok for r, _ in results)
    assert tracker.stats["fallbacks"] == 30
    assert_within_bounds(tracker, results)
    # The fallback is the reference input clipped to the window: from standstill v ramps by
    # acc_v * dt per cycle towards the reference's 0.5 m/s.
    np.testing.assert_allclose(cmds[:5, 0], [0.1, 0.2, 0.3, 0.4, 0.5])


def test_bad_input_falls_back_to_a_bounded_stop():
    tracker = MpcTracker(MpcParams(), ROBOT, DT)
    ref = np.zeros((20, 3))
    res = tracker.step(np.array([0.0, np.nan, 0.0]), np.array([0.5, 1.0]), ref, np.zeros((20, 2)))
    assert res.fallback and res.status == "bad input"
    # Decelerates as fast as allowed, not an instant stop the world would not allow.
    assert res.v == pytest.approx(0.5 - ROBOT.acc_v * DT)
    assert res.w == pytest.approx(1.0 - ROBOT.acc_w * DT)


def test_short_reference_is_padded_and_long_one_sliced():
    poses, u = pad_reference(np.arange(12.0).reshape(4, 3), np.ones((4, 2)), 6)
    assert poses.shape == (6, 3) and u.shape == (6, 2)
    np.testing.assert_array_equal(poses[4:], [[9, 10, 11], [9, 10, 11]])
    poses, _ = pad_reference(np.zeros((30, 3)), np.zeros((30, 2)), 20)
    assert poses.shape == (20, 3)
    # A tracker accepts the DWA's 30-step or 5-step trajectory as it is.
    tracker = MpcTracker(MpcParams(), ROBOT, DT)
    traj, u_ref = reference("line", 30)
    assert tracker.step(traj[0], u_ref[0], traj[1:], u_ref).ok
    assert tracker.step(traj[0], u_ref[0], traj[1:6], u_ref[:5]).ok


def test_kind_none_passes_the_reference_through_clipped():
    tracker = MpcTracker(MpcParams(kind="none"), ROBOT, DT)
    res = tracker.step(np.zeros(3), np.zeros(2), np.zeros((20, 3)), np.tile([0.6, 2.0], (20, 1)))
    assert (res.v, res.w) == pytest.approx((0.1, 0.3)) and res.ok and not res.fallback


def test_reset_forgets_the_warm_start():
    tracker = MpcTracker(MpcParams(), ROBOT, DT)
    traj, u_ref = reference("s-curve", 25)
    first = tracker.step(traj[0], np.zeros(2), traj[1:21], u_ref[:20])
    tracker.step(traj[0], np.zeros(2), traj[1:21], u_ref[:20])
    tracker.reset()
    again = tracker.step(traj[0], np.zeros(2), traj[1:21], u_ref[:20])
    assert again.iterations == first.iterations
    assert (again.v, again.w) == pytest.approx((first.v, first.w), abs=1e-6)


def test_params_are_validated():
    with pytest.raises(ValueError, match="control_horizon"):
        MpcParams(horizon=5, control_horizon=6)
    with pytest.raises(ValueError, match="kind"):
        MpcParams(kind="pid")


def test_control_effort_sums_squared_input_changes():
    assert control_effort(np.array([[0.0, 0.0], [0.1, 0.2], [0.1, 0.0]])) == pytest.approx(
        0.01 + 0.04 + 0.04)
    assert control_effort(np.zeros((1, 2))) == 0.0


def test_condensed_model_matches_eq8_to_first_order():
    # The QP's prediction e = G z + h (built from cumsums) against the eq-8 rollout of perturbed
    # inputs from a perturbed pose: the mismatch must shrink with the square of the perturbation.
    tracker = MpcTracker(MpcParams(horizon=20, control_horizon=20), ROBOT, DT)
    traj, u_ref = reference("s-curve", 20)
    rng = np.random.default_rng(0)
    du = rng.standard_normal(u_ref.shape)
    errs = []
    for scale in (1e-2, 1e-3):
        pose = traj[0] + scale * np.array([1.0, -1.0, 2.0])
        z = u_ref + scale * du
        tracker._update(pose, u_ref[0], traj[1:], u_ref)
        e_lin = (tracker._G @ z.ravel() + tracker._h).reshape(20, 3)
        e_true = rollout_inputs(pose, z, DT) - traj[1:]
        errs.append(np.abs(e_lin - e_true).max())
    assert errs[0] < 1e-3 and errs[1] < errs[0] / 50, errs


def test_runtime_style_reference_from_the_current_pose_is_followed():
    # As the runtime uses it: every cycle the DWA's constant-(v, w) arc from the current pose,
    # its v one window step above the last command. The tracker must pass the speed-up on (most
    # of it: R trades it against Delta u) and settle on the DWA's own command.
    from agv_agent.robot import rollout
    tracker = MpcTracker(MpcParams(), ROBOT, DT)
    pose, u_prev = np.zeros(3), np.zeros(2)
    for _ in range(25):
        v, w = min(0.5, u_prev[0] + ROBOT.acc_v * DT), 0.3
        traj = rollout(pose, [v], [w], DT, 30)[0]
        ref_p, ref_u = pad_reference(traj, np.tile([v, w], (30, 1)), 20)
        res = tracker.step(pose, u_prev, ref_p, ref_u)
        assert res.ok and res.v >= u_prev[0] + 0.7 * (v - u_prev[0]) - 1e-3   # solver eps
        u_prev = np.array([res.v, res.w])
        pose = np.array(unicycle_step(*pose, res.v, res.w, DT))
    assert u_prev == pytest.approx([0.5, 0.3], abs=2e-3)
