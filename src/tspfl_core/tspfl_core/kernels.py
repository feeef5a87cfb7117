"""Batch kernels for the search: whole depths of the tree at once.

The reference dynamics is Pinocchio (``tspfl_core.dynamics``); these kernels
compute the same quantities for a planar chain in closed form, for many
states at a time, and are tested against it (``test/test_kernels.py``).

The closed form and its constants are ``tspfl_core.chain``'s (shared with
the simulator's physics).

Two layers: node-level maps (the PFL law at each node, vectorized numpy over
the nodes of a depth: a few hundred small matrices) and child simulation
(numba, parallel over the tens of thousands of children of a depth, RK4 with
the torque held over the step, constraints checked at every substep).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from tspfl_core.chain import ChainParams, accel as _accel, chain_params, \
    rk4_step_into


# --- node-level: vectorized numpy over B states -----------------------------

def _absolute(q, dq):
    return np.cumsum(q, axis=-1), np.cumsum(dq, axis=-1)


def dynamics_batch(p: ChainParams, q, dq):
    """M (B, n, n) and h + phi (B, n) in relative coordinates."""
    th, om = _absolute(q, dq)
    diff = th[:, :, None] - th[:, None, :]
    Mth = p.beta * np.cos(diff) + np.diag(p.inertia)
    bias_th = (np.einsum('ij,bij,bj->bi', p.beta, np.sin(diff), om * om)
               + p.ggamma * np.sin(th))
    # S^T X S: reverse cumulative sums over both axes
    M = np.flip(np.cumsum(np.flip(Mth, 1), 1), 1)
    M = np.flip(np.cumsum(np.flip(M, 2), 2), 2)
    bias = np.flip(np.cumsum(np.flip(bias_th, 1), 1), 1)
    return M, bias


def energy_batch(p: ChainParams, q, dq):
    """Total energy (B,) in J, zero potential at the pivot's height."""
    th, om = _absolute(q, dq)
    diff = th[:, :, None] - th[:, None, :]
    Mth = p.beta * np.cos(diff) + np.diag(p.inertia)
    kinetic = 0.5 * np.einsum('bi,bij,bj->b', om, Mth, om)
    return kinetic - p.gravity * (np.cos(th) @ p.gamma)


def upright_energy(p: ChainParams) -> float:
    return float(p.ggamma.sum())


def point_polar_batch(p: ChainParams, q, dq, point: str, coords):
    """y, y' (B, k), J (B, k, n) and drift (B, k) of a PointPolar task."""
    w = p.com_weights if point == 'com' else p.lengths
    th, om = _absolute(q, dq)
    sn, cs = np.sin(th), np.cos(th)
    s, d = sn @ w, cs @ w
    ds, dd = (cs * om) @ w, -(sn * om) @ w
    dds0, ddd0 = -(sn * om * om) @ w, -(cs * om * om) @ w
    # d(s, d)/dtheta, then to relative angles: J_q = J_theta S
    Js = np.flip(np.cumsum(np.flip(cs * w, 1), 1), 1)
    Jd = np.flip(np.cumsum(np.flip(-sn * w, 1), 1), 1)
    r2 = s * s + d * d
    r = np.sqrt(r2)
    c = d * ds - s * dd
    e = s * ds + d * dd
    rows = {
        'angle': (np.arctan2(s, d), c / r2,
                  (d[:, None] * Js - s[:, None] * Jd) / r2[:, None],
                  (d * dds0 - s * ddd0) / r2 - 2.0 * c * e / (r2 * r2)),
        'radius': (r, e / r, (s[:, None] * Js + d[:, None] * Jd) / r[:, None],
                   (s * dds0 + d * ddd0 + ds * ds + dd * dd) / r
                   - e * e / (r2 * r)),
    }
    y, dy, J, drift = zip(*(rows[k] for k in coords))
    return (np.stack(y, 1), np.stack(dy, 1), np.stack(J, 1),
            np.stack(drift, 1))


