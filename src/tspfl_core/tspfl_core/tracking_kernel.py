"""The tracking law of ``tracking.tracking_control``, compiled (numba).

For the task spaces a plan can have (a chain point's polar coordinates,
``task_space.PointPolar``: theta_com, r_com, theta_end, r_end) the whole law
at one state is a few hundred floating-point operations: the closed-form
dynamics (``tspfl_core.chain``), the point's kinematics, the passive joints
eliminated (eq. 6), Jbar's damped pseudo-inverse from its 1 x 1 or 2 x 2
Gram matrix, Theorem 2's null-space term and the feed-forward bracket of
``tracking.py``. Compiled, a call costs a few microseconds (7.8 us with
``TrackingLaw`` around it, against 54 us for the same law through Pinocchio
and numpy: ``bench/bench_pfl.py``), on the control loop's critical path.

``track`` follows ``pfl.pfl_map``'s closed-form path operation for
operation where it can, so the two agree to round-off; it answers
``STATUS_FALLBACK`` where ``pfl_map`` would leave its closed form (an
ill-conditioned Jbar, rank loss), and the caller then runs the reference
law (``tracking.TrackingLaw``). The tests hold it to ``tracking_control``
(``test/test_tracking_kernel.py``).
"""

from __future__ import annotations

import numba
import numpy as np

from tspfl_core.chain import dynamics_into

STATUS_OK = 0
STATUS_FALLBACK = 1      # leave it to the reference law

ANGLE, RADIUS = 0, 1     # codes of ``coords``


