"""MPC tracker of the DWA's chosen trajectory (paper Section 5, eq 18-25), solved by OSQP.

Each control cycle the DWA hands over its chosen constant-(v, w) arc; the tracker returns the
command (v, w) that tracks that reference over a prediction horizon of P steps with the smallest
input changes (eq 24), within the input bounds and the input-change bounds (eq 25).

Deviations from the paper (and why)
-----------------------------------
* Model. Eq 20-21 writes the incremental model with A = 0 and output C = [0 1 0]: the prediction
  then only sees y, so x and theta errors are invisible to the cost and cannot be corrected (and
  A = 0 would make the state forget itself every step). We use the standard linear time-varying
  (LTV) linearisation of eq 19 about the reference instead. With e_k = x_k - x_ref,k (pose error,
  angle wrapped) and the reference pose/input at step k:

      e_{k+1} = A_k e_k + B_k u_k + c_k                                              (from eq 19)
      A_k = I + [[0, 0, -v_ref,k sin(th_ref,k) dt], [0, 0, v_ref,k cos(th_ref,k) dt], [0, 0, 0]]
      B_k = dt [[cos th_ref,k, 0], [sin th_ref,k, 0], [0, 1]]
      c_k = x_ref,k - x_ref,k+1            (theta wrapped; c_0 = pose - x_ref,1, e_0 = 0)

  The output is the whole pose (C = I), so Y - Y_ref in eq 24 is e and Q weighs x, y and theta.
  Step 0 is linearised about the measured pose itself, so the first step is exact.
* Cost. Eq 24 plus an optional small input-tracking term sum ||u_k - u_ref,k||^2_S (weights
  `u_ref_weights`, zero turns it off): it keeps the solution near the DWA's own velocities when
  the pose error is zero and regularises the QP. Inputs are held constant after the control
  horizon M (u_k = u_{M-1} for k >= M), as in eq 22-23.
* Constraints (eq 25). u bounds from RobotParams (v_min..v_max, |w| <= w_max); Delta u bounds are
  the dynamic window of eq 10 per control period: |dv| <= acc_v dt, |dw| <= acc_w dt (symmetric,
  like the DWA's window), Delta u_0 relative to the command applied last cycle. The world ramps
  towards a command at acc_* when speeding up and brake_* when slowing down, so with brake_* >=
  acc_* (the defaults are equal) every command this tracker sends is reached within one period.

QP layout (why condensed)
-------------------------
Decision variables z = [u_0 .. u_{M-1}] (2M). The pose errors are eliminated: because A_k - I
only has a theta column, products of the A_k are cumulative sums, so e = G z + h is built with a
few numpy cumsums (no P-step matrix product chain). The constraint matrix (u bounds and Delta u
differences) is constant; per cycle only the values of the dense 2M x 2M Hessian G'QG + R + S
(upper triangle, written through a precomputed index map into OSQP's CSC data) and the vectors
q, l, u change. Measured against the uncondensed layout (e and u as variables, the dynamics as
equality rows, constant Hessian, 4P-2 changing constraint values), P=20, M=10, R=(1, 0.2),
S=(0.05, 0.02), eps 1e-3, 100 closed-loop S-curve cycles: 600 vs 1735 OSQP iterations; cold
from standstill on the reference 25 vs 200 (max_iter, "solved inaccurate" -> fallback); p50
step 0.14 vs 0.17 ms.

Warm start: the previous solution's inputs shifted by one step (the last one repeated), and the
constraint duals shifted the same way.

Safety: anything but a solved QP (infeasible, max_iter, time limit, non-finite input) falls back
to the reference's first input clipped to the u and Delta u bounds, and every returned command is
clipped to those bounds as a last guard.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from agv_agent.kinds import TRACKER_KINDS
from agv_agent.robot import RobotParams

_OSQP_SOLVED = 1         # OSQPInfo.status_val of a solved problem
_NO_TIME_LIMIT = 1e10    # OSQP's own "disabled" value


@dataclass(frozen=True)
class MpcParams:
    """Scenario `[tracker]` keys map 1:1 onto these fields."""

    kind: str = "mpc"                        # "mpc" | "none" (send the DWA's (v, w) as is)
    horizon: int = 20                        # P, prediction steps of one control period each
    control_horizon: int = 10                # M, free inputs; held constant after M
    q_weights: tuple[float, float, float] = (10.0, 10.0, 2.0)   # Q: x, y [1/m^2], theta [1/rad^2]
    r_weights: tuple[float, float] = (0.2, 0.05)     # R: dv [s^2/m^2], dw [s^2/rad^2] (eq 24)
    # S: v - v_ref, w - w_ref; 0 disables. With R it sets how much of a DWA speed-up the tracker
    # passes on in one cycle (~85% with these defaults; R = (1, 0.2), S ~ 0 passes ~55%).
    u_ref_weights: tuple[float, float] = (0.5, 0.2)
    max_iter: int = 200                      # OSQP iterations before falling back
    # Wall-clock guard: a step slower than this falls back. 0 disables it (default) because it
    # makes lockstep runs depend on machine load; max_iter already bounds the work (~3 us/iter).
    time_limit_s: float = 0.0                # [s]
    eps_abs: float = 3e-4                    # OSQP tolerances (1e-3 leaves ~5 mm on an S-curve)
    eps_rel: float = 3e-4
    check_termination: int = 5               # OSQP tests convergence every N iterations
    adaptive_rho_interval: int = 25          # OSQP iterations between rho updates (fixed)
    warm_start: bool = True                  # start from the shifted previous solution

    def __post_init__(self):
        if self.kind not in TRACKER_KINDS:
            raise ValueError(f"tracker.kind must be one of {', '.join(TRACKER_KINDS)}, "
                             f"got {self.kind!r}")
        if self.horizon < 1:
            raise ValueError(f"tracker.horizon must be >= 1, got {self.horizon}")
        if not 1 <= self.control_horizon <= self.horizon:
            raise ValueError(
                f"tracker.control_horizon must be in 1..horizon ({self.horizon}), "
                f"got {self.control_horizon}")
        if len(self.q_weights) != 3 or len(self.r_weights) != 2 or len(self.u_ref_weights) != 2:
            raise ValueError("tracker.q_weights needs 3 values, r_weights and u_ref_weights 2")
        if min(self.q_weights) < 0 or min(self.r_weights) < 0 or min(self.u_ref_weights) < 0:
            raise ValueError("tracker weights must be >= 0")
        if self.max_iter < 1 or self.check_termination < 1:
            raise ValueError("tracker.max_iter and tracker.check_termination must be >= 1")


@dataclass
class TrackResult:
    v: float                 # command to send [m/s]
    w: float                 # [rad/s]
    ok: bool                 # the QP was solved and its first input is being sent
    status: str              # OSQP status, or "none" / "late" / "bad input"
    iterations: int
    solve_ms: float          # whole step: update + solve + bookkeeping
    predicted: np.ndarray    # (P, 3) poses of the returned input sequence through eq 8
    fallback: bool           # the command is the clipped reference input, not the QP's


def control_effort(u_history) -> float:
    """Sum over a run of ||Delta u||^2 = sum_k (v_k - v_{k-1})^2 + (w_k - w_{k-1})^2."""
    u = np.asarray(u_history, dtype=float).reshape(-1, 2)
    if len(u) < 2:
        return 0.0
    return float(np.sum(np.diff(u, axis=0) ** 2))


def pad_reference(ref_poses, ref_u, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """First `horizon` rows of the reference; a shorter one is padded by holding its last row."""
    ref_poses = np.asarray(ref_poses, dtype=float).reshape(-1, 3)
    ref_u = np.asarray(ref_u, dtype=float).reshape(-1, 2)
    if len(ref_poses) == 0 or len(ref_u) == 0:
        raise ValueError("empty reference")
    return _hold_rows(ref_poses, horizon), _hold_rows(ref_u, horizon)


def _hold_rows(a: np.ndarray, n: int) -> np.ndarray:
    if len(a) >= n:
        return a[:n]
    return np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)])


def rollout_inputs(pose, u_seq: np.ndarray, dt: float) -> np.ndarray:
    """Eq 8 iterated over a sequence of inputs (P, 2) from pose (3,). Returns (P, 3) poses."""
    th = pose[2] + np.cumsum(u_seq[:, 1]) * dt
    th_prev = np.concatenate(([pose[2]], th[:-1]))
    step = u_seq[:, 0] * dt
    out = np.empty((len(u_seq), 3))
    out[:, 0] = pose[0] + np.cumsum(step * np.cos(th_prev))
    out[:, 1] = pose[1] + np.cumsum(step * np.sin(th_prev))
    out[:, 2] = th
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class MpcTracker:
    """One AGV's MPC. Build once; call step() every control cycle; reset() after a stop."""

    def __init__(self, params: MpcParams, robot: RobotParams, dt: float):
        if dt <= 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.params = params
        self.robot = robot
        self.dt = float(dt)
        P, M = params.horizon, params.control_horizon
        self._P, self._M = P, M
        self._u_min = np.array([robot.v_min, -robot.w_max])
        self._u_max = np.array([robot.v_max, robot.w_max])
        self._du_max = np.array([robot.acc_v, robot.acc_w]) * self.dt     # eq 10 per period
        # Input applied at prediction step k (held after the control horizon).
        self._u_of_step = np.minimum(np.arange(P), M - 1)
        self.stats = {"solves": 0, "fallbacks": 0, "iterations_total": 0}
        self._solver = None
        if params.kind == "mpc":
            self._build()
        self.reset()

    # ---------------------------------------------------------------- set-up (once)
    def _build(self):
        p, P, M = self.params, self._P, self._M
        n = 2 * M
        self._n, self._m = n, 2 * n
        # Step k uses input u_{j(k)}: selection (P, M); lower-triangular sums as cumsums.
        sel = np.zeros((P, M))
        sel[np.arange(P), self._u_of_step] = 1.0
        self._sel = sel
        self._sel_sum = np.cumsum(sel, axis=0)                   # L S: sum_{k<=n} of u_{j(k)}
        self._sel_sum_strict = self._sel_sum - sel               # sum_{k<n}: e_theta,k sees
        q_w = np.asarray(p.q_weights, float)
        r_w = np.asarray(p.r_weights, float)
        s_w = np.asarray(p.u_ref_weights, float)
        self._q_diag = np.tile(q_w, P)                           # Q over e_1..e_P (eq 24)
        # Constant part of the cost in u: R on Delta u_j = u_j - u_{j-1} (u_{-1} = u_prev, eq 24)
        # and S on u_k - u_ref,k at every step (u_{M-1} is used P - M + 1 times).
        hold = np.ones(M)
        hold[-1] = P - M + 1
        w_u = np.zeros((n, n))
        for j in range(M):
            for i in range(2):
                c = 2 * j + i
                w_u[c, c] = (2.0 if j < M - 1 else 1.0) * r_w[i] + hold[j] * s_w[i] + 1e-9
                if j + 1 < M:
                    w_u[c, c + 2] = w_u[c + 2, c] = -r_w[i]
        self._w_u = w_u
        self._q_s = -2.0 * s_w
        self._q_r0 = -2.0 * r_w
        # Hessian pattern: the full upper triangle. OSQP wants CSC upper-triangular; the flat
        # (row * n + col) index of each CSC data entry turns an update into one fancy index.
        triu = sp.csc_matrix(np.triu(np.ones((n, n))))
        cols = np.repeat(np.arange(n), np.diff(triu.indptr))
        self._px_flat = triu.indices.astype(np.int64) * n + cols
        hess = sp.csc_matrix(((2.0 * w_u + np.eye(n)).ravel()[self._px_flat],
                              triu.indices, triu.indptr), shape=(n, n))
        # Constraints (eq 25), constant: u bounds rows, then Delta u rows (row 0 is u_0 itself,
        # bounded by u_prev +- Delta u max; row j is u_j - u_{j-1}).
        amat = sp.vstack([sp.eye(n), sp.eye(n) - sp.eye(n, k=-2)], format="csc")
        self._l = np.concatenate([np.tile(self._u_min, M), np.tile(-self._du_max, M)])
        self._u = np.concatenate([np.tile(self._u_max, M), np.tile(self._du_max, M)])
        self._G = np.zeros((3 * P, n))
        self._G[2::3, 1::2] = self.dt * self._sel_sum            # theta rows, w columns: constant
        # Warm-start shift maps (new index -> old index): u_j <- u_{j+1}, last one repeated.
        x_shift = np.minimum(np.arange(n) + 2, n - 2 + np.arange(n) % 2)
        self._x_shift = x_shift
        self._y_shift = np.concatenate([x_shift, n + x_shift])

        self._solver = osqp.OSQP()
        self._solver.setup(
            hess, np.zeros(n), amat, self._l, self._u, verbose=False,
            warm_starting=p.warm_start, polishing=False,
            max_iter=p.max_iter, eps_abs=p.eps_abs, eps_rel=p.eps_rel,
            check_termination=p.check_termination,
            # OSQP's default (0) picks the rho-update interval from the measured setup time,
            # so the iterates would depend on machine load; a fixed interval keeps lockstep
            # runs reproducible (docs/architecture.md#lockstep).
            adaptive_rho_interval=p.adaptive_rho_interval,
            time_limit=p.time_limit_s if p.time_limit_s > 0 else _NO_TIME_LIMIT)
        self._setup_args = (hess, amat)

    def reset(self):
        """Forget the previous solution (after a stop, a replan from scratch, a teleport).
        OSQP also keeps an adapted step size (rho), so the solver is set up afresh: a reset
        tracker behaves exactly like a new one."""
        self._z_prev = None               # (2M,) inputs of the last solved QP
        self._y_prev = None
        if self._solver is not None and getattr(self, "_used", False):
            self._build()
        self._used = False

    # ---------------------------------------------------------------- per cycle
    def window(self, u_prev) -> tuple[np.ndarray, np.ndarray]:
        """Eq 25 for the command of this cycle: u bounds intersected with u_prev +- Delta u max.
        u_prev is first clipped into the u bounds (the world cannot have applied more), so the
        window is never empty."""
        u_prev = np.clip(u_prev, self._u_min, self._u_max)
        return (np.maximum(self._u_min, u_prev - self._du_max),
                np.minimum(self._u_max, u_prev + self._du_max))

    def step(self, pose, u_prev, ref_poses, ref_u) -> TrackResult:
        """One control cycle. pose (3,), u_prev (2,) the command applied last cycle, ref_poses
        (>=1, 3) desired poses at k+1.., ref_u (>=1, 2) the reference inputs at k.. (sliced or
        padded to the horizon)."""
        t0 = time.perf_counter()
        pose = np.asarray(pose, dtype=float).reshape(3)
        u_prev = np.asarray(u_prev, dtype=float).reshape(2)
        if not np.isfinite(u_prev).all():
            u_prev = np.zeros(2)          # unknown last command: the window around standstill
        lo, hi = self.window(u_prev)
        try:
            ref_poses, ref_u = pad_reference(ref_poses, ref_u, self._P)
            finite = bool(np.isfinite(pose).all() and np.isfinite(ref_poses).all()
                          and np.isfinite(ref_u).all())
        except ValueError:
            finite = False
        if not finite:
            # Without a usable reference or pose, hold still as far as the window allows.
            return self._fallback(pose, lo, hi, np.zeros(2), "bad input", 0, t0)
        if self._solver is None:
            u = np.clip(ref_u[0], lo, hi)
            return TrackResult(float(u[0]), float(u[1]), True, "none", 0,
                               (time.perf_counter() - t0) * 1e3,
                               rollout_inputs(pose, np.repeat(u[None], self._P, 0), self.dt),
                               False)
        self._used = True
        self._update(pose, np.clip(u_prev, self._u_min, self._u_max), ref_poses, ref_u)
        if self.params.warm_start and self._z_prev is not None:
            self._solver.warm_start(x=self._z_prev[self._x_shift],
                                    y=self._y_prev[self._y_shift])
        res = self._solver.solve(raise_error=False)
        info = res.info
        iters = int(info.iter)
        self.stats["solves"] += 1
        self.stats["iterations_total"] += iters
        late = 0 < self.params.time_limit_s < time.perf_counter() - t0
        if info.status_val != _OSQP_SOLVED or late:
            self._z_prev = None           # do not warm start from a bad iterate
            status = "late" if late and info.status_val == _OSQP_SOLVED else str(info.status)
            return self._fallback(pose, lo, hi, ref_u[0], status, iters, t0)
        self._z_prev = res.x.copy()
        self._y_prev = res.y.copy()
        u_seq = self._z_prev.reshape(self._M, 2)[self._u_of_step]
        u_seq[0] = np.clip(u_seq[0], lo, hi)          # last guard against solver tolerance
        return TrackResult(float(u_seq[0, 0]), float(u_seq[0, 1]), True, str(info.status),
                           iters, (time.perf_counter() - t0) * 1e3,
                           rollout_inputs(pose, u_seq, self.dt), False)

    def _update(self, pose, u_prev, ref_poses, ref_u):
        dt, P, M = self.dt, self._P, self._M
        # Linearisation points: the measured pose at k = 0, the reference at k >= 1.
        th = np.concatenate(([pose[2]], ref_poses[:-1, 2]))
        cos_t, sin_t = np.cos(th), np.sin(th)
        v_dt = ref_u[:, 0] * dt
        v_dt[0] = 0.0                                 # e_0 = 0: no theta coupling at k = 0
        a, b = -v_dt * sin_t, v_dt * cos_t            # theta column of A_k - I
        # c_0 = pose - x_ref,1; c_k = x_ref,k - x_ref,k+1 (theta wrapped).
        c = np.empty((P, 3))
        c[0] = pose - ref_poses[0]
        c[1:] = ref_poses[:-1] - ref_poses[1:]
        c[:, 2] = _wrap(c[:, 2])
        # e_theta,n = sum_{k<n} (dt w_j(k) + c_theta,k); e_x,n = sum_{k<n} (a_k e_theta,k +
        # dt cos_k v_j(k) + c_x,k), likewise y: G and h by cumulative sums over k.
        blocks = np.cumsum(np.stack([cos_t[:, None] * self._sel, sin_t[:, None] * self._sel,
                                     a[:, None] * self._sel_sum_strict,
                                     b[:, None] * self._sel_sum_strict]), axis=1) * dt
        G = self._G
        G[0::3, 0::2], G[1::3, 0::2], G[0::3, 1::2], G[1::3, 1::2] = blocks
        e_th = np.cumsum(c[:, 2])
        e_th_before = e_th - c[:, 2]                  # e_theta,k from the constants alone
        h = np.empty((P, 3))
        h[:, 0] = np.cumsum(a * e_th_before + c[:, 0])
        h[:, 1] = np.cumsum(b * e_th_before + c[:, 1])
        h[:, 2] = e_th
        self._h = h.ravel()                           # e at z = 0 (kept for tests)
        # Cost (eq 24 + S term): ||G z + h||_Q^2 + z' W z + linear terms; OSQP's 1/2 z'Pz + q'z.
        gq = G.T * self._q_diag
        hess = 2.0 * (gq @ G + self._w_u)
        u_ref_sum = np.empty((M, 2))
        u_ref_sum[:M - 1] = ref_u[:M - 1]
        u_ref_sum[M - 1] = ref_u[M - 1:].sum(axis=0)
        q_u = self._q_s * u_ref_sum
        q_u[0] += self._q_r0 * u_prev                 # Delta u_0 = u_0 - u_prev
        q = 2.0 * (gq @ self._h) + q_u.ravel()
        n = self._n
        self._l[n:n + 2] = u_prev - self._du_max      # Delta u_0 bounds (eq 25)
        self._u[n:n + 2] = u_prev + self._du_max
        self._solver.update(q=q, l=self._l, u=self._u, Px=hess.ravel()[self._px_flat])

    def _fallback(self, pose, lo, hi, u_ref0, status, iters, t0) -> TrackResult:
        self.stats["fallbacks"] += 1
        u = np.clip(u_ref0, lo, hi)
        pred = rollout_inputs(np.nan_to_num(pose), np.repeat(u[None], self._P, 0), self.dt)
        return TrackResult(float(u[0]), float(u[1]), False, status, iters,
                           (time.perf_counter() - t0) * 1e3, pred, True)