def _damped_right_pinv(A, damping):
    """A^T (A A^T + damping^2 I)^-1 for a stack A (B, p, l); sigma_min (B,)."""
    B, pdim, _ = A.shape
    AAt = A @ np.swapaxes(A, 1, 2) + damping ** 2 * np.eye(pdim)
    sigma = np.linalg.svd(A, compute_uv=False)[:, -1]
    return np.swapaxes(A, 1, 2) @ np.linalg.inv(AAt), sigma


@dataclass(frozen=True)
class NodeMaps:
    """The PFL law at B nodes: tau_A = G v + g, with task values."""
    G: np.ndarray        # (B, l, p)
    g: np.ndarray        # (B, l)
    y: np.ndarray        # (B, p)
    dy: np.ndarray       # (B, p)
    sigma_min: np.ndarray  # (B,) smallest singular value of Jbar

    def least_torque_actions(self) -> np.ndarray:
        """(B, p) argmin_v |G v + g| per node."""
        # pinv, not a normal-equation solve: G loses a column at rank loss
        return -(np.linalg.pinv(self.G) @ self.g[..., None])[..., 0]


def node_maps(p: ChainParams, q, dq, *, point='com', coords=('angle', 'radius'),
              law='min_torque', damping=1e-4) -> NodeMaps:
    """The task-space PFL law at each of B states, as affine maps of v.

    law='min_norm' is Theorem 1 (eq. 3): q2'' = Jbar^+ w. law='min_torque' is
    Theorem 2 with the null-space term that minimises |tau|; in closed form,
    since y'' = J M^-1 (S_A tau - h - phi) + J'q' = A tau + b with
    A = J [M^-1]_(:, A) = Jbar Mbar^-1, the least |tau| with y'' = v is
    tau = A^+ (v - b): one p x p inverse per node.
    """
    M, bias = dynamics_batch(p, q, dq)
    y, dy, J, drift = point_polar_batch(p, q, dq, point, coords)
    P, A_ = p.passive, p.actuated
    if law == 'min_torque':
        Minv = np.linalg.inv(M)
        A = J @ Minv[:, :, A_]                                  # (B, p, l)
        b = drift - (J @ (Minv @ bias[..., None]))[..., 0]      # (B, p)
        G, _ = _damped_right_pinv(A, damping)
        g = -(G @ b[..., None])[..., 0]
        # rank(A) = rank(Jbar) since Mbar is invertible; report Jbar's margin
        Jbar = eliminate_passive_batch(M, bias, J, drift, P, A_)[0]
        sigma = np.linalg.svd(Jbar, compute_uv=False)[:, -1]
        return NodeMaps(G, g, y, dy, sigma)
    if law != 'min_norm':
        raise ValueError(f'law: unknown {law!r}')
    Jbar, w0, Mbar, bbar = eliminate_passive_batch(M, bias, J, drift, P, A_)
    Jpinv, sigma = _damped_right_pinv(Jbar, damping)
    G = Mbar @ Jpinv
    g = (G @ w0[..., None])[..., 0] + bbar
    return NodeMaps(G, g, y, dy, sigma)


def eliminate_passive_batch(M, bias, J, drift, P, A_):
    """(Jbar, w0, Mbar, bbar) of B states (tspfl_core.pfl's
    _eliminate_passive, batched): q1'' from the passive rows substituted into
    y'' and into the actuated rows, so that y'' = Jbar q2'' - w0 and
    tau_A = Mbar q2'' + bbar."""
    J2, M22 = J[:, :, A_], M[:, A_][:, :, A_]
    if not P.size:
        return J2, -drift, M22, bias[:, A_]
    J1, M21 = J[:, :, P], M[:, A_][:, :, P]
    M11inv = np.linalg.inv(M[:, P][:, :, P])
    K = M11inv @ M[:, P][:, :, A_]
    k = (M11inv @ bias[:, P, None])[..., 0]
    return (J2 - J1 @ K, -drift + (J1 @ k[..., None])[..., 0],
            M22 - M21 @ K, bias[:, A_] - (M21 @ k[..., None])[..., 0])


# --- child simulation: numba, parallel over children -------------------------