@numba.njit(cache=True, nogil=True)
def _product(A, B):
    """A B, summed in index order (small matrices)."""
    out = np.empty((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for k in range(B.shape[1]):
            t = 0.0
            for j in range(A.shape[1]):
                t += A[i, j] * B[j, k]
            out[i, k] = t
    return out


def _signature():
    """track's argument types, declared so that it compiles once, at import
    (numba caches it on disk), and never again for an array of another
    memory layout in the middle of a control loop ('A': any layout)."""
    f8, i8, b1 = numba.float64, numba.int64, numba.boolean
    vec, mat = numba.types.Array(f8, 1, 'A'), numba.types.Array(f8, 2, 'A')
    ivec, bvec = numba.types.Array(i8, 1, 'A'), numba.types.Array(b1, 1, 'A')
    args = ((vec, vec, vec, mat, vec, ivec, ivec, vec, ivec, f8)   # chain
            + (vec,) * 7 + (mat, b1, vec, vec, f8, f8, b1, f8, f8, f8)
            + (vec, b1) + (vec,) * 6 + (bvec,))
    return numba.types.Tuple((i8, f8))(*args)


@numba.njit(_signature(), cache=True, nogil=True)
def track(q, dq, inertia, beta, ggamma, passive, actuated, w, coords,
          min_r2, y_d, dy_d, ddy_d, q_d, dq_d, ddq_d, tau_d, K, use_K, kp, kd,
          kp_joint, kd_joint, feedforward, damping, rank_threshold,
          min_ratio2, limits, clip, tau, tau_unclipped, v, y, dy, err,
          saturated):
    """The law at (q, dq) for one reference sample; writes tau, tau_unclipped
    (n,), v, y, dy, err (p,) and saturated (n,). Returns (status,
    sigma_min). ``coords`` (p,) holds ANGLE / RADIUS; ``limits`` (l,) the
    actuated torque limits; ``K`` (p, 2n) is read when ``use_K``. Arrays
    of other sizes: STATUS_FALLBACK, nothing read."""
    n = q.shape[0]
    p = coords.shape[0]
    m = passive.shape[0]
    l = actuated.shape[0]
    # nothing below checks an index: every size first
    if not (dq.shape[0] == n and inertia.shape[0] == n and beta.shape[0] == n
            and beta.shape[1] == n and ggamma.shape[0] == n
            and w.shape[0] == n and m + l == n and y_d.shape[0] == p
            and dy_d.shape[0] == p and ddy_d.shape[0] == p
            and q_d.shape[0] == n and dq_d.shape[0] == n
            and ddq_d.shape[0] == n and tau_d.shape[0] == n
            and (not use_K or (K.shape[0] == p and K.shape[1] == 2 * n))
            and kp.shape[0] == p and kd.shape[0] == p
            and limits.shape[0] == l and tau.shape[0] == n
            and tau_unclipped.shape[0] == n and v.shape[0] == p
            and y.shape[0] == p and dy.shape[0] == p and err.shape[0] == p
            and saturated.shape[0] == n):
        return STATUS_FALLBACK, 0.0
    M = np.empty((n, n))
    bias = np.empty(n)
    sn = np.empty(n)
    cs = np.empty(n)
    om = np.empty(n)
    dynamics_into(q, dq, inertia, beta, ggamma, M, bias, sn, cs, om)

    # the point (s, d) = sum w_i (sin, cos) theta_i, its rate, its drift
    # (acceleration at q'' = 0) and its Jacobian in relative angles
    s = 0.0
    d = 0.0
    ds = 0.0
    dd = 0.0
    dds0 = 0.0
    ddd0 = 0.0
    for i in range(n):
        s += w[i] * sn[i]
        d += w[i] * cs[i]
        ds += w[i] * cs[i] * om[i]
        dd -= w[i] * sn[i] * om[i]
        dds0 -= w[i] * sn[i] * om[i] * om[i]
        ddd0 -= w[i] * cs[i] * om[i] * om[i]
    Js = np.empty(n)
    Jd = np.empty(n)
    acc_s = 0.0
    acc_d = 0.0
    for i in range(n - 1, -1, -1):
        acc_s += w[i] * cs[i]
        acc_d -= w[i] * sn[i]
        Js[i] = acc_s
        Jd[i] = acc_d
    r2 = s * s + d * d
    if not r2 > min_r2:         # at the pivot: the reference law refuses it
        return STATUS_FALLBACK, 0.0
    r = np.sqrt(r2)
    c = d * ds - s * dd
    e = s * ds + d * dd
    J = np.empty((p, n))
    drift = np.empty(p)
    for k in range(p):
        if coords[k] == ANGLE:
            y[k] = np.arctan2(s, d)
            dy[k] = c / r2
            drift[k] = (d * dds0 - s * ddd0) / r2 - 2.0 * c * e / (r2 * r2)
            a_s, a_d = d / r2, -s / r2
        else:
            y[k] = r
            dy[k] = e / r
            drift[k] = ((s * dds0 + d * ddd0 + ds * ds + dd * dd) / r
                        - e * e / (r2 * r))
            a_s, a_d = s / r, d / r
        for j in range(n):
            J[k, j] = a_s * Js[j] + a_d * Jd[j]

    # eliminate the passive joints (eq. 6): X = M11^-1 [M12 | b1],
    # Jbar = J2 - J1 X12, w0 = -drift + J1 x, Mbar = M22 - M21 X12,
    # bbar = b2 - M21 x (Cholesky of M11)
    Jbar = np.empty((p, l))
    w0 = np.empty(p)
    Mbar = np.empty((l, l))
    bbar = np.empty(l)
    X = np.empty((m, l + 1))
    if m > 0:
        Lc = np.empty((m, m))
        for a in range(m):
            for b in range(a + 1):
                t = M[passive[a], passive[b]]
                for k in range(b):
                    t -= Lc[a, k] * Lc[b, k]
                if a == b:
                    Lc[a, a] = np.sqrt(t)
                else:
                    Lc[a, b] = t / Lc[b, b]
        for col in range(l + 1):
            for a in range(m):
                t = (M[passive[a], actuated[col]] if col < l
                     else bias[passive[a]])
                for k in range(a):
                    t -= Lc[a, k] * X[k, col]
                X[a, col] = t / Lc[a, a]
            for a in range(m - 1, -1, -1):
                t = X[a, col]
                for k in range(a + 1, m):
                    t -= Lc[k, a] * X[k, col]
                X[a, col] = t / Lc[a, a]
    for k in range(p):
        t = -drift[k]
        for a in range(m):
            t += J[k, passive[a]] * X[a, l]
        w0[k] = t
        for j in range(l):
            t = J[k, actuated[j]]
            for a in range(m):
                t -= J[k, passive[a]] * X[a, j]
            Jbar[k, j] = t
    for i in range(l):
        t = bias[actuated[i]]
        for a in range(m):
            t -= M[actuated[i], passive[a]] * X[a, l]
        bbar[i] = t
        for j in range(l):
            t = M[actuated[i], actuated[j]]
            for a in range(m):
                t -= M[actuated[i], passive[a]] * X[a, j]
            Mbar[i, j] = t

    # Jbar's damped right inverse Q = Jbar^T (Jbar Jbar^T + lambda^2 I)^-1
    # and sigma_min from the Gram matrix (pfl._gram_inverse)
    lam2 = damping * damping
    Gi = np.empty((p, p))
    if p == 1:
        s2 = 0.0
        for j in range(l):
            s2 += Jbar[0, j] * Jbar[0, j]
        if not s2 > 0.0:
            return STATUS_FALLBACK, 0.0
        sigma_min = np.sqrt(s2)
        Gi[0, 0] = 1.0 / (s2 + lam2)
    elif p == 2 and l >= 2:
        g00 = 0.0
        g01 = 0.0
        g11 = 0.0
        for j in range(l):
            g00 += Jbar[0, j] * Jbar[0, j]
            g01 += Jbar[0, j] * Jbar[1, j]
            g11 += Jbar[1, j] * Jbar[1, j]
        det = g00 * g11 - g01 * g01
        tr = g00 + g11
        if not det > min_ratio2 * tr * tr:
            return STATUS_FALLBACK, 0.0
        smax2 = 0.5 * tr + np.sqrt(max(0.25 * tr * tr - det, 0.0))
        sigma_min = np.sqrt(det / smax2)
        g00 += lam2
        g11 += lam2
        det_d = g00 * g11 - g01 * g01
        Gi[0, 0] = g11 / det_d
        Gi[0, 1] = -g01 / det_d
        Gi[1, 0] = -g01 / det_d
        Gi[1, 1] = g00 / det_d
    else:
        return STATUS_FALLBACK, 0.0
    if not sigma_min >= rank_threshold:
        return STATUS_FALLBACK, sigma_min
    Q = _product(Jbar.T, Gi)
    G = _product(Mbar, Q)

    # v: the plan's feedback on the whole state, or PD on y (angle errors
    # wrapped to (-pi, pi])
    for k in range(p):
        ek = y_d[k] - y[k]
        if coords[k] == ANGLE:
            ek = np.pi - (np.pi - ek) % (2.0 * np.pi)
        err[k] = ek
        if use_K:
            t = 0.0
            for j in range(n):
                t += K[k, j] * (q[j] - q_d[j])
            for j in range(n):
                t += K[k, n + j] * (dq[j] - dq_d[j])
            v[k] = ddy_d[k] - t
        else:
            v[k] = ddy_d[k] + kd[k] * (dy_d[k] - dy[k]) + kp[k] * ek

    # Theorem 2's reference for q2'' (null-space PD toward the plan's joints)
    ref = np.empty(l)
    for i in range(l):
        a = actuated[i]
        ref[i] = (ddq_d[a] + kd_joint * (dq_d[a] - dq[a])
                  + kp_joint * (q_d[a] - q[a]))
    # x -> Mbar (x - Q Jbar x): the torque of a null-space move x
    if feedforward:
        # tau_d + G (v - y_d'') + Mbar (I - Q Jbar) (ref - q2_d'')
        x = np.empty(l)
        for i in range(l):
            x[i] = ref[i] - ddq_d[actuated[i]]
    else:
        # G v + g with g = Mbar (Q w0 + (I - Q Jbar) ref) + bbar
        x = ref
    null = np.zeros(l)
    if l > p:
        Jx = np.empty(p)
        for k in range(p):
            t = 0.0
            for j in range(l):
                t += Jbar[k, j] * x[j]
            Jx[k] = t
        for j in range(l):
            t = 0.0
            for k in range(p):
                t += Q[j, k] * Jx[k]
            null[j] = x[j] - t
    if not feedforward:
        # c = Q w0 + (I - Q Jbar) ref: q2'' at v = 0
        for j in range(l):
            t = 0.0
            for k in range(p):
                t += Q[j, k] * w0[k]
            null[j] += t
    for i in range(l):
        a = actuated[i]
        t = 0.0
        u = 0.0
        for j in range(l):
            u += Mbar[i, j] * null[j]
        if feedforward:
            for k in range(p):
                t += G[i, k] * (v[k] - ddy_d[k])
            t += tau_d[a] + u
        else:
            for k in range(p):
                t += G[i, k] * v[k]
            t += u + bbar[i]
        tau_unclipped[a] = t
        saturated[a] = abs(t) > limits[i]
        if clip:                    # (NaN stays NaN: the caller tests it)
            if t > limits[i]:
                t = limits[i]
            elif t < -limits[i]:
                t = -limits[i]
        tau[a] = t
    for a in range(m):
        tau[passive[a]] = 0.0
        tau_unclipped[passive[a]] = 0.0
        saturated[passive[a]] = False
    return STATUS_OK, sigma_min
