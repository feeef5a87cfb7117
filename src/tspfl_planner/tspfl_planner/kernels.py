"""Batch kernels for the search: whole depths of the tree at once.

The reference dynamics is Pinocchio (``tspfl_sim.dynamics``); these kernels
compute the same quantities for a planar chain in closed form, for many
states at a time, and are tested against it (``test/test_kernels.py``).

Closed form, in absolute link angles theta = S q (S lower-triangular ones):

    a[k, i]  lever of link k's COM about joint i: l_i (i < k), c_k (i = k), 0
    beta_ij = sum_k m_k a[k,i] a[k,j]        gamma_i = sum_k m_k a[k,i]
    M_theta[i,j] = I_i delta_ij + beta_ij cos(theta_i - theta_j)
    h_theta[i]   = sum_j beta_ij sin(theta_i - theta_j) theta_j'^2
    phi_theta[i] = g gamma_i sin(theta_i)
    M_theta theta'' + h_theta + phi_theta = S^-T tau,
    (S^-T tau)_i = tau_i - tau_(i+1)

and in relative angles M = S^T M_theta S, h + phi = S^T (h_theta + phi_theta).
A chain point p = sum_i w_i (sin theta_i, cos theta_i) (horizontal, downward)
is the COM for w = gamma / m_total and the tip for w = l.

Two layers: node-level maps (the PFL law at each node, vectorized numpy over
the nodes of a depth: a few hundred small matrices) and child simulation
(numba, parallel over the tens of thousands of children of a depth, RK4 with
the torque held over the step, constraints checked at every substep).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from tspfl_sim.model import Robot


@dataclass(frozen=True)
class ChainParams:
    """Closed-form constants of a planar chain (see module docstring)."""
    n: int
    inertia: np.ndarray       # (n,) kg m^2 about each link COM
    beta: np.ndarray          # (n, n) kg m^2
    gamma: np.ndarray         # (n,) kg m
    lengths: np.ndarray       # (n,) m
    gravity: float            # m/s^2
    total_mass: float         # kg
    passive: np.ndarray       # (m,) joint indices
    actuated: np.ndarray      # (l,) joint indices
    torque_limits: np.ndarray  # (l,) N m
    position_limits: np.ndarray  # (n,) rad, inf where unlimited

    @property
    def com_weights(self) -> np.ndarray:
        return self.gamma / self.total_mass


def chain_params(robot: Robot) -> ChainParams:
    s = robot.spec
    n = s.n
    a = np.zeros((n, n))
    for k in range(n):
        a[k, :k] = s.lengths[:k]
        a[k, k] = s.com_distances[k]
    m = np.array(s.masses)
    beta = np.einsum('k,ki,kj->ij', m, a, a)
    gamma = m @ a
    plim = (np.full(n, np.inf) if s.position_limits is None
            else np.array(s.position_limits))
    return ChainParams(n=n, inertia=np.array(s.inertias), beta=beta,
                       gamma=gamma, lengths=np.array(s.lengths),
                       gravity=s.gravity, total_mass=float(m.sum()),
                       passive=robot.passive.copy(),
                       actuated=robot.actuated.copy(),
                       torque_limits=np.array(s.torque_limits),
                       position_limits=plim)


# --- node-level: vectorized numpy over B states -----------------------------

def _absolute(q, dq):
    return np.cumsum(q, axis=-1), np.cumsum(dq, axis=-1)


def dynamics_batch(p: ChainParams, q, dq):
    """M (B, n, n) and h + phi (B, n) in relative coordinates."""
    th, om = _absolute(q, dq)
    diff = th[:, :, None] - th[:, None, :]
    Mth = p.beta * np.cos(diff) + np.diag(p.inertia)
    bias_th = (np.einsum('ij,bij,bj->bi', p.beta, np.sin(diff), om * om)
               + p.gravity * p.gamma * np.sin(th))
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
    return float(p.gravity * p.gamma.sum())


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
        Jbar = _jbar(M, J, P, A_) if P.size else J[:, :, A_]
        sigma = np.linalg.svd(Jbar, compute_uv=False)[:, -1]
        return NodeMaps(G, g, y, dy, sigma)
    if law != 'min_norm':
        raise ValueError(f'law: unknown {law!r}')
    M12, M21, M22 = (M[:, P][:, :, A_], M[:, A_][:, :, P], M[:, A_][:, :, A_])
    J1, J2 = J[:, :, P], J[:, :, A_]
    if P.size:
        M11inv = np.linalg.inv(M[:, P][:, :, P])
        K = M11inv @ M12
        k = (M11inv @ bias[:, P, None])[..., 0]
        Jbar = J2 - J1 @ K
        w0 = -drift + (J1 @ k[..., None])[..., 0]
        Mbar = M22 - M21 @ K
        bbar = bias[:, A_] - (M21 @ k[..., None])[..., 0]
    else:
        Jbar, w0, Mbar, bbar = J2, -drift, M22, bias[:, A_]
    Jpinv, sigma = _damped_right_pinv(Jbar, damping)
    G = Mbar @ Jpinv
    g = (G @ w0[..., None])[..., 0] + bbar
    return NodeMaps(G, g, y, dy, sigma)


def _jbar(M, J, P, A_):
    M11inv = np.linalg.inv(M[:, P][:, :, P])
    return J[:, :, A_] - J[:, :, P] @ (M11inv @ M[:, P][:, :, A_])


# --- child simulation: numba, parallel over children -------------------------

@numba.njit(cache=True, nogil=True)
def _accel(q, dq, tau, inertia, beta, ggamma, out, th, om, Mth, rhs):
    """q'' of one state into ``out`` (closed form above, Cholesky solve)."""
    # th and om hold sin and cos of the absolute angles; the differences'
    # sin and cos follow by the angle-difference identities (2n trig calls
    # instead of 2n^2).
    n = q.shape[0]
    acc_t = 0.0
    for i in range(n):
        acc_t += q[i]
        th[i] = np.sin(acc_t)
        om[i] = np.cos(acc_t)
    for i in range(n):
        tau_next = tau[i + 1] if i + 1 < n else 0.0
        r = tau[i] - tau_next - ggamma[i] * th[i]
        w_j = 0.0
        for j in range(n):
            w_j += dq[j]
            sin_d = th[i] * om[j] - om[i] * th[j]
            cos_d = om[i] * om[j] + th[i] * th[j]
            r -= beta[i, j] * sin_d * w_j * w_j
            Mth[i, j] = beta[i, j] * cos_d
        Mth[i, i] += inertia[i]
        rhs[i] = r
    # Cholesky factorization in place (lower triangle) and solve
    for j in range(n):
        s = Mth[j, j]
        for k in range(j):
            s -= Mth[j, k] * Mth[j, k]
        s = np.sqrt(s)
        Mth[j, j] = s
        for i in range(j + 1, n):
            t = Mth[i, j]
            for k in range(j):
                t -= Mth[i, k] * Mth[j, k]
            Mth[i, j] = t / s
    for i in range(n):
        t = rhs[i]
        for k in range(i):
            t -= Mth[i, k] * rhs[k]
        rhs[i] = t / Mth[i, i]
    for i in range(n - 1, -1, -1):
        t = rhs[i]
        for k in range(i + 1, n):
            t -= Mth[k, i] * rhs[k]
        rhs[i] = t / Mth[i, i]
    prev = 0.0
    for i in range(n):
        out[i] = rhs[i] - prev
        prev = rhs[i]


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
        _accel(q, dq, tau, inertia, beta, ggamma, k1, th, om, Mth, rhs)
        for i in range(n):
            qt[i] = q[i] + 0.5 * dt * dq[i]
            vt[i] = dq[i] + 0.5 * dt * k1[i]
        _accel(qt, vt, tau, inertia, beta, ggamma, k2, th, om, Mth, rhs)
        # stage velocities: v1 = dq, v2 = dq + dt/2 k1, v3 = dq + dt/2 k2,
        # v4 = dq + dt k3
        for i in range(n):
            qt[i] = q[i] + 0.5 * dt * (dq[i] + 0.5 * dt * k1[i])
            vt[i] = dq[i] + 0.5 * dt * k2[i]
        _accel(qt, vt, tau, inertia, beta, ggamma, k3, th, om, Mth, rhs)
        for i in range(n):
            qt[i] = q[i] + dt * (dq[i] + 0.5 * dt * k2[i])
            vt[i] = dq[i] + dt * k3[i]
        _accel(qt, vt, tau, inertia, beta, ggamma, k4, th, om, Mth, rhs)
        ok = True
        for i in range(n):
            v1 = dq[i]
            v2 = dq[i] + 0.5 * dt * k1[i]
            v3 = dq[i] + 0.5 * dt * k2[i]
            v4 = dq[i] + dt * k3[i]
            q[i] += dt / 6.0 * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
            dq[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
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


NO_GOAL = np.zeros(5)


def goal_vector(theta_tolerance, r_min, straight_tolerance=np.inf,
                speed_tolerance=np.inf):
    """The goal test of :func:`simulate_batch` (COM angle and radius)."""
    return np.array([theta_tolerance, r_min, straight_tolerance,
                     speed_tolerance, 1.0])


def simulate_batch(p: ChainParams, q, dq, tau, *, duration: float,
                   substep: float, angle_step: float = np.inf, lower=None,
                   upper=None, max_speed: float = np.inf, goal=NO_GOAL):
    """RK4 with tau (C, n) held for ``duration`` s in substeps of at most
    ``substep`` s, and shorter where a joint would turn more than
    ``angle_step`` rad per substep. Returns (q, dq, ok, steps, counts):
    ok is False where a state left [lower, upper] (rad, per joint; default:
    the joint limits), a joint turned faster than ``max_speed`` (rad/s) at a
    substep, or went non-finite; counts[c] is child c's number of substeps
    (each duration / counts[c] s); steps[c] > 0 where child c met ``goal``
    (a :func:`goal_vector`) after that many substeps, and stopped there.
    """
    base = max(1, int(np.ceil(duration / substep - 1e-9)))
    q = np.array(q, dtype=float, order='C', copy=True)
    dq = np.array(dq, dtype=float, order='C', copy=True)
    tau = np.ascontiguousarray(tau, dtype=float)
    lower = -p.position_limits if lower is None else np.asarray(lower, float)
    upper = p.position_limits if upper is None else np.asarray(upper, float)
    status = np.empty(q.shape[0], dtype=np.int64)
    counts = np.empty(q.shape[0], dtype=np.int64)
    _simulate_children(q, dq, tau, float(duration), base, float(angle_step),
                       p.inertia, p.beta, p.gravity * p.gamma, lower, upper,
                       float(max_speed), p.com_weights,
                       np.asarray(goal, dtype=float), status, counts)
    return q, dq, status >= 0, np.maximum(status, 0), counts


def simulate_dense(p: ChainParams, q0, dq0, tau, *, duration: float,
                   substeps: int):
    """One segment of ``substeps`` RK4 steps, every one recorded: (k+1, n)
    q and dq, from q0."""
    substeps = int(substeps)
    dt = duration / substeps
    q = np.array(q0, dtype=float)
    dq = np.array(dq0, dtype=float)
    rec_q = np.empty((substeps, p.n))
    rec_dq = np.empty((substeps, p.n))
    inf = np.full(p.n, np.inf)
    _rk4_child(q, dq, np.ascontiguousarray(tau, dtype=float), dt, substeps,
               p.inertia, p.beta, p.gravity * p.gamma, -inf, inf, np.inf,
               p.com_weights, NO_GOAL, True, rec_q, rec_dq)
    return (np.vstack([q0, rec_q]), np.vstack([dq0, rec_dq]))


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
                 p.gravity * p.gamma, out)
    return out