@numba.njit(cache=True, nogil=True)
def _at_goal(q, dq, w, goal):
    """Whether a state meets ``goal`` = (theta_tolerance, r_min,
    straight_tolerance, speed_tolerance, enabled): |theta_com - pi| and r_com
    of the point sum_i w_i (sin, cos)(theta_i), |q_i| for i >= 2, |q_i'|."""
    if goal[4] == 0.0:
        return False
    n = q.shape[0]
    th = 0.0
    s = 0.0
    d = 0.0
    for i in range(n):
        th += q[i]
        s += w[i] * np.sin(th)
        d += w[i] * np.cos(th)
        if i > 0 and abs(q[i]) >= goal[2]:
            return False
        if abs(dq[i]) >= goal[3]:
            return False
    if s * s + d * d < goal[1] * goal[1]:
        return False
    return np.pi - abs(np.arctan2(s, d)) < goal[0]


@numba.njit(cache=True, nogil=True)
def _rk4_child(q, dq, tau, dt, substeps, inertia, beta, ggamma, lower, upper,
               max_speed, w, goal, record, rec_q, rec_dq):
    """Integrate one child in place. Returns -1 if a constraint is violated,
    k > 0 if the goal was met after substep k (integration stops there), 0
    otherwise."""
    n = q.shape[0]
    th = np.empty(n)
    om = np.empty(n)
    Mth = np.empty((n, n))
    rhs = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    qt = np.empty(n)
    vt = np.empty(n)
    for step in range(substeps):
        rk4_step_into(q, dq, tau, dt, inertia, beta, ggamma, k1, k2, k3, k4,
                      qt, vt, th, om, Mth, rhs)
        ok = True
        for i in range(n):
            if not (lower[i] <= q[i] <= upper[i]) or not (
                    abs(dq[i]) <= max_speed):
                ok = False  # also catches NaN
        if record:
            for i in range(n):
                rec_q[step, i] = q[i]
                rec_dq[step, i] = dq[i]
        if not ok:
            return -1
        if _at_goal(q, dq, w, goal):
            return step + 1
    return 0


@numba.njit(cache=True, nogil=True)
def _substep_count(q, dq, tau, duration, base, angle_step, inertia, beta,
                   ggamma):
    """RK4 substeps for one segment: at least ``base``, and enough that no
    joint is expected to turn more than ``angle_step`` rad in one substep
    (speed estimated as |q'| + |q''| duration at the segment's start). RK4's
    error grows with (speed x step)^4: whirling links need shorter steps."""
    n = q.shape[0]
    acc = np.empty(n)
    _accel(q, dq, tau, inertia, beta, ggamma, acc, np.empty(n), np.empty(n),
           np.empty((n, n)), np.empty(n))
    speed = 0.0
    for i in range(n):
        speed = max(speed, abs(dq[i]) + abs(acc[i]) * duration)
    need = int(np.ceil(duration * speed / angle_step - 1e-9))
    return max(base, need)


@numba.njit(parallel=True, cache=True, nogil=True)
def _simulate_children(q, dq, tau, duration, base, angle_step, inertia, beta,
                       ggamma, lower, upper, max_speed, w, goal, status,
                       counts):
    dummy = np.empty((1, 1))
    for c in numba.prange(q.shape[0]):
        m = _substep_count(q[c], dq[c], tau[c], duration, base, angle_step,
                           inertia, beta, ggamma)
        counts[c] = m
        status[c] = _rk4_child(q[c], dq[c], tau[c], duration / m, m, inertia,
                               beta, ggamma, lower, upper, max_speed, w, goal,
                               False, dummy, dummy)



@numba.njit(cache=True, nogil=True)
def _com_top_distance(q, w):
    """pi - |theta_com| (rad) of the chain point sum_i w_i (sin, cos)."""
    th = 0.0
    s = 0.0
    d = 0.0
    for i in range(q.shape[0]):
        th += q[i]
        s += w[i] * np.sin(th)
        d += w[i] * np.cos(th)
    return np.pi - abs(np.arctan2(s, d))


