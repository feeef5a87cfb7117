"""Task-space partial feedback linearization (Shkolnik & Tedrake, Theorems 1, 2).

Pure functions of (robot, state, task, reference, options); no rclpy.

Typical use::

    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    sol = task_space_pfl(robot, q, dq, task, v, null_space='min_torque')
    sol.tau            # (n,) joint torques, exactly 0 on passive joints

Derivation (EQUATIONS.md; P = passive, index 1; A = actuated, index 2):

    M11 q1'' + M12 q2'' + h1 + phi1 = 0                         (1)
    M21 q1'' + M22 q2'' + h2 + phi2 = tau                       (2)
    y'' = J q'' + J' q' = J1 q1'' + J2 q2'' + J' q'

Eliminating q1'' = -M11^-1 (M12 q2'' + h1 + phi1)               (6)
    y'' = Jbar q2'' + J' q' - J1 M11^-1 (h1 + phi1),
    Jbar = J2 - J1 M11^-1 M12                                    (p x l)
so with w = v - J' q' + J1 M11^-1 (h1 + phi1) every q2'' with Jbar q2'' = w
gives y'' = v. Theorem 1 takes the minimum-norm one, q2'' = Jbar^+ w (3),
valid while rank(Jbar) = p (5); Theorem 2 adds alpha (I - Jbar^+ Jbar) q2''_ref
(11), which leaves y'' unchanged. Substituting (6) into (2):

    tau = Mbar q2'' + bbar,   Mbar = M22 - M21 M11^-1 M12,
                              bbar = h2 + phi2 - M21 M11^-1 (h1 + phi1)

Everything is affine in v, so :func:`pfl_map` returns the maps
q2''(v) = Q v + c and tau(v) = G v + g once per state; the planner evaluates
them for a whole grid of actions at the cost of a matrix product.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from tspfl_controller.task_space import TaskSpace, TaskState, wrap_angle
from tspfl_sim.dynamics import split_dynamics
from tspfl_sim.model import Robot

#: Null-space choices for Theorem 2.
NULL_SPACE_MODES = ('none', 'reference', 'min_torque')

#: sigma_min(Jbar) below this counts as rank loss (5) by default.
DEFAULT_RANK_THRESHOLD = 1e-6


@dataclass(frozen=True)
class PflMap:
    """The law at one state, affine in the task acceleration v (p,).

    q2''(v) = Q v + c (l,), tau_A(v) = G v + g (l,), q1''(v) = P v + e (m,).
    ``sigma_min`` is the smallest singular value of Jbar; ``rank_ok`` is
    whether it clears the threshold (condition 5). With rank loss and no
    damping the map uses an SVD-truncated pseudo-inverse: y'' = v then does
    NOT hold, and callers must act on ``rank_ok``.
    """
    robot: Robot
    Q: np.ndarray
    c: np.ndarray
    G: np.ndarray
    g: np.ndarray
    P: np.ndarray
    e: np.ndarray
    task: TaskState
    sigma_min: float
    rank_ok: bool

    def ddq2(self, v) -> np.ndarray:
        return self.Q @ v + self.c

    def torque(self, v) -> np.ndarray:
        """(l,) actuated torques for task acceleration v."""
        return self.G @ v + self.g

    def ddq(self, v) -> np.ndarray:
        out = np.zeros(self.robot.n)
        out[self.robot.actuated] = self.Q @ v + self.c
        out[self.robot.passive] = self.P @ v + self.e
        return out

    def least_torque_action(self) -> np.ndarray:
        """The v (p,) of least |tau| at this state: argmin |G v + g|."""
        return -np.linalg.lstsq(self.G, self.g, rcond=None)[0]


def _right_pinv(A: np.ndarray, damping: float, threshold: float):
    """Right pseudo-inverse A^T (A A^T + damping^2 I)^-1, and sigma_min(A)."""
    sv = np.linalg.svd(A, compute_uv=False)
    # rank(A) = rows is impossible with more rows (task coordinates) than
    # columns (actuators): sigma_min is then 0.
    sigma_min = float(sv[-1]) if A.shape[0] <= A.shape[1] else 0.0
    if damping > 0.0:
        AAt = A @ A.T + damping ** 2 * np.eye(A.shape[0])
        return A.T @ np.linalg.inv(AAt), sigma_min
    if sigma_min < threshold:
        rcond = threshold / max(float(sv[0]), 1e-300)
        return np.linalg.pinv(A, rcond=rcond), sigma_min
    return A.T @ np.linalg.inv(A @ A.T), sigma_min


def pfl_map(robot: Robot, q, dq, task: TaskSpace, *,
            null_space: str = 'none', ddq2_ref=None, alpha: float = 1.0,
            damping: float = 0.0,
            rank_threshold: float = DEFAULT_RANK_THRESHOLD) -> PflMap:
    """The task-space PFL law at (q, dq) as an affine map of v.

    Args:
        null_space: 'none' (Theorem 1, minimum norm q2''), 'reference'
            (Theorem 2 with ``alpha * (I - Jbar^+ Jbar) ddq2_ref``), or
            'min_torque' (Theorem 2 with the null-space term that minimises
            |tau| for every v; y'' = v still holds).
        ddq2_ref: (l,) rad/s^2, the lower-priority actuated-joint acceleration
            for 'reference'.
        alpha: weight of the null-space term for 'reference'.
        damping: lambda of the damped pseudo-inverse (0 = exact, eq. 3);
            > 0 keeps the law bounded near rank loss at the price of
            |y'' - v| = O(lambda^2).
        rank_threshold: sigma_min(Jbar) below this sets ``rank_ok = False``.
    """
    if null_space not in NULL_SPACE_MODES:
        raise ValueError(f'null_space: unknown {null_space!r}; choose from '
                         f'{NULL_SPACE_MODES}')
    dyn = split_dynamics(robot, q, dq)
    ts = task.evaluate(robot, q, dq)
    P_idx, A_idx = robot.passive, robot.actuated
    J1, J2 = ts.J[:, P_idx], ts.J[:, A_idx]
    l = A_idx.size
    if P_idx.size:
        M11inv = np.linalg.inv(dyn.M11)
        K = M11inv @ dyn.M12                      # M11^-1 M12   (m x l)
        k = M11inv @ (dyn.h1 + dyn.phi1)          # M11^-1 (h1 + phi1)
        Jbar = J2 - J1 @ K
        w0 = -ts.drift + J1 @ k
        Mbar = dyn.M22 - dyn.M21 @ K
        bbar = dyn.h2 + dyn.phi2 - dyn.M21 @ k
    else:
        K = np.zeros((0, l))
        k = np.zeros(0)
        Jbar, w0 = J2, -ts.drift
        Mbar, bbar = dyn.M22, dyn.h2 + dyn.phi2
    Jpinv, sigma_min = _right_pinv(Jbar, damping, rank_threshold)
    # q2'' = Jpinv (v + w0) [+ null-space term]  ->  Q v + c
    Q = Jpinv
    c = Jpinv @ w0
    if null_space != 'none' and l > ts.y.size:
        N = np.eye(l) - Jpinv @ Jbar
        if null_space == 'reference':
            if ddq2_ref is None:
                raise ValueError("ddq2_ref: needed for null_space='reference'")
            ref = np.asarray(ddq2_ref, dtype=float)
            if ref.shape != (l,) or not np.all(np.isfinite(ref)):
                raise ValueError(f'ddq2_ref: need {l} finite values, got {ref}')
            c = c + alpha * N @ ref
        else:
            # z minimises |Mbar (Q v + c + N z) + bbar| for every v:
            # z = -(Mbar N)^+ (Mbar (Q v + c) + bbar), so q2'' stays affine.
            MN_pinv = np.linalg.pinv(Mbar @ N, rcond=1e-10)
            Q = Q - N @ MN_pinv @ Mbar @ Q
            c = c - N @ MN_pinv @ (Mbar @ c + bbar)
    G = Mbar @ Q
    g = Mbar @ c + bbar
    return PflMap(robot=robot, Q=Q, c=c, G=G, g=g, P=-K @ Q, e=-(K @ c + k),
                  task=ts, sigma_min=sigma_min,
                  rank_ok=sigma_min >= rank_threshold)


@dataclass(frozen=True)
class PflSolution:
    """The law's output at one state for one v."""
    tau: np.ndarray          # (n,) N m, exactly 0 on passive joints
    ddq: np.ndarray          # (n,) rad/s^2 predicted joint accelerations
    saturated: np.ndarray    # (n,) bool, |tau| beyond its limit (before clip)
    sigma_min: float         # smallest singular value of Jbar
    rank_ok: bool            # rank condition (5) holds
    task: TaskState          # y, y', J, J'q' at the state


