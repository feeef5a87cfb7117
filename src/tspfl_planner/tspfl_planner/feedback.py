"""Time-varying LQR feedback along a plan, designed by the planner (no rclpy).

Tracking a plan with PD on y alone leaves the system's other 2n - p state
dimensions without feedback (the passive joints above all: PAPAA has two
and a one-dimensional null space, PAPAP three and none), and in this
chaotic system they drift off the plan within a second or two
(docs/planner.md, "The plan's own feedback"). So the planner also designs, for each plan,
the task acceleration's feedback on the whole state:

    v = y_d'' - K_k [q - q_d; q' - q_d']       (k: the control period)

and the task-space PFL law turns v into torque as before (the null-space
PD toward the planned actuated joints stays). K_k is the discrete-time LQR
gain of the tracking law's closed loop linearized along the plan at the
controller's period, the torque held over a period and integrated with RK4
at the physics step, as the controller and the plan's closed-loop check
run it:

    dx_(k+1) = A_k dx_k + B_k dv_k,   cost  sum dx' Q dx + dv' R_k dv,
    Q = diag(q_weight, dq_weight),    R_k = torque_weight G_k' G_k + eps I

(G_k: the actuated torque per unit of v at the plan's state, so R_k charges
torque, N m, not task acceleration; eps = ``regularization``), by the
backward Riccati recursion from S_N = Q. A_k and B_k are central
differences of that period map, computed for all periods at once with the
closed-form batch kernels (kernels.py, tested against Pinocchio); the
plan's check (b) then simulates the result with the nodes' own law and
physics (verify.py), so a wrong gain shows up there as a failed check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tspfl_core import kernels
from tspfl_core.balance import lqr_gains
from tspfl_core.simulator import period_steps
from tspfl_core.task_space import PLANNING_TASKS
from tspfl_core.tracking import (ReferenceTrajectory, TrackingGains,
                                 feedback_gain_count)
from tspfl_planner.progress import poll

#: central-difference step (rad, rad/s and task acceleration units)
_EPS = 1e-6
#: control periods linearized per batch (bounds the batch arrays: 400
#: periods x (4n + 2p + 1) perturbed states)
_CHUNK = 400


@dataclass(frozen=True)
class FeedbackOptions:
    enabled: bool = True        # design the gains (False: PD on y only)
    q_weight: float = 10.0      # 1/rad^2, LQR state cost on joint angles
    dq_weight: float = 1.0      # s^2/rad^2, on joint rates
    torque_weight: float = 1.0  # 1/(N m)^2, on the torque the feedback adds
    regularization: float = 1e-6  # on v itself, keeps R_k invertible

    def validate(self) -> 'FeedbackOptions':
        for name in ('q_weight', 'dq_weight', 'torque_weight',
                     'regularization'):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and math.isfinite(x)
                    and x >= 0.0):
                raise ValueError(f'feedback.{name}: must be finite and '
                                 f'>= 0, got {x!r}')
        if self.q_weight + self.dq_weight <= 0.0:
            raise ValueError('feedback.q_weight, feedback.dq_weight: at '
                             'least one must be > 0')
        if self.torque_weight + self.regularization <= 0.0:
            raise ValueError('feedback.torque_weight, '
                             'feedback.regularization: at least one must '
                             'be > 0')
        return self


def design_feedback(robot, traj: ReferenceTrajectory, task: str,
                    gains: TrackingGains, *, period: float,
                    physics_step: float, options: FeedbackOptions =
                    FeedbackOptions(), params=None,
                    should_stop=None) -> np.ndarray:
    """K (k, p, 2n), one gain per control period of the plan: K[i] holds
    from i * period. ``task`` is a key of PLANNING_TASKS; ``gains`` the
    tracking law's (its null-space PD, damping and feed-forward).
    ``should_stop()`` (optional) is polled now and then: raises
    progress.Cancelled."""
    options.validate()
    p = params or kernels.chain_params(robot)
    steps = period_steps(physics_step, period,
                         names=('verify.fine_step', 'verify.control_period'))
    count = feedback_gain_count(traj.duration, period)
    ref = stack_references([traj.at(i * period) for i in range(count)])
    n, dim = robot.n, ref['y'].shape[1]
    A = np.empty((count, 2 * n, 2 * n))
    B = np.empty((count, 2 * n, dim))
    G = np.empty((count, robot.actuated.size, dim))
    for start in range(0, count, _CHUNK):
        poll(should_stop, 'during the feedback design')
        part = slice(start, min(start + _CHUNK, count))
        A[part], B[part], G[part] = _linearize(
            p, task, {k: v[part] for k, v in ref.items()}, gains,
            period / steps, steps)
    Q = np.diag([options.q_weight] * n + [options.dq_weight] * n)
    R = (options.torque_weight * np.swapaxes(G, 1, 2) @ G
         + options.regularization * np.eye(dim))
    return lqr_gains(A, B, Q, R, check=lambda: poll(
        should_stop, 'during the feedback design'))


def stack_references(refs) -> dict:
    """Reference samples as arrays of rows, by field (y, dy, ddy, q, dq,
    ddq, tau): what :func:`tracking_torque_batch` takes."""
    return {name: np.array([getattr(r, name) for r in refs])
            for name in ('y', 'dy', 'ddy', 'q', 'dq', 'ddq', 'tau')}


def _linearize(p, task, ref, gains, h, steps):
    """(A, B, G) of the period map at each reference state of ``ref``."""
    count, n = ref['q'].shape
    dim = ref['y'].shape[1]
    x0 = np.hstack([ref['q'], ref['dq']])
    # rows: the nominal state, then +-eps on each state coordinate, then
    # +-eps on each task acceleration (the nominal state)
    width = 1 + 4 * n + 2 * dim
    X = np.repeat(x0[:, None], width, 1)
    dv = np.zeros((count, width, dim))
    for i in range(2 * n):
        X[:, 1 + 2 * i, i] += _EPS
        X[:, 2 + 2 * i, i] -= _EPS
    for j in range(dim):
        dv[:, 1 + 4 * n + 2 * j, j] = _EPS
        dv[:, 2 + 4 * n + 2 * j, j] = -_EPS
    rep = {k: np.repeat(v, width, 0) for k, v in ref.items()}
    X = X.reshape(-1, 2 * n)
    tau, G = tracking_torque_batch(p, task, X, rep, dv.reshape(-1, dim),
                                   gains)
    # the period: RK4 at h, torque held (the search's batch RK4, no
    # constraints)
    free = np.full(n, np.inf)
    q, dq, _, _, _ = kernels.simulate_batch(
        p, X[:, :n], X[:, n:], tau, duration=h * steps, substep=h,
        integrator='rk4', lower=-free, upper=free)
    out = np.hstack([q, dq]).reshape(count, width, 2 * n)
    plus, minus = out[:, 1:1 + 4 * n:2], out[:, 2:2 + 4 * n:2]
    A = np.swapaxes((plus - minus) / (2 * _EPS), 1, 2)
    plus, minus = out[:, 1 + 4 * n::2], out[:, 2 + 4 * n::2]
    B = np.swapaxes((plus - minus) / (2 * _EPS), 1, 2)
    return A, B, G.reshape(count, width, *G.shape[1:])[:, 0]


def tracking_torque_batch(p, task, X, ref, dv, gains: TrackingGains):
    """The tracking law (tspfl_core.tracking.tracking_control, its
    plan-feedback form v = y_d'' + dv, unclipped) at B states X (B, 2n)
    with references ``ref`` (arrays of B rows), vectorized: (tau (B, n),
    G (B, l, p))."""
    n = p.n
    q, dq = X[:, :n], X[:, n:]
    P, A_ = p.passive, p.actuated
    M, bias = kernels.dynamics_batch(p, q, dq)
    point, coords = PLANNING_TASKS[task]
    _, _, J, drift = kernels.point_polar_batch(p, q, dq, point, coords)
    Jbar, w0, Mbar, bbar = kernels.eliminate_passive_batch(M, bias, J, drift,
                                                           P, A_)
    dim, l = Jbar.shape[1], Jbar.shape[2]
    JT = np.swapaxes(Jbar, 1, 2)
    Qm = JT @ np.linalg.inv(Jbar @ JT + gains.damping ** 2 * np.eye(dim))
    G = Mbar @ Qm
    ddq2_ref = (ref['ddq'][:, A_] + gains.kd_joint * (ref['dq'][:, A_]
                                                      - dq[:, A_])
                + gains.kp_joint * (ref['q'][:, A_] - q[:, A_]))

    def null(r):        # (I - Q Jbar) r, only where a null space exists
        if l <= dim:
            return np.zeros_like(r)
        return r - (Qm @ (Jbar @ r[..., None]))[..., 0]
    if gains.feedforward:
        tau_a = (ref['tau'][:, A_] + (G @ dv[..., None])[..., 0]
                 + (Mbar @ null(ddq2_ref - ref['ddq'][:, A_])[..., None])
                 [..., 0])
    else:
        v = ref['ddy'] + dv
        ddq2 = (Qm @ (v + w0)[..., None])[..., 0] + null(ddq2_ref)
        tau_a = (Mbar @ ddq2[..., None])[..., 0] + bbar
    tau = np.zeros((X.shape[0], n))
    tau[:, A_] = tau_a
    return tau, G