@numba.njit(cache=True, nogil=True)
def _within(q, dq, lower, upper, max_speed):
    for i in range(q.shape[0]):
        if not (lower[i] <= q[i] <= upper[i]) or not (
                abs(dq[i]) <= max_speed):
            return False  # also catches NaN
    return True


# Dormand-Prince 5(4) tableau (Hairer, Norsett & Wanner, "Solving ODEs I",
# dopri5): a_ij, the 5th-order weights (= the last row: FSAL), the error
# weights b - b_hat, and the 4th-order dense output d_i.
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176,
                           -5103 / 18656)
A71, A73, A74, A75, A76 = (35 / 384, 500 / 1113, 125 / 192, -2187 / 6784,
                           11 / 84)
E1, E3, E4, E5, E6, E7 = (71 / 57600, -71 / 16695, 71 / 1920,
                          -17253 / 339200, 22 / 525, -1 / 40)
D1, D3, D4, D5, D6, D7 = (-12715105075 / 11282082432,
                          87487479700 / 32700410799,
                          -10690763975 / 1880347072,
                          701980252875 / 199316789632,
                          -1453857185 / 822651844, 69997945 / 29380423)


@numba.njit(cache=True, nogil=True)
def _dopri_child(q, dq, tau, duration, max_step, tolerance, inertia, beta,
                 ggamma, lower, upper, max_speed, w, goal, goal_dt,
                 out_goal_time):
    """Integrate one child in place with error-controlled Dormand-Prince
    5(4): each accepted step's local error estimate is at most ``tolerance``
    (rad and rad/s, absolute, max norm), steps at most ``max_step`` s.
    Constraints are checked at every accepted step. Where the COM comes
    near the top during a step, the goal is tested on the dense output every
    ``goal_dt`` s, and integration stops at the first time it is met (the
    time goes to ``out_goal_time[0]``). Returns (status, accepted steps):
    status -1 if a constraint was violated, 1 at the goal, 0 otherwise."""
    n = q.shape[0]
    sn = np.empty(n)
    cs = np.empty(n)
    L = np.empty((n, n))
    rhs = np.empty(n)
    # stage velocities v_i and accelerations a_i (d/dt of q and q')
    v1, v2, v3, v4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    v5, v6, v7 = np.empty(n), np.empty(n), np.empty(n)
    a1, a2, a3, a4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    a5, a6, a7 = np.empty(n), np.empty(n), np.empty(n)
    qs = np.empty(n)
    x = np.empty(n)        # q at the step start; dq holds q' there
    for i in range(n):
        x[i] = q[i]
        v1[i] = dq[i]
    _accel(x, v1, tau, inertia, beta, ggamma, a1, sn, cs, L, rhs)
    # first step: no joint should turn much more than 0.1 rad
    speed = 1e-9
    for i in range(n):
        speed = max(speed, abs(v1[i]) + abs(a1[i]) * max_step)
    h = min(max_step, duration, 0.1 / speed)
    t = 0.0
    accepted = 0
    near = goal[0] + 0.5   # rad from the top: scan the step for the goal
    top0 = _com_top_distance(x, w) if goal[4] != 0.0 else np.pi
    while t < duration * (1.0 - 1e-12):
        h = min(h, duration - t)
        for i in range(n):
            qs[i] = x[i] + h * A21 * v1[i]
            v2[i] = v1[i] + h * A21 * a1[i]
        _accel(qs, v2, tau, inertia, beta, ggamma, a2, sn, cs, L, rhs)
        for i in range(n):
            qs[i] = x[i] + h * (A31 * v1[i] + A32 * v2[i])
            v3[i] = v1[i] + h * (A31 * a1[i] + A32 * a2[i])
        _accel(qs, v3, tau, inertia, beta, ggamma, a3, sn, cs, L, rhs)
        for i in range(n):
            qs[i] = x[i] + h * (A41 * v1[i] + A42 * v2[i] + A43 * v3[i])
            v4[i] = v1[i] + h * (A41 * a1[i] + A42 * a2[i] + A43 * a3[i])
        _accel(qs, v4, tau, inertia, beta, ggamma, a4, sn, cs, L, rhs)
        for i in range(n):
            qs[i] = x[i] + h * (A51 * v1[i] + A52 * v2[i] + A53 * v3[i]
                                + A54 * v4[i])
            v5[i] = v1[i] + h * (A51 * a1[i] + A52 * a2[i] + A53 * a3[i]
                                 + A54 * a4[i])
        _accel(qs, v5, tau, inertia, beta, ggamma, a5, sn, cs, L, rhs)
        for i in range(n):
            qs[i] = x[i] + h * (A61 * v1[i] + A62 * v2[i] + A63 * v3[i]
                                + A64 * v4[i] + A65 * v5[i])
            v6[i] = v1[i] + h * (A61 * a1[i] + A62 * a2[i] + A63 * a3[i]
                                 + A64 * a4[i] + A65 * a5[i])
        _accel(qs, v6, tau, inertia, beta, ggamma, a6, sn, cs, L, rhs)
        for i in range(n):   # the 5th-order solution
            qs[i] = x[i] + h * (A71 * v1[i] + A73 * v3[i] + A74 * v4[i]
                                + A75 * v5[i] + A76 * v6[i])
            v7[i] = v1[i] + h * (A71 * a1[i] + A73 * a3[i] + A74 * a4[i]
                                 + A75 * a5[i] + A76 * a6[i])
        # FSAL: the derivative there starts the next step; sn and cs are
        # then the sin and cos of its absolute angles
        _accel(qs, v7, tau, inertia, beta, ggamma, a7, sn, cs, L, rhs)
        err = 0.0
        for i in range(n):
            eq = abs(h * (E1 * v1[i] + E3 * v3[i] + E4 * v4[i] + E5 * v5[i]
                          + E6 * v6[i] + E7 * v7[i]))
            ev = abs(h * (E1 * a1[i] + E3 * a3[i] + E4 * a4[i] + E5 * a5[i]
                          + E6 * a6[i] + E7 * a7[i]))
            e = max(eq, ev)
            if not e <= err:
                err = e if e == e else np.inf   # NaN: reject
        if err > tolerance:
            # rejected: shrink by the 5th-root rule (safety 0.9, >= x0.2)
            h *= max(0.2, 0.9 * (tolerance / err) ** 0.2) if err < np.inf \
                else 0.2
            if h < 1e-9:
                return -1, accepted
            continue
        accepted += 1
        if not _within(qs, v7, lower, upper, max_speed):
            return -1, accepted
        if goal[4] != 0.0:
            s_w = 0.0
            c_w = 0.0
            for i in range(n):
                s_w += w[i] * sn[i]
                c_w += w[i] * cs[i]
            top1 = np.pi - abs(np.arctan2(s_w, c_w))
            if min(top0, top1) < near:
                samples = max(1, int(np.ceil(h / goal_dt - 1e-9)))
                for j in range(1, samples + 1):
                    u = j / samples
                    _dense(x, v1, qs, v7, h, u, v1, v3, v4, v5, v6, v7,
                           a1, a3, a4, a5, a6, a7, rhs, L[0])
                    if _at_goal(rhs, L[0], w, goal):
                        for i in range(n):
                            q[i] = rhs[i]
                            dq[i] = L[0, i]
                        out_goal_time[0] = t + u * h
                        return 1, accepted
            top0 = top1
        t += h
        for i in range(n):
            x[i] = qs[i]
            v1[i] = v7[i]
            a1[i] = a7[i]
        h *= min(5.0, max(0.2, 0.9 * (tolerance / max(err, 1e-300)) ** 0.2))
        h = min(h, max_step)
    for i in range(n):
        q[i] = x[i]
        dq[i] = v1[i]
    return 0, accepted


