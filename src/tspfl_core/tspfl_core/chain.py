"""The planar chain's dynamics in closed form, compiled (numba).

The reference dynamics is Pinocchio (``tspfl_core.dynamics``). A planar chain
of revolute joints also has a short closed form, and compiled it costs a
few hundred nanoseconds per evaluation instead of microseconds of Python
around each Pinocchio call. The simulator's physics step, the planner's
search (``tspfl_core.kernels``) and its closed-loop check use it; the
tests hold it to Pinocchio's crba, nonLinearEffects and aba
(``test/test_chain.py``, ``test/test_kernels.py``).

In absolute link angles theta = S q (S lower-triangular ones):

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

numba caches each compiled function on disk, checked against its own file
only: after changing this file, functions of other files that call into it
keep their stale machine code. The venv's activate script (as ``make
setup`` writes it) names the cache directory by a hash of every numba
source for that reason; outside it, delete the ``*.nbi``/``*.nbc`` files in
the packages' ``__pycache__`` after a change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from tspfl_core.model import Robot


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
    ggamma: np.ndarray        # (n,) N m, gravity * gamma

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
                       position_limits=plim, ggamma=s.gravity * gamma)


@numba.njit(cache=True, nogil=True)
def absolute_into(q, dq, sn, cs, om):
    """sin and cos of the absolute link angles theta = S q, and the absolute
    rates theta' = S q', into sn, cs, om (n,). Only these trig calls are
    needed: the differences' follow by the angle-difference identities
    (2n calls instead of 2n^2)."""
    a = 0.0
    rate = 0.0
    for i in range(q.shape[0]):
        a += q[i]
        rate += dq[i]
        sn[i] = np.sin(a)
        cs[i] = np.cos(a)
        om[i] = rate


@numba.njit(cache=True, nogil=True, inline='always')
def cholesky_solve_into(L, rhs):
    """Solve A x = rhs in place (x into ``rhs``) for a symmetric positive
    definite A (n, n) given by its lower triangle in ``L``, which is
    overwritten with A's Cholesky factor."""
    n = rhs.shape[0]
    for j in range(n):
        s = L[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        s = np.sqrt(s)
        L[j, j] = s
        inv = 1.0 / s
        for i in range(j + 1, n):
            t = L[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t * inv
    for i in range(n):
        t = rhs[i]
        for k in range(i):
            t -= L[i, k] * rhs[k]
        rhs[i] = t / L[i, i]
    for i in range(n - 1, -1, -1):
        t = rhs[i]
        for k in range(i + 1, n):
            t -= L[k, i] * rhs[k]
        rhs[i] = t / L[i, i]


@numba.njit(cache=True, nogil=True)
def accel(q, dq, tau, inertia, beta, ggamma, out, sn, cs, L, rhs):
    """q'' of one state into ``out`` (closed form above, Cholesky solve);
    sn, cs, rhs (n,) and L (n, n) are scratch."""
    # ``out`` holds the squared absolute rates until the solution is written
    n = q.shape[0]
    absolute_into(q, dq, sn, cs, out)
    for i in range(n):
        out[i] = out[i] * out[i]
    for i in range(n):
        r = tau[i] - ggamma[i] * sn[i]
        if i + 1 < n:
            r -= tau[i + 1]
        si = sn[i]
        ci = cs[i]
        for j in range(n):
            if j != i:
                r -= beta[i, j] * (si * cs[j] - ci * sn[j]) * out[j]
        rhs[i] = r
        for j in range(i):   # M_theta is symmetric: its lower triangle
            L[i, j] = beta[i, j] * (ci * cs[j] + si * sn[j])
        L[i, i] = beta[i, i] + inertia[i]
    cholesky_solve_into(L, rhs)
    prev = 0.0
    for i in range(n):
        out[i] = rhs[i] - prev
        prev = rhs[i]


@numba.njit(cache=True, nogil=True)
def rk4_step_into(q, dq, tau, dt, inertia, beta, ggamma, k1, k2, k3, k4,
                  qt, vt, sn, cs, L, rhs):
    """One classical RK4 step with tau held, q and dq updated in place;
    every other array (n,) or (n, n) is scratch."""
    n = q.shape[0]
    accel(q, dq, tau, inertia, beta, ggamma, k1, sn, cs, L, rhs)
    for i in range(n):
        qt[i] = q[i] + 0.5 * dt * dq[i]
        vt[i] = dq[i] + 0.5 * dt * k1[i]
    accel(qt, vt, tau, inertia, beta, ggamma, k2, sn, cs, L, rhs)
    # stage velocities: v1 = dq, v2 = dq + dt/2 k1, v3 = dq + dt/2 k2,
    # v4 = dq + dt k3
    for i in range(n):
        qt[i] = q[i] + 0.5 * dt * (dq[i] + 0.5 * dt * k1[i])
        vt[i] = dq[i] + 0.5 * dt * k2[i]
    accel(qt, vt, tau, inertia, beta, ggamma, k3, sn, cs, L, rhs)
    for i in range(n):
        qt[i] = q[i] + dt * (dq[i] + 0.5 * dt * k2[i])
        vt[i] = dq[i] + dt * k3[i]
    accel(qt, vt, tau, inertia, beta, ggamma, k4, sn, cs, L, rhs)
    for i in range(n):
        v1 = dq[i]
        v2 = dq[i] + 0.5 * dt * k1[i]
        v3 = dq[i] + 0.5 * dt * k2[i]
        v4 = dq[i] + dt * k3[i]
        q[i] += dt / 6.0 * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
        dq[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=True, nogil=True)
def _rk4_steps(q, dq, tau, dt, steps, inertia, beta, ggamma):
    n = q.shape[0]
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    qt, vt, sn, cs, rhs = (np.empty(n), np.empty(n), np.empty(n),
                           np.empty(n), np.empty(n))
    L = np.empty((n, n))
    for _ in range(steps):
        rk4_step_into(q, dq, tau, dt, inertia, beta, ggamma, k1, k2, k3, k4,
                      qt, vt, sn, cs, L, rhs)


def rk4_steps(p: ChainParams, q, dq, tau, dt: float, steps: int = 1):
    """(q, dq) after ``steps`` RK4 steps of ``dt`` s with tau (n,) held: the
    simulator's physics and the planner's closed-loop check (new arrays;
    the inputs are not changed)."""
    q = np.array(q, dtype=float)
    dq = np.array(dq, dtype=float)
    _rk4_steps(q, dq, np.ascontiguousarray(tau, dtype=float), float(dt),
               int(steps), p.inertia, p.beta, p.ggamma)
    return q, dq


@numba.njit(cache=True, nogil=True)
def dynamics_into(q, dq, inertia, beta, ggamma, M, bias, sn, cs, om):
    """M (n, n) and h + phi (n,) of one state, relative coordinates, into
    ``M`` and ``bias``; sn, cs, om (n,) scratch (left holding sin, cos and
    the absolute rates)."""
    n = q.shape[0]
    absolute_into(q, dq, sn, cs, om)
    for i in range(n):
        r = ggamma[i] * sn[i]
        for j in range(n):
            if j != i:
                r += beta[i, j] * (sn[i] * cs[j] - cs[i] * sn[j]) \
                    * om[j] * om[j]
            M[i, j] = beta[i, j] * (cs[i] * cs[j] + sn[i] * sn[j])
        M[i, i] = beta[i, i] + inertia[i]
        bias[i] = r
    # S^T X S: suffix sums over rows, then columns
    for i in range(n - 2, -1, -1):
        bias[i] += bias[i + 1]
        for j in range(n):
            M[i, j] += M[i + 1, j]
    for i in range(n):
        for j in range(n - 2, -1, -1):
            M[i, j] += M[i, j + 1]


def dynamics(p: ChainParams, q, dq):
    """(M (n, n), h + phi (n,)) at one state, for tests."""
    n = p.n
    M, bias = np.empty((n, n)), np.empty(n)
    dynamics_into(np.asarray(q, float), np.asarray(dq, float), p.inertia,
                  p.beta, p.ggamma, M, bias, np.empty(n), np.empty(n),
                  np.empty(n))
    return M, bias
