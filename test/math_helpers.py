"""Independent references for the math tests (no rclpy, no tspfl law code).

``true_task_acceleration`` computes y'' from Pinocchio's own point
accelerations at a given q'' (centre of mass or tip frame), through a
different formula from the task spaces' (the complex logarithm of the point
z = d + i s, s horizontal, d downward): with u = z'/z,

    (log z)'' = z''/z - u^2,   angle'' = Im (log z)'',
    radius'' = r Re (log z)'' + r'^2 / r,   r' = r Re u.

So a test that applies a torque through ``pin.aba`` and reads y'' here shares
no algebra with the law or with ``task_space.py``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

#: The patterns the math is tested on (a 10-link one with non-contiguous passive joints).
PATTERNS = ('PA', 'AP', 'AAAAA', 'PAAAA', 'PAPAA', 'PAPAP', 'PAPAAPAAPA')


def random_robot(pattern, rng):
    """A chain of the pattern with links of unequal mass, length, inertia
    and COM position."""
    from tspfl_core.model import Robot
    n = len(pattern)
    lengths = rng.uniform(0.1, 0.5, n)
    return Robot.from_pattern(pattern, mass=rng.uniform(0.5, 3, n),
                              length=lengths,
                              inertia=rng.uniform(0.01, 0.1, n),
                              com_distance=lengths * rng.uniform(0.2, 0.8, n))


def random_state(rng, n, speed=3.0):
    """q uniform on (-pi, pi], q' normal with ``speed`` rad/s spread."""
    return rng.uniform(-np.pi, np.pi, n), rng.normal(0.0, speed, n)


def random_v(rng, p):
    """Task accelerations with magnitudes spread over 0.1 .. 100 (signed)."""
    return rng.choice([-1.0, 1.0], p) * 10.0 ** rng.uniform(-1.0, 2.0, p)


def _point_motion(robot, q, dq, ddq, point):
    model, data = robot.model, robot.data
    if point == 'com':
        pin.centerOfMass(model, data, q, dq, ddq)
        return (data.com[0].copy(), data.vcom[0].copy(), data.acom[0].copy())
    pin.forwardKinematics(model, data, q, dq, ddq)
    pin.updateFramePlacements(model, data)
    ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    return (data.oMf[robot.tip_frame].translation.copy(),
            pin.getFrameVelocity(model, data, robot.tip_frame, ref).linear,
            pin.getFrameClassicalAcceleration(model, data, robot.tip_frame,
                                              ref).linear)


def true_task_acceleration(robot, task, q, dq, ddq):
    """y'' of a tspfl task space at (q, q', q''), from Pinocchio directly."""
    kind = type(task).__name__
    if kind == 'JointCoordinates':
        idx = robot.actuated if task.which == 'actuated' else robot.passive
        return np.asarray(ddq)[idx]
    assert kind == 'PointPolar', kind
    p, dp, ddp = _point_motion(robot, q, dq, ddq, task.point)
    z, dz, ddz = (complex(-x[2], x[1]) for x in (p, dp, ddp))
    u = dz / z
    log2 = ddz / z - u * u
    r = abs(z)
    dr = r * u.real
    values = {'angle': log2.imag, 'radius': r * log2.real + dr * dr / r}
    return np.array([values[c] for c in task.coords])


def reference_law(robot, q, dq, task, v, *, null_space='none', ddq2_ref=None,
                  alpha=1.0):
    """Theorems 1 and 2 transcribed literally from docs/design.md, with
    np.linalg.inv / pinv and block indexing: (q2'', q1'', tau_A, Jbar).

    For 'min_torque' the null-space coordinates z of (11) are found by
    least squares on an explicit SVD basis Z of null(Jbar):
    z = argmin |tau0 + Mbar Z z|.
    """
    from tspfl_core.dynamics import split_dynamics
    d = split_dynamics(robot, q, dq)
    ts = task.evaluate(robot, q, dq)
    P, A = robot.passive, robot.actuated
    J1, J2 = ts.J[:, P], ts.J[:, A]
    if P.size:
        M11inv = np.linalg.inv(d.M11)
        Jbar = J2 - J1 @ M11inv @ d.M12
        w = v - ts.drift + J1 @ M11inv @ (d.h1 + d.phi1)
    else:
        Jbar = J2
        w = v - ts.drift
    Jp = Jbar.T @ np.linalg.inv(Jbar @ Jbar.T)                        # (3)
    ddq2 = Jp @ w
    N = np.eye(A.size) - Jp @ Jbar
    if null_space == 'reference':
        ddq2 = ddq2 + alpha * N @ ddq2_ref                             # (11)

    def accelerations(ddq2):
        ddq1 = (-M11inv @ (d.M12 @ ddq2 + d.h1 + d.phi1) if P.size
                else np.zeros(0))                                      # (6)
        tau = d.M21 @ ddq1 + d.M22 @ ddq2 + d.h2 + d.phi2             # (2)
        return ddq1, tau

    if null_space == 'min_torque' and A.size > Jbar.shape[0]:
        Z = np.linalg.svd(Jbar)[2][Jbar.shape[0]:].T     # basis of null(Jbar)
        _, tau0 = accelerations(ddq2)
        # tau = Mbar q2'' + bbar by (6) into (2): tau(z) = tau0 + Mbar Z z
        Mbar = d.M22 - d.M21 @ M11inv @ d.M12 if P.size else d.M22
        z = np.linalg.lstsq(Mbar @ Z, -tau0, rcond=None)[0]
        ddq2 = ddq2 + Z @ z
    ddq1, tau = accelerations(ddq2)
    return ddq2, ddq1, tau, Jbar