@numba.njit(cache=True, nogil=True)
def _dense(q0, dq0, q1, dq1, h, u, v1, v3, v4, v5, v6, v7, a1, a3, a4, a5,
           a6, a7, out_q, out_dq):
    """Dormand-Prince 4th-order dense output at t0 + u h (Hairer's contd5):
    y0 + u (r1 + (1 - u) (r2 + u (r3 + (1 - u) r4)))."""
    for i in range(q0.shape[0]):
        for part in range(2):
            if part == 0:
                y0, y1, k1, k7 = q0[i], q1[i], v1[i], v7[i]
                dd = (D1 * v1[i] + D3 * v3[i] + D4 * v4[i] + D5 * v5[i]
                      + D6 * v6[i] + D7 * v7[i])
            else:
                y0, y1, k1, k7 = dq0[i], dq1[i], a1[i], a7[i]
                dd = (D1 * a1[i] + D3 * a3[i] + D4 * a4[i] + D5 * a5[i]
                      + D6 * a6[i] + D7 * a7[i])
            r1 = y1 - y0
            r2 = h * k1 - r1
            r3 = r1 - h * k7 - r2
            r4 = h * dd
            y = y0 + u * (r1 + (1.0 - u) * (r2 + u * (r3 + (1.0 - u) * r4)))
            if part == 0:
                out_q[i] = y
            else:
                out_dq[i] = y