def task_space_pfl(robot: Robot, q, dq, task: TaskSpace, v, *,
                   clip: bool = False, **options) -> PflSolution:
    """Torque giving y'' = v (Theorem 1, or 2 with ``null_space``).

    ``clip=True`` clips the actuated torques to the robot's limits (then
    y'' = v no longer holds where ``saturated``). Other keyword options are
    those of :func:`pfl_map`.
    """
    law = pfl_map(robot, q, dq, task, **options)
    v = np.asarray(v, dtype=float).reshape(-1)
    if v.shape != (law.task.y.size,) or not np.all(np.isfinite(v)):
        raise ValueError(f'v: need {law.task.y.size} finite values, got {v}')
    tau_a, sat = apply_torque_limits(
        law.torque(v), robot.torque_limits[robot.actuated], clip=clip)
    saturated = np.zeros(robot.n, dtype=bool)
    saturated[robot.actuated] = sat
    return PflSolution(tau=robot.full_torque(tau_a), ddq=law.ddq(v),
                       saturated=saturated, sigma_min=law.sigma_min,
                       rank_ok=law.rank_ok, task=law.task)


def apply_torque_limits(tau, limits, *, clip: bool):
    """(tau, saturated): saturated marks |tau| > limit; clip if asked."""
    tau = np.asarray(tau, dtype=float)
    limits = np.asarray(limits, dtype=float)
    saturated = np.abs(tau) > limits
    if clip:
        tau = np.clip(tau, -limits, limits)
    return tau, saturated


def pd_task_acceleration(task: TaskSpace, y, dy, y_d, dy_d, ddy_d, *,
                         kp, kd) -> np.ndarray:
    """v = y_d'' + Kd (y_d' - y') + Kp (y_d - y), angle errors wrapped.

    kp (1/s^2) and kd (1/s) are scalars or one per task coordinate.
    """
    err = np.asarray(y_d, dtype=float) - np.asarray(y, dtype=float)
    periodic = np.array(task.periodic, dtype=bool)
    if periodic.size == err.size:
        err = np.where(periodic, wrap_angle(err), err)
    return (np.asarray(ddy_d, dtype=float)
            + np.asarray(kd) * (np.asarray(dy_d, dtype=float) - dy)
            + np.asarray(kp) * err)
