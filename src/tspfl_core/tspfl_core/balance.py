"""Joint-torque feedback along a plan that ends upright, and balancing there
(plain numpy, no rclpy: the controller node and the planner both use it).

At the straight upright pose the (theta_com, r_com) task Jacobian loses
rank (J_radius vanishes wherever r_com is maximal), so task-space PFL cannot
be the law that arrives at the upright and stays there. A plan refined to
the upright equilibrium at rest is tracked instead with a time-varying LQR
that acts on the actuated torques directly, and after its end the upright
is held with the infinite-horizon LQR of the equilibrium:

    along the plan   tau = tau_d - K_k [q - q_d; q' - q_d']   (k: period)
    after its end    tau = -K [q - q*; q']

Both are discrete: the plant they are designed for is the *period map*,
x = (q, q') -> x after one control period of the simulator's own physics
(RK4 at the physics step, ``tspfl_core.chain``) with the actuated torque u
held, linearized by central differences:

    dx_(k+1) = A_k dx_k + B_k du_k,   cost sum dx' Q dx + du' R du,
    Q = diag(q_weight, dq_weight),    R = torque_weight I   (per period)

The hold gain solves the discrete algebraic Riccati equation at the upright
(:func:`upright_hold_gain`), the plan's gains the backward Riccati
recursion along the plan with the hold's cost-to-go S as the terminal cost
(:func:`joint_tvlqr`), so the last gains of the plan blend into the hold.

Every torque is clipped to the limits; passive joints get exactly 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numba
import numpy as np

from tspfl_core.chain import (ChainParams, chain_params, rk4_step_into,
                              rk4_steps)
from tspfl_core.dynamics import check_state
from tspfl_core.model import Robot
from tspfl_core.simulator import period_steps
from tspfl_core.task_space import TaskSpace, frozen_instance, make_task_space
from tspfl_core.tracked_plan import FEEDBACK_JOINT_TORQUE
from tspfl_core.tracking import (Reference, ReferenceTrajectory,
                                 TrackingOutput, feedback_gain_count)

#: central-difference step of the period map (rad, rad/s, N m)
EPS = 1e-6
#: states linearized per batch
_CHUNK = 400
#: how far (rad) a hold position may be from an upright equilibrium
UPRIGHT_TOLERANCE = 0.1


# --- the period map ------------------------------------------------------------

def _params(robot) -> ChainParams:
    return robot if isinstance(robot, ChainParams) else chain_params(robot)


def _period_map(p: ChainParams, q, dq, tau, physics_step: float,
                steps: int):
    """(q, dq) (B, n) after ``steps`` RK4 steps of ``physics_step`` s from
    each row, tau held: the planner's batch RK4 (``kernels.simulate_batch``,
    parallel, the same ``chain.rk4_step_into`` as the simulator) where the
    planner is installed, else ``chain.rk4_steps`` row by row."""
    try:
        from tspfl_core import kernels
    except ImportError:             # the controller alone: one at a time
        out = [rk4_steps(p, q[i], dq[i], tau[i], physics_step, steps)
               for i in range(q.shape[0])]
        return (np.array([o[0] for o in out]),
                np.array([o[1] for o in out]))
    free = np.full(p.n, np.inf)
    qo, dqo, _, _, _ = kernels.simulate_batch(
        p, q, dq, tau, duration=physics_step * steps, substep=physics_step,
        integrator='rk4', lower=-free, upper=free)
    return qo, dqo


def period_map_jacobians_batch(robot, q, dq, tau, period: float,
                               physics_step: float):
    """(A (k, 2n, 2n), B (k, 2n, l)) of the period map at k states q, dq
    (k, n) with torques tau (k, n) held (their actuated entries are the
    inputs u; l actuated joints in the robot's order). ``robot``: a Robot
    or its ChainParams."""
    p = _params(robot)
    steps = period_steps(physics_step, period,
                         names=('physics_step', 'period'))
    q = np.atleast_2d(np.asarray(q, dtype=float))
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    n = p.n
    act = p.actuated
    count, l = q.shape[0], act.size
    if q.shape != (count, n) or dq.shape != (count, n) or \
            tau.shape != (count, n):
        raise ValueError(f'q, dq, tau: need ({count}, {n}) each, got '
                         f'{q.shape}, {dq.shape}, {tau.shape}')
    A = np.empty((count, 2 * n, 2 * n))
    B = np.empty((count, 2 * n, l))
    width = 1 + 4 * n + 2 * l
    for start in range(0, count, _CHUNK):
        part = slice(start, min(start + _CHUNK, count))
        c = part.stop - part.start
        x0 = np.hstack([q[part], dq[part]])
        X = np.repeat(x0[:, None], width, 1)
        U = np.repeat(tau[part][:, None], width, 1)
        for i in range(2 * n):
            X[:, 1 + 2 * i, i] += EPS
            X[:, 2 + 2 * i, i] -= EPS
        for j, a in enumerate(act):
            U[:, 1 + 4 * n + 2 * j, a] += EPS
            U[:, 2 + 4 * n + 2 * j, a] -= EPS
        X = X.reshape(-1, 2 * n)
        qo, dqo = _period_map(p, X[:, :n], X[:, n:], U.reshape(-1, n),
                              physics_step, steps)
        out = np.hstack([qo, dqo]).reshape(c, width, 2 * n)
        plus, minus = out[:, 1:1 + 4 * n:2], out[:, 2:1 + 4 * n:2]
        A[part] = np.swapaxes((plus - minus) / (2 * EPS), 1, 2)
        plus, minus = out[:, 1 + 4 * n::2], out[:, 2 + 4 * n::2]
        B[part] = np.swapaxes((plus - minus) / (2 * EPS), 1, 2)
    return A, B


def period_map_jacobians(robot, q, dq, tau, period: float,
                         physics_step: float):
    """(A (2n, 2n), B (2n, l)): the linearization of x = (q, q') -> x after
    ``period`` s of RK4 at ``physics_step`` s with the torque tau (n,) held
    (``tspfl_core.chain.rk4_steps``, the simulator's physics), by central
    differences; B's columns are the actuated joints in the robot's
    order."""
    A, B = period_map_jacobians_batch(robot, np.asarray(q)[None],
                                      np.asarray(dq)[None],
                                      np.asarray(tau)[None], period,
                                      physics_step)
    return A[0], B[0]


def _weights(n: int, l: int, q_weight, dq_weight, torque_weight):
    for name, x in (('q_weight', q_weight), ('dq_weight', dq_weight),
                    ('torque_weight', torque_weight)):
        if not (isinstance(x, (int, float)) and math.isfinite(x) and x >= 0):
            raise ValueError(f'{name}: must be finite and >= 0, got {x!r}')
    if q_weight + dq_weight <= 0:
        raise ValueError('q_weight, dq_weight: at least one must be > 0')
    if torque_weight <= 0:
        raise ValueError(f'torque_weight: must be > 0, got {torque_weight}')
    Q = np.diag([float(q_weight)] * n + [float(dq_weight)] * n)
    R = float(torque_weight) * np.eye(l)
    return Q, R


# --- the hold at the upright -----------------------------------------------------

def upright_equilibrium(robot, q_star, tolerance: float = UPRIGHT_TOLERANCE):
    """The upright straight equilibrium nearest ``q_star`` (n,) relative
    angles: q[0] = pi + 2 pi k0, q[i >= 1] = 2 pi k_i, on q_star's own 2 pi
    branches. Refuses (ValueError naming ``hold_position``) a q_star farther
    than ``tolerance`` rad from every such pose, or of the wrong size."""
    n = _params(robot).n
    q = np.asarray(q_star, dtype=float).reshape(-1)
    if q.size != n or not np.all(np.isfinite(q)):
        raise ValueError(f'hold_position: need {n} finite angles, got '
                         f'{q.tolist()}')
    offset = np.zeros(n)
    offset[0] = math.pi
    k = np.round((q - offset) / (2 * math.pi))
    exact = offset + 2 * math.pi * k
    off = float(np.max(np.abs(q - exact)))
    if off > tolerance:
        raise ValueError(f'hold_position: {q.tolist()} is {off:.3g} rad from '
                         f'the upright straight pose (more than '
                         f'{tolerance:g} rad)')
    return exact


def dare(A, B, Q, R, *, tolerance: float = 1e-10,
         max_iterations: int = 200) -> np.ndarray:
    """S of the discrete algebraic Riccati equation S = Q + A' S A - A' S B
    (R + B' S B)^-1 B' S A, numpy only: the structured doubling algorithm
    (quadratic convergence: each iteration doubles the horizon), until the
    relative change of S is below ``tolerance``, then checked by one
    Riccati step. Raises ValueError if it does not converge within
    ``max_iterations`` (e.g. (A, B) not stabilizable)."""
    s = A.shape[0]
    I = np.eye(s)
    Ak = A.copy()
    G = B @ np.linalg.solve(R, B.T)
    H = Q.copy()
    for it in range(max_iterations):
        with np.errstate(over='ignore', invalid='ignore'):
            W = np.linalg.solve(I + G @ H, np.hstack([Ak, G]))
            WA, WG = W[:, :s], W[:, s:]
            H_new = H + Ak.T @ H @ WA
            G = G + Ak @ WG @ Ak.T
            Ak = Ak @ WA
        H_new = 0.5 * (H_new + H_new.T)
        G = 0.5 * (G + G.T)
        if not np.all(np.isfinite(H_new)):
            break
        change = np.max(np.abs(H_new - H)) / max(np.max(np.abs(H_new)),
                                                 1e-300)
        H = H_new
        if change < tolerance:
            # the residual of one Riccati step from H
            SB = H @ B
            K = np.linalg.solve(R + B.T @ SB, SB.T @ A)
            S1 = Q + A.T @ H @ (A - B @ K)
            residual = np.max(np.abs(S1 - H)) / np.max(np.abs(H))
            if residual < 1e-6:
                return H
            raise ValueError(f'dare: the doubling converged to a matrix '
                             f'that is not a Riccati solution (relative '
                             f'residual {residual:.2e})')
    raise ValueError(f'dare: the Riccati iteration did not converge to '
                     f'{tolerance:g} relative in {max_iterations} doubling '
                     f'iterations (is (A, B) stabilizable?)')


def upright_hold_gain(robot, q_star, period: float, physics_step: float,
                      q_weight: float = 10.0, dq_weight: float = 1.0,
                      torque_weight: float = 1.0
                      ) -> Tuple[np.ndarray, np.ndarray]:
    """(K (l, 2n), S (2n, 2n)): the infinite-horizon discrete LQR of the
    upright straight equilibrium nearest ``q_star`` (relative angles, see
    :func:`upright_equilibrium`) for the period map (``period`` s of RK4 at
    ``physics_step`` s, torque held), u = -K [q - q*; q'], and its
    cost-to-go x' S x. Costs per period: Q = diag(q_weight (n), dq_weight
    (n)), R = torque_weight I. Raises ValueError if the Riccati equation has
    no stabilizing solution."""
    p = _params(robot)
    n, l = p.n, p.actuated.size
    if l == 0:
        raise ValueError('upright_hold_gain: the robot has no actuated joint')
    Q, R = _weights(n, l, q_weight, dq_weight, torque_weight)
    q_eq = upright_equilibrium(p, q_star)
    A, B = period_map_jacobians(p, q_eq, np.zeros(n), np.zeros(n), period,
                                physics_step)
    S = dare(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    rho = float(np.max(np.abs(np.linalg.eigvals(A - B @ K))))
    if not rho < 1.0:
        raise ValueError(f'upright_hold_gain: the closed loop is not stable '
                         f'(spectral radius {rho:.6f})')
    return K, S


# --- the time-varying LQR along a plan --------------------------------------------

def lqr_gains(A, B, Q, R, terminal=None, check=None) -> np.ndarray:
    """Finite-horizon discrete LQR: K (k, m, s) for x_(i+1) = A_i x_i +
    B_i u_i, u_i = -K_i x_i, minimizing sum x' Q x + u' R_i u with the
    terminal cost x' terminal x (default Q; A (k, s, s), B (k, s, m),
    R (k, m, m)), by the backward Riccati recursion. ``check()``, when
    given, is called every 200 steps (it may raise to stop the design)."""
    S = Q.copy() if terminal is None else np.array(terminal, dtype=float)
    K = np.empty((A.shape[0], B.shape[2], A.shape[1]))
    for k in range(A.shape[0] - 1, -1, -1):
        if check is not None and k % 200 == 0:
            check()
        Ak, Bk = A[k], B[k]
        SB = S @ Bk
        K[k] = np.linalg.solve(R[k] + Bk.T @ SB, SB.T @ Ak)
        S = Q + Ak.T @ S @ (Ak - Bk @ K[k])
        S = 0.5 * (S + S.T)
    return K


def joint_tvlqr(robot, traj: ReferenceTrajectory, period: float,
                physics_step: float, terminal_S, q_weight: float = 10.0,
                dq_weight: float = 1.0, torque_weight: float = 1.0
                ) -> np.ndarray:
    """K (k, l, 2n), k = feedback_gain_count(traj.duration, period): the
    finite-horizon discrete LQR on the actuated torques along the plan, gain
    i held from i * period s: tau = tau_d - K_i [q - q_d; q' - q_d']. A_i,
    B_i linearize the period map at the plan's state at i * period with its
    torque there held; the terminal cost is x' terminal_S x (the hold's
    cost-to-go from :func:`upright_hold_gain`, so the plan hands over to the
    hold smoothly); per-period costs as in :func:`upright_hold_gain`."""
    p = _params(robot)
    n, l = p.n, p.actuated.size
    Q, R = _weights(n, l, q_weight, dq_weight, torque_weight)
    S = np.asarray(terminal_S, dtype=float)
    if S.shape != (2 * n, 2 * n) or not np.all(np.isfinite(S)):
        raise ValueError(f'terminal_S: need a finite ({2 * n}, {2 * n}) '
                         f'matrix, got shape {S.shape}')
    count = feedback_gain_count(traj.duration, period)
    refs = [traj.at(i * period) for i in range(count)]
    q = np.array([r.q for r in refs])
    dq = np.array([r.dq for r in refs])
    tau = np.array([r.tau for r in refs])
    A, B = period_map_jacobians_batch(p, q, dq, tau, period, physics_step)
    return lqr_gains(A, B, Q, np.repeat(R[None], count, 0),
                     terminal=0.5 * (S + S.T))


# --- the hold's basin of attraction -------------------------------------------------

def lyapunov_matrix(A_cl, Q) -> np.ndarray:
    """P with A_cl' P A_cl - P = -Q (discrete Lyapunov equation, solved as
    one linear system; A_cl must be stable): x' P x decreases along the
    closed loop x+ = A_cl x by x' Q x per period."""
    s = A_cl.shape[0]
    M = np.kron(A_cl.T, A_cl.T) - np.eye(s * s)
    P = np.linalg.solve(M, -np.asarray(Q, dtype=float).reshape(-1))
    P = P.reshape(s, s)
    return 0.5 * (P + P.T)


@numba.njit(cache=True, nogil=True)
def _hold_rollout(q, dq, position, gain, limits, act, dt, substeps, periods,
                  inertia, beta, ggamma, P, level):
    """The clipped hold law from (q, dq) on the chain, one control period
    (``substeps`` RK4 steps of ``dt``) at a time: the number of periods
    until x' P x <= level (x = [q - position; q']), or -1 if that does not
    happen within ``periods`` (or the state stops being finite)."""
    n = q.shape[0]
    width = 2 * n
    q = q.copy()
    dq = dq.copy()
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    qt, vt, sn, cs, rhs = (np.empty(n), np.empty(n), np.empty(n),
                           np.empty(n), np.empty(n))
    L = np.empty((n, n))
    tau = np.zeros(n)
    dx = np.empty(width)
    for k in range(periods + 1):
        for i in range(n):
            dx[i] = q[i] - position[i]
            dx[n + i] = dq[i]
        v = 0.0
        for i in range(width):
            for j in range(width):
                v += dx[i] * P[i, j] * dx[j]
        if not np.isfinite(v):
            return -1
        if v <= level:
            return k
        if k == periods:
            break
        for a in range(act.shape[0]):
            u = 0.0
            for j in range(width):
                u -= gain[a, j] * dx[j]
            lim = limits[a]
            tau[act[a]] = min(max(u, -lim), lim)
        for _ in range(substeps):
            rk4_step_into(q, dq, tau, dt, inertia, beta, ggamma, k1, k2, k3,
                          k4, qt, vt, sn, cs, L, rhs)
    return -1


class HoldBasin:
    """Whether the hold law ``tau = -gain [q - position; q']`` (clipped to
    the torque limits) still brings the chain back to the upright
    ``position`` from a state: a test of the basin of attraction itself,
    by simulation, at run time.

    Near the upright the loop is linear: P solves its discrete Lyapunov
    equation (the linearized period map; Q = the hold's own state cost
    diag(q_weight, dq_weight) plus K' R K, so x' P x is the LQR's
    cost-to-go), and inside the level ``linear_level`` at which the linear
    law first reaches a torque limit, ``fraction`` of it, a state is in
    the basin without further ado. Outside it, the clipped law is
    simulated on the model (RK4 at the physics step) for up to
    ``horizon`` s: the state is in the basin when that brings it back
    inside the linear level. The model is the controller's own (it does
    not know the plant's errors), so the test is that of the basin the
    controller believes in; a state it calls outside may still come back
    on the real robot and vice versa."""

    def __init__(self, robot, position, gain, period: float,
                 physics_step: float, *, horizon: float = 1.5,
                 fraction: float = 0.5, q_weight: float = 10.0,
                 dq_weight: float = 1.0, torque_weight: float = 1.0):
        p = _params(robot)
        n = p.n
        self.chain = p
        self.position = np.asarray(position, dtype=float)
        self.gain = np.asarray(gain, dtype=float)
        A, B = period_map_jacobians(p, self.position, np.zeros(n),
                                    np.zeros(n), period, physics_step)
        Q, R = _weights(n, p.actuated.size, q_weight, dq_weight,
                        torque_weight)
        K = self.gain
        rho = float(np.max(np.abs(np.linalg.eigvals(A - B @ K))))
        if not rho < 1.0:
            raise ValueError(f'hold basin: the hold gain does not stabilize '
                             f'the upright (spectral radius {rho:.6f})')
        self.P = lyapunov_matrix(A - B @ K, Q + K.T @ R @ K)
        Pinv = np.linalg.inv(self.P)
        limits = np.asarray(p.torque_limits, dtype=float)
        self.linear_level = fraction * min(
            float(limits[a] ** 2 / (K[a] @ Pinv @ K[a]))
            for a in range(p.actuated.size))
        self.limits = limits
        self.act = np.asarray(p.actuated, dtype=np.int64)
        self.physics_step = float(physics_step)
        self.substeps = period_steps(physics_step, period,
                                     names=('physics_step', 'period'))
        self.periods = int(round(horizon / period))
        self.contains(self.position, np.zeros(n), simulate=True)  # compiled

    def value(self, q, dq) -> float:
        """x' P x / linear_level: <= 1 in the linear region."""
        dx = np.concatenate((np.asarray(q, float) - self.position,
                             np.asarray(dq, float)))
        return float(dx @ self.P @ dx) / self.linear_level

    def contains(self, q, dq, simulate: bool = False) -> bool:
        """In the basin (``simulate``: by simulation even inside the linear
        region)."""
        if self.value(q, dq) <= 1.0 and not simulate:
            return True
        p = self.chain
        return _hold_rollout(
            np.asarray(q, float), np.asarray(dq, float), self.position,
            self.gain, self.limits, self.act, self.physics_step,
            self.substeps, self.periods, p.inertia, p.beta, p.ggamma,
            self.P, self.linear_level) >= 0


# --- the laws --------------------------------------------------------------------

def _check_gain(K, l: int, n: int, name: str) -> np.ndarray:
    K = np.asarray(K, dtype=float)
    if K.shape != (l, 2 * n):
        raise ValueError(f'{name}: need shape ({l}, {2 * n}), got '
                         f'{K.shape}')
    if not np.all(np.isfinite(K)):
        raise ValueError(f'{name}: holds NaN or inf')
    return K


class _Output:
    """The torque and the task-space report of the joint-torque laws."""

    def __init__(self, robot: Robot, task: Optional[TaskSpace]):
        self.robot = robot
        self.task = task if task is not None else make_task_space('com_polar')
        self.act = (slice(robot.passive.size, None) if robot.passive_leading
                    else robot.actuated)
        self.limits = robot.torque_limits[self.act]
        p = getattr(self.task, 'dim', None)
        self.p = p if isinstance(p, int) else 2

    def make(self, q, dq, tau_a, y_ref, plan_feedback: bool):
        robot = self.robot
        n = robot.n
        sat = np.abs(tau_a) > self.limits
        tau, tau_unclipped = np.zeros(n), np.zeros(n)
        tau[self.act] = np.clip(tau_a, -self.limits, self.limits)
        tau_unclipped[self.act] = tau_a
        saturated = np.zeros(n, dtype=bool)
        saturated[self.act] = sat
        try:
            ts = self.task.compute(robot, q, dq)
            y, dy = ts.y, ts.dy
        except ValueError:              # e.g. the COM at the pivot
            y = dy = np.full(self.p, np.nan)
        if y_ref is not None and np.shape(y_ref) == np.shape(y):
            err = np.asarray(y_ref, dtype=float) - y
            periodic = np.array(getattr(self.task, 'periodic', ()),
                                dtype=bool)
            if periodic.size == err.size:
                err = np.where(periodic,
                               np.pi - np.mod(np.pi - err, 2.0 * np.pi), err)
        else:
            err = np.zeros_like(y)
        return frozen_instance(
            TrackingOutput, tau=tau, tau_unclipped=tau_unclipped,
            v=np.zeros_like(y), y=y, dy=dy, error=err, saturated=saturated,
            sigma_min=math.inf, rank_ok=True, plan_feedback=plan_feedback)


class TorqueFeedbackLaw:
    """Tracking a plan with joint-torque feedback gains: ``law(q, dq, ref)``
    -> a TrackingOutput with tau_actuated = ref.tau_actuated - ref.K [q -
    ref.q; q' - ref.q'], ref.K (l, 2n) the plan's gain of the period,
    clipped to the limits, passive torque exactly 0. Where ref.K is None
    (after the plan's end) ``fallback_gain`` (l, 2n) is used, or none (the
    planned torque alone). y, y' and the error are reported in ``task``
    (default com_polar: theta_com, r_com); v is zero, sigma_min inf and
    rank_ok True (no Jbar is involved). Raises ValueError for a non-finite
    or wrongly sized state or reference (as TrackingLaw does)."""

    def __init__(self, robot: Robot, task: Optional[TaskSpace] = None, *,
                 fallback_gain=None):
        self.robot = robot
        self._out = _Output(robot, task)
        self.task = self._out.task
        l, n = robot.actuated.size, robot.n
        self.fallback_gain = (None if fallback_gain is None else
                              _check_gain(fallback_gain, l, n,
                                          'fallback_gain'))

    def __call__(self, q, dq, ref: Reference) -> TrackingOutput:
        robot = self.robot
        q, dq = check_state(robot, q, dq)
        n, l = robot.n, robot.actuated.size
        rq, rdq, rtau = check_state(robot, ref.q, ref.dq, ref.tau)
        act = self._out.act
        K = ref.K if ref.K is not None else self.fallback_gain
        tau_a = rtau[act].copy()
        if K is not None:
            K = np.asarray(K, dtype=float)
            if K.shape != (l, 2 * n):
                raise ValueError(f'ref.K: need a joint-torque gain of shape '
                                 f'({l}, {2 * n}), got {K.shape}')
            tau_a = tau_a - K @ np.concatenate((q - rq, dq - rdq))
        if not np.all(np.isfinite(tau_a)):
            raise ValueError('ref: non-finite torque from the reference or '
                             'its gain')
        return self._out.make(q, dq, tau_a, ref.y, ref.K is not None)


class HoldLaw:
    """Balancing at an equilibrium with a constant gain: ``law(q, dq)`` ->
    (output, inside, deviation): tau_actuated = -gain [q - position; q'],
    clipped, passive torque exactly 0; deviation = max(|q - position|,
    |q'|) (rad, rad/s), inside = deviation <= region. ``output`` is a
    TrackingOutput as TorqueFeedbackLaw's (y_desired: the task coordinates
    of the position). Refuses (ValueError naming the argument) a malformed
    position, gain or region."""

    def __init__(self, robot: Robot, position, gain, region: float,
                 task: Optional[TaskSpace] = None):
        n, l = robot.n, robot.actuated.size
        pos = np.asarray(position, dtype=float)
        if pos.shape != (n,) or not np.all(np.isfinite(pos)):
            raise ValueError(f'position: need {n} finite angles, got '
                             f'{np.ravel(pos).tolist()}')
        self.gain = _check_gain(gain, l, n, 'gain')
        if not (isinstance(region, (int, float)) and math.isfinite(region)
                and region > 0):
            raise ValueError(f'region: must be finite and > 0, got '
                             f'{region!r}')
        self.robot, self.position, self.region = robot, pos, float(region)
        self._out = _Output(robot, task)
        self.task = self._out.task
        try:
            self.y_position = self.task.compute(robot, pos, np.zeros(n)).y
        except ValueError:
            self.y_position = None
        self.reference = Reference(
            y=(self.y_position if self.y_position is not None
               else np.full(self._out.p, np.nan)),
            dy=np.zeros(self._out.p), ddy=np.zeros(self._out.p), q=pos,
            dq=np.zeros(n), ddq=np.zeros(n), tau=np.zeros(n))

    def __call__(self, q, dq):
        q, dq = check_state(self.robot, q, dq)
        dx = np.concatenate((q - self.position, dq))
        tau_a = -(self.gain @ dx)
        deviation = float(np.max(np.abs(dx)))
        out = self._out.make(q, dq, tau_a, self.y_position, True)
        return out, deviation <= self.region, deviation


# --- which law runs when: the controller's plan logic -------------------------------

#: s of plan time: outside the linear region the basin is simulated at most
#: this often (each test simulates up to HoldBasin's horizon)
BASIN_CHECK_PERIOD = 0.01

TRACKING = 'tracking'           # along the plan
HOLDING = 'holding'             # after a plan without a hold: its last pose
BALANCING = 'balancing'         # after a plan with a hold: the hold law
LEFT_REGION = 'left the hold region'   # latched until another plan


@dataclass(frozen=True)
class PlanStep:
    """One control step of :class:`PlanLaws`: the phase, the law's output
    and the reference it tracked (None once the hold's region was left),
    and the hold's deviation (rad, rad/s; nan outside the hold)."""
    phase: str
    out: Optional[TrackingOutput]
    ref: Optional[Reference]
    deviation: float = math.nan


class PlanLaws:
    """The laws of one tracked plan (``tracked_plan.TrackedPlan``) and when
    each runs, for the controller node (plain, no rclpy):

    - along the plan (t <= duration): task-space PFL (``TrackingLaw`` with
      ``gains``) for FEEDBACK_TASK_ACCELERATION plans, joint-torque feedback
      (:class:`TorqueFeedbackLaw` with the plan's gains) for
      FEEDBACK_JOINT_TORQUE plans;
    - after it, with a hold: BALANCING with :class:`HoldLaw` for as long as
      the state stays in the hold's region: the plan's box (every |q_i -
      q*_i| and |q_i'| within ``hold.region``) or, given a ``basin``
      (:class:`HoldBasin`), the hold law's basin of attraction. The chain
      leaves only after ``dwell`` s (plan time)
      outside without a break, never on one sample: the step that
      decides returns LEFT_REGION, and so does every later one until the
      plan is replaced (latched), still with the hold's output (which the
      controller may keep applying while it re-plans);
    - after it, without a hold: HOLDING, the same law on the plan's last
      pose at rest (a joint-torque plan with its last gain).

    ``step`` raises ValueError where the law does (a non-finite or wrongly
    sized state)."""

    def __init__(self, robot: Robot, tracked, gains=None, *,
                 dwell: float = 0.0, basin: Optional[HoldBasin] = None):
        from tspfl_core.tracking import TrackingGains, TrackingLaw
        if not (math.isfinite(dwell) and dwell >= 0):
            raise ValueError(f'hold_dwell: must be finite and >= 0 s, got '
                             f'{dwell}')
        self.robot = robot
        self.traj = tracked.trajectory
        self.duration = self.traj.duration
        self.task = make_task_space(tracked.task)
        self.joint_torque = tracked.feedback_kind == FEEDBACK_JOINT_TORQUE
        if self.joint_torque:
            K = self.traj.feedback_gains
            self.law = TorqueFeedbackLaw(
                robot, self.task, fallback_gain=None if K is None else K[-1])
        else:
            self.law = TrackingLaw(robot, self.task,
                                   gains if gains is not None
                                   else TrackingGains())
        h = tracked.hold
        self.hold = (None if h is None else
                     HoldLaw(robot, h.position, h.gain, h.region, self.task))
        self.dwell = float(dwell)
        self.basin = basin
        self.checked_at: Optional[float] = None     # the last simulated test
        self.checked_inside = True
        self.outside_since: Optional[float] = None  # plan time, s
        self.left_at: Optional[float] = None     # plan time, s
        self.left_deviation = math.nan

    def phase_at(self, t: float) -> str:
        """The phase at plan time ``t`` (s), before the region test."""
        if self.left_at is not None:
            return LEFT_REGION
        if t <= self.duration:
            return TRACKING
        return BALANCING if self.hold is not None else HOLDING

    def step(self, t: float, q, dq) -> PlanStep:
        phase = self.phase_at(t)
        if phase not in (BALANCING, LEFT_REGION):
            ref = self.traj.at(t)
            return PlanStep(phase, self.law(q, dq, ref), ref)
        out, inside, deviation = self.hold(q, dq)
        if phase == LEFT_REGION:
            return PlanStep(phase, out, None, deviation)
        if self.basin is not None:
            if self.basin.value(q, dq) <= 1.0:
                inside = True
            elif self.checked_at is not None and \
                    t - self.checked_at < BASIN_CHECK_PERIOD - 1e-12:
                inside = self.checked_inside     # simulated not long ago
            else:
                inside = self.basin.contains(q, dq)
                self.checked_at, self.checked_inside = t, inside
        if inside:
            self.outside_since = None
        else:
            if self.outside_since is None:
                self.outside_since = t
            if t - self.outside_since >= self.dwell - 1e-12:
                self.left_at, self.left_deviation = t, deviation
                phase = LEFT_REGION
        return PlanStep(phase, out, self.hold.reference, deviation)