@numba.njit(parallel=True, cache=True, nogil=True)
def _dopri_children(q, dq, tau, duration, max_step, tolerance, inertia, beta,
                    ggamma, lower, upper, max_speed, w, goal, goal_dt, status,
                    counts, goal_time):
    for c in numba.prange(q.shape[0]):
        st, cnt = _dopri_child(q[c], dq[c], tau[c], duration, max_step,
                               tolerance, inertia, beta, ggamma, lower, upper,
                               max_speed, w, goal, goal_dt,
                               goal_time[c:c + 1])
        status[c] = st
        counts[c] = cnt


NO_GOAL = np.zeros(5)


def goal_vector(theta_tolerance, r_min, straight_tolerance=np.inf,
                speed_tolerance=np.inf):
    """The goal test of :func:`simulate_batch` (COM angle and radius)."""
    return np.array([theta_tolerance, r_min, straight_tolerance,
                     speed_tolerance, 1.0])


def simulate_batch(p: ChainParams, q, dq, tau, *, duration: float,
                   substep: float, integrator: str = 'rk4',
                   tolerance: float = 1e-5, angle_step: float = np.inf,
                   lower=None, upper=None, max_speed: float = np.inf,
                   goal=NO_GOAL, goal_dt: float = 0.005):
    """Integrate children (C,) with tau (C, n) held for ``duration`` s.

    integrator='rk4': classical RK4 in substeps of at most ``substep`` s, and
    shorter where a joint would turn more than ``angle_step`` rad per
    substep; constraints and the goal are tested at every substep.
    integrator='dopri5': Dormand-Prince 5(4) with each step's local error
    estimate below ``tolerance`` (rad, rad/s) and steps of at most
    ``substep`` s; constraints tested at every step, the goal on the dense
    output every ``goal_dt`` s wherever the COM comes near the top.

    Returns (q, dq, ok, goal_time, counts): ok is False where a state left
    [lower, upper] (rad, per joint; default: the joint limits), a joint
    turned faster than ``max_speed`` (rad/s), or went non-finite;
    goal_time[c] > 0 (s from the start) where child c met ``goal`` (a
    :func:`goal_vector`) and stopped there; counts[c] is child c's number of
    (accepted) integration steps.
    """
    q = np.array(q, dtype=float, order='C', copy=True)
    dq = np.array(dq, dtype=float, order='C', copy=True)
    tau = np.ascontiguousarray(tau, dtype=float)
    lower = -p.position_limits if lower is None else np.asarray(lower, float)
    upper = p.position_limits if upper is None else np.asarray(upper, float)
    status = np.empty(q.shape[0], dtype=np.int64)
    counts = np.empty(q.shape[0], dtype=np.int64)
    goal = np.asarray(goal, dtype=float)
    if integrator == 'dopri5':
        goal_time = np.zeros(q.shape[0])
        _dopri_children(q, dq, tau, float(duration), float(substep),
                        float(tolerance), p.inertia, p.beta,
                        p.ggamma, lower, upper, float(max_speed),
                        p.com_weights, goal, float(goal_dt), status, counts,
                        goal_time)
        return q, dq, status >= 0, goal_time, counts
    if integrator != 'rk4':
        raise ValueError(f"integrator: must be 'rk4' or 'dopri5', got "
                         f"{integrator!r}")
    base = max(1, int(np.ceil(duration / substep - 1e-9)))
    _simulate_children(q, dq, tau, float(duration), base, float(angle_step),
                       p.inertia, p.beta, p.ggamma, lower, upper,
                       float(max_speed), p.com_weights, goal, status, counts)
    goal_time = np.maximum(status, 0) * (duration / counts)
    return q, dq, status >= 0, goal_time, counts


