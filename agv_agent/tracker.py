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
  like the DWA's window), Delta u_0 relative to the command applied last cycle.

QP layout (why uncondensed)
---------------------------
Decision variables z = [e_1 .. e_P (3P), u_0 .. u_{M-1} (2M)], with the dynamics as equality
rows (sparse, "uncondensed"). Written with u (not Delta u) as variables, the Hessian is constant:
Q on every e_k, a tridiagonal R-difference block and the diagonal S block. Per cycle only 4P-2
values of the constraint matrix (the theta-dependent entries of A_k and B_k) and the vectors q, l,
u change; a condensed Delta u formulation would instead change a dense 2M x 2M Hessian every cycle
and cost a P-step matrix product chain in Python to build it. The sparsity pattern is fixed in
__init__; each cycle writes the values through a precomputed index map into the CSC data array
and calls OSQP's update once.

Warm start: the previous solution's inputs are shifted by one step (the last one repeated), rolled
out from the current pose through eq 8 to give a consistent e guess against the new reference; the
duals are shifted the same way.

Safety: anything but a solved QP (infeasible, max_iter, time limit, non-finite input) falls back
to the reference's first input clipped to the u and Delta u bounds, and every returned command is
clipped to those bounds as a last guard.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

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
    r_weights: tuple[float, float] = (1.0, 0.2)      # R: dv [s^2/m^2], dw [s^2/rad^2] (eq 24)
    u_ref_weights: tuple[float, float] = (0.05, 0.02)  # S: v - v_ref, w - w_ref; 0 disables
    max_iter: int = 200                      # OSQP iterations before falling back
    time_limit_s: float = 0.02               # a solve slower than this falls back; 0 disables
    eps_abs: float = 1e-3                    # OSQP tolerances
    eps_rel: float = 1e-3
    check_termination: int = 5               # OSQP tests convergence every N iterations
    warm_start: bool = True                  # start from the shifted previous solution

    def __post_init__(self):
        if self.kind not in ("mpc", "none"):
            raise ValueError(f"tracker.kind must be 'mpc' or 'none', got {self.kind!r}")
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
        p, P, M, dt = self.params, self._P, self._M, self.dt
        ne = 3 * P                       # e_1..e_P
        n = ne + 2 * M                   # + u_0..u_{M-1}
        m = 3 * P + 4 * M                # dynamics, u bounds, Delta u bounds
        self._ne, self._n, self._m = ne, n, m
        ucol = lambda j, i: ne + 2 * j + i          # noqa: E731  column of u_j component i

        # Hessian (constant): cost J = z' W z + ..., OSQP minimises 1/2 z' P z + q' z, P = 2 W.
        q_w = np.asarray(p.q_weights, float)
        r_w = np.asarray(p.r_weights, float)
        s_w = np.asarray(p.u_ref_weights, float)
        hold_count = np.ones(M)
        hold_count[-1] = P - M + 1       # u_{M-1} is used at steps M-1..P-1
        rows, cols, vals = [], [], []
        for k in range(P):
            for i in range(3):
                rows.append(3 * k + i); cols.append(3 * k + i); vals.append(2 * q_w[i])
        for j in range(M):
            diff_count = 2.0 if j < M - 1 else 1.0   # u_j is in Delta u_j and Delta u_{j+1}
            for i in range(2):
                c = ucol(j, i)
                rows.append(c); cols.append(c)
                # tiny ridge keeps P positive definite on u even when every weight is zero
                vals.append(2 * (diff_count * r_w[i] + hold_count[j] * s_w[i]) + 1e-9)
                if j + 1 < M:
                    rows.append(c); cols.append(ucol(j + 1, i)); vals.append(-2 * r_w[i])
        hess = sp.csc_matrix((vals, (rows, cols)), shape=(n, n))
        self._hold_count = hold_count

        # Constraint matrix: build with each entry tagged by its id to learn where it lands in
        # the CSC data array, so per-cycle updates are one fancy-index assignment.
        rows, cols, vals = [], [], []

        def add(r, c, v):
            rows.append(r); cols.append(c); vals.append(v)
            return len(vals) - 1

        id_b_cos, id_b_sin, id_a_x, id_a_y = [], [], [], []
        for k in range(P):
            r0 = 3 * k
            for i in range(3):
                add(r0 + i, r0 + i, 1.0)                       # e_{k+1}
                if k > 0:
                    add(r0 + i, r0 - 3 + i, -1.0)              # -I e_k
            if k > 0:                                          # -(A_k - I): theta column of e_k
                id_a_x.append(add(r0 + 0, r0 - 3 + 2, 0.0))
                id_a_y.append(add(r0 + 1, r0 - 3 + 2, 0.0))
            j = self._u_of_step[k]                             # -B_k u_j
            id_b_cos.append(add(r0 + 0, ucol(j, 0), -dt))
            id_b_sin.append(add(r0 + 1, ucol(j, 0), 0.0))
            add(r0 + 2, ucol(j, 1), -dt)
        r_u = 3 * P                                            # u bounds rows
        for j in range(M):
            for i in range(2):
                add(r_u + 2 * j + i, ucol(j, i), 1.0)
        r_du = r_u + 2 * M                                     # Delta u rows
        for j in range(M):
            for i in range(2):
                add(r_du + 2 * j + i, ucol(j, i), 1.0)
                if j > 0:
                    add(r_du + 2 * j + i, ucol(j - 1, i), -1.0)
        nnz = len(vals)
        tags = sp.csc_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=(m, n))
        if tags.nnz != nnz:
            raise AssertionError("duplicate entries in the MPC constraint pattern")
        pos_of_id = np.empty(nnz, dtype=np.int64)
        pos_of_id[tags.data.astype(np.int64) - 1] = np.arange(nnz)
        self._ax = np.asarray(vals, float)[tags.data.astype(np.int64) - 1]
        self._ax_var = pos_of_id[np.concatenate([id_b_cos, id_b_sin, id_a_x, id_a_y])
                                 .astype(np.int64)]
        amat = sp.csc_matrix((self._ax.copy(), tags.indices.copy(), tags.indptr.copy()),
                             shape=(m, n))

        # Vectors: only the slices written per cycle change.
        self._q = np.zeros(n)
        self._l = np.zeros(m)
        self._u = np.zeros(m)
        self._l[r_u:r_du] = np.tile(self._u_min, M)
        self._u[r_u:r_du] = np.tile(self._u_max, M)
        self._l[r_du:] = np.tile(-self._du_max, M)
        self._u[r_du:] = np.tile(self._du_max, M)
        self._r_u, self._r_du = r_u, r_du
        # Precomputed pieces of q: q_u = -2 S (sum of u_ref over the steps using u_j).
        self._q_s = -2.0 * s_w
        self._q_r0 = -2.0 * r_w

        # Warm-start shift maps: new index -> old index.
        x_shift = np.arange(n)
        x_shift[:ne] = np.minimum(np.arange(ne) + 3, ne - 3 + np.arange(ne) % 3)
        x_shift[ne:] = ne + np.minimum(np.arange(2 * M) + 2, 2 * M - 2 + np.arange(2 * M) % 2)
        y_shift = np.arange(m)
        y_shift[:ne] = x_shift[:ne]
        y_shift[r_u:r_du] = r_u + x_shift[ne:] - ne
        y_shift[r_du:] = r_du + x_shift[ne:] - ne
        self._y_shift = y_shift

        self._solver = osqp.OSQP()
        self._solver.setup(
            hess, self._q, amat, self._l, self._u, verbose=False,
            warm_starting=p.warm_start, polishing=False,
            max_iter=p.max_iter, eps_abs=p.eps_abs, eps_rel=p.eps_rel,
            check_termination=p.check_termination,
            time_limit=p.time_limit_s if p.time_limit_s > 0 else _NO_TIME_LIMIT)

    def reset(self):
        """Forget the previous solution (after a stop, a replan from scratch, a teleport)."""
        self._u_prev_sol = None           # (M, 2) inputs of the last solved QP
        self._y_prev = None
        if self._solver is not None:
            self._solver.warm_start(x=np.zeros(self._n), y=np.zeros(self._m))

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
        pose = np.asarray(pose, dtype=float)
        u_prev = np.asarray(u_prev, dtype=float)
        lo, hi = self.window(np.nan_to_num(u_prev))
        try:
            ref_poses, ref_u = pad_reference(ref_poses, ref_u, self._P)
            finite = bool(np.isfinite(pose).all() and np.isfinite(u_prev).all()
                          and np.isfinite(ref_poses).all() and np.isfinite(ref_u).all())
        except ValueError:
            finite = False
        if not finite:
            return self._fallback(pose, lo, hi, np.zeros(2), "bad input", 0, t0)
        if self._solver is None:
            u = np.clip(ref_u[0], lo, hi)
            return TrackResult(float(u[0]), float(u[1]), True, "none", 0,
                               (time.perf_counter() - t0) * 1e3,
                               rollout_inputs(pose, np.repeat(u[None], self._P, 0), self.dt),
                               False)
        u_prev_c = np.clip(u_prev, self._u_min, self._u_max)
        self._update(pose, u_prev_c, ref_poses, ref_u)
        if self.params.warm_start and self._u_prev_sol is not None:
            self._warm_start(pose, ref_poses)
        res = self._solver.solve(raise_error=False)
        info = res.info
        iters = int(info.iter)
        self.stats["solves"] += 1
        self.stats["iterations_total"] += iters
        elapsed = time.perf_counter() - t0
        late = 0 < self.params.time_limit_s < elapsed
        if info.status_val != _OSQP_SOLVED or late:
            self._u_prev_sol = None       # do not warm start from a bad iterate
            status = "late" if late and info.status_val == _OSQP_SOLVED else str(info.status)
            return self._fallback(pose, lo, hi, ref_u[0], status, iters, t0)
        z = res.x
        u_sol = z[self._ne:].reshape(self._M, 2).copy()
        self._u_prev_sol = u_sol
        self._y_prev = res.y.copy()
        u_seq = u_sol[self._u_of_step]
        u_seq[0] = np.clip(u_seq[0], lo, hi)          # last guard against solver tolerance
        return TrackResult(float(u_seq[0, 0]), float(u_seq[0, 1]), True, str(info.status),
                           iters, (time.perf_counter() - t0) * 1e3,
                           rollout_inputs(pose, u_seq, self.dt), False)

    def _update(self, pose, u_prev, ref_poses, ref_u):
        dt, ne, M = self.dt, self._ne, self._M
        # Linearisation points: the measured pose at k = 0, the reference at k >= 1.
        th = np.concatenate(([pose[2]], ref_poses[:-1, 2]))
        cos_t, sin_t = np.cos(th), np.sin(th)
        v_dt = ref_u[1:, 0] * dt
        self._ax[self._ax_var] = np.concatenate(
            [-cos_t * dt, -sin_t * dt, v_dt * sin_t[1:], -v_dt * cos_t[1:]])
        # Equality rows: c_0 = pose - x_ref,1; c_k = x_ref,k - x_ref,k+1 (theta wrapped).
        c = np.empty((self._P, 3))
        c[0] = pose - ref_poses[0]
        c[1:] = ref_poses[:-1] - ref_poses[1:]
        c[:, 2] = _wrap(c[:, 2])
        c = c.ravel()
        self._l[:ne] = c
        self._u[:ne] = c
        lo_du = np.maximum(self._u_min, u_prev - self._du_max) - u_prev   # Delta u_0 (eq 25)
        hi_du = np.minimum(self._u_max, u_prev + self._du_max) - u_prev
        self._l[self._r_du:self._r_du + 2] = u_prev + lo_du
        self._u[self._r_du:self._r_du + 2] = u_prev + hi_du
        # q: Delta u_0 = u_0 - u_prev gives -2 R u_prev; input tracking gives -2 S sum u_ref.
        u_ref_sum = np.empty((M, 2))
        u_ref_sum[:M - 1] = ref_u[:M - 1]
        u_ref_sum[M - 1] = ref_u[M - 1:].sum(axis=0)
        q_u = self._q_s * u_ref_sum
        q_u[0] += self._q_r0 * u_prev
        self._q[ne:] = q_u.ravel()
        self._solver.update(q=self._q, l=self._l, u=self._u, Ax=self._ax)

    def _warm_start(self, pose, ref_poses):
        u_sol = self._u_prev_sol
        u_shift = np.concatenate([u_sol[1:], u_sol[-1:]])
        e = rollout_inputs(pose, u_shift[self._u_of_step], self.dt) - ref_poses
        e[:, 2] = _wrap(e[:, 2])
        x = np.concatenate([e.ravel(), u_shift.ravel()])
        self._solver.warm_start(x=x, y=self._y_prev[self._y_shift])

    def _fallback(self, pose, lo, hi, u_ref0, status, iters, t0) -> TrackResult:
        self.stats["fallbacks"] += 1
        u = np.clip(u_ref0, lo, hi)
        pred = rollout_inputs(np.nan_to_num(pose), np.repeat(u[None], self._P, 0), self.dt)
        return TrackResult(float(u[0]), float(u[1]), False, status, iters,
                           (time.perf_counter() - t0) * 1e3, pred, True)