def simulate_dense(p: ChainParams, q0, dq0, tau, *, duration: float,
                   substeps: int, refine: int = 1):
    """One segment of ``substeps`` x ``refine`` RK4 steps, every
    ``refine``-th recorded: (substeps+1, n) q and dq, from q0."""
    substeps, refine = int(substeps), max(1, int(refine))
    dt = duration / (substeps * refine)
    q = np.array(q0, dtype=float)
    dq = np.array(dq0, dtype=float)
    rec_q = np.empty((substeps * refine, p.n))
    rec_dq = np.empty((substeps * refine, p.n))
    inf = np.full(p.n, np.inf)
    _rk4_child(q, dq, np.ascontiguousarray(tau, dtype=float), dt,
               substeps * refine, p.inertia, p.beta, p.ggamma,
               -inf, inf, np.inf, p.com_weights, NO_GOAL, True, rec_q, rec_dq)
    return (np.vstack([q0, rec_q[refine - 1::refine]]),
            np.vstack([dq0, rec_dq[refine - 1::refine]]))


def substep_count(p: ChainParams, q, dq, tau, *, duration: float,
                  substep: float, angle_step: float) -> int:
    """RK4 substeps for one segment: at least duration / substep, and enough
    that no joint is expected to turn more than ``angle_step`` rad in one."""
    base = max(1, int(np.ceil(duration / substep - 1e-9)))
    return int(_substep_count(np.asarray(q, float), np.asarray(dq, float),
                              np.ascontiguousarray(tau, dtype=float),
                              float(duration), base, float(angle_step),
                              p.inertia, p.beta, p.ggamma))


@numba.njit(cache=True, nogil=True)
def _accel_batch(q, dq, tau, inertia, beta, ggamma, out):
    n = q.shape[1]
    th = np.empty(n)
    om = np.empty(n)
    Mth = np.empty((n, n))
    rhs = np.empty(n)
    for b in range(q.shape[0]):
        _accel(q[b], dq[b], tau[b], inertia, beta, ggamma, out[b], th, om,
               Mth, rhs)


def forward_dynamics_batch(p: ChainParams, q, dq, tau) -> np.ndarray:
    """q'' (B, n) of the numba kernel, for tests and the dense plan output."""
    q = np.ascontiguousarray(q, dtype=float)
    out = np.empty_like(q)
    _accel_batch(q, np.ascontiguousarray(dq, dtype=float),
                 np.ascontiguousarray(tau, dtype=float), p.inertia, p.beta,
                 p.ggamma, out)
    return out


def warm_up(p: ChainParams) -> None:
    """Compile (or load from numba's disk cache) the kernels a search and
    its plan output run, with the argument types they are run with: the
    planner node calls it before it serves, ``make setup`` to fill the
    cache (tools/warm_numba.py)."""
    n = p.n
    tau = np.zeros((1, n))
    for integrator in ('dopri5', 'rk4'):
        simulate_batch(p, np.zeros((1, n)), np.zeros((1, n)), tau,
                       duration=0.01, substep=0.01, integrator=integrator)
    simulate_dense(p, np.zeros(n), np.zeros(n), tau[0], duration=0.01,
                   substeps=1)
    substep_count(p, np.zeros(n), np.zeros(n), tau[0], duration=0.01,
                  substep=0.01, angle_step=0.25)
    forward_dynamics_batch(p, np.zeros((1, n)), np.zeros((1, n)), tau)
