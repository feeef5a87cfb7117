"""Task-space partial feedback linearization (Shkolnik & Tedrake, Theorems 1, 2).

Pure functions of (robot, state, task, reference, options); no rclpy.

Typical use::

    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    sol = task_space_pfl(robot, q, dq, task, v, null_space='min_torque')
    sol.tau            # (n,) joint torques, exactly 0 on passive joints

Derivation (docs/design.md; P = passive, index 1; A = actuated, index 2):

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

Speed (bench/bench_pfl.py; target 50 us a law evaluation): the matrices are
tiny (p <= 2, n ~ 5), so the cost is numpy's per-call overhead, not flops.
The per-state path therefore uses ``a.dot(b)`` rather than ``a @ b`` (the
matmul ufunc's dispatch costs about twice the 2 x 4 product itself: 1.1 vs
0.5 us, numpy 2.4), slices instead of gathers when the passive joints lead,
and builds its frozen result objects without the dataclass ``__init__``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import pinocchio as pin

from tspfl_core.dynamics import check_state
from tspfl_core.model import Robot
from tspfl_core.task_space import (TaskSpace, TaskState, frozen_instance,
                                   task_error)

#: Null-space choices for Theorem 2.
NULL_SPACE_MODES = ('none', 'reference', 'min_torque')

#: sigma_min(Jbar) below this counts as rank loss (5) by default.
DEFAULT_RANK_THRESHOLD = 1e-6


@dataclass(frozen=True)
class PflMap:
    """The law at one state, affine in the task acceleration v (p,).

    q2''(v) = Q v + c (l,), tau_A(v) = G v + g (l,), q1''(v) = P v + e (m,).
    ``Jbar`` (p x l) is the reduced task Jacobian of (3); ``sigma_min`` its
    smallest singular value; ``rank_ok`` whether that clears the threshold
    (condition 5). With rank loss and no damping the map uses an
    SVD-truncated pseudo-inverse: y'' = v then does NOT hold, and callers
    must act on ``rank_ok``.
    """
    robot: Robot
    Q: np.ndarray
    c: np.ndarray
    G: np.ndarray
    g: np.ndarray
    task: TaskState
    sigma_min: float
    rank_ok: bool
    Jbar: np.ndarray
    X: Optional[np.ndarray] = None   # [K | k] = M11^-1 [M12 | h1 + phi1]
    Mbar: Optional[np.ndarray] = None  # (l x l) M22 - M21 K of (2) after (6)

    @property
    def P(self) -> np.ndarray:
        """(m x p): q1''(v) = P v + e, from (6): q1'' = -K q2'' - k."""
        if self.X is None:
            return np.zeros((0, self.Q.shape[1]))
        return -self.X[:, :-1] @ self.Q

    @property
    def e(self) -> np.ndarray:
        if self.X is None:
            return np.zeros(0)
        return -(self.X[:, :-1] @ self.c + self.X[:, -1])

    def ddq2(self, v) -> np.ndarray:
        return self.Q @ v + self.c

    def torque(self, v) -> np.ndarray:
        """(l,) actuated torques for task acceleration v."""
        return self.G @ v + self.g

    def ddq(self, v) -> np.ndarray:
        """(n,) all joint accelerations for task acceleration v."""
        out = np.empty(self.robot.n)
        ddq2 = self.Q @ v + self.c
        out[self.robot.actuated] = ddq2
        if self.X is not None:
            X = self.X
            out[self.robot.passive] = -(X[:, :-1] @ ddq2 + X[:, -1])   # (6)
        return out

    def least_torque_action(self) -> np.ndarray:
        """The v (p,) of least |tau| at this state: argmin |G v + g|."""
        return -np.linalg.lstsq(self.G, self.g, rcond=None)[0]


# Jbar is handled by the closed-form path below when p <= 2 and
# sigma_min^2 / sigma_max^2 >= this (condition number <= 1e3): the normal
# equations then lose at most ~1e-10 relative. Anything else (p > 2, rank
# loss, worse conditioning) goes through the SVD.
CLOSED_FORM_MIN_RATIO2 = 1e-6


def _eliminate_passive(robot: Robot, M, b, J, drift):
    """Substitute (6) into y'' and into (2).

    Returns Jbar (p x l), w0 (p,), Mbar (l x l), bbar (l,) and
    X = [K | k] = M11^-1 [M12 | h1 + phi1] (m x (l+1); None without passive
    joints), where b = h + phi and w = v + w0:

        Jbar = J2 - J1 K,   w0 = -J'q' + J1 k
        Mbar = M22 - M21 K, bbar = b2 - M21 k

    One (p + n) x (n + 1) array holds [J | J'q'] over [M | b], columns and
    the M rows reordered passive first (already so when
    ``robot.passive_leading``); a single product then eliminates the
    passive columns from every row (few small numpy calls: this runs on
    every law evaluation).
    """
    P = robot.passive
    if not P.size:
        return J, -drift, M, b, None
    m, n, p = P.size, robot.n, J.shape[0]
    aug = np.empty((p + n, n + 1))
    if robot.passive_leading:
        aug[:p, :n] = J
        aug[p:, :n] = M
        aug[p:, n] = b
    else:
        perm = robot.passive_first
        aug[:p, :n] = J.take(perm, 1)
        aug[p:, :n] = M.take(perm, 0).take(perm, 1)
        aug[p:, n] = b.take(perm)
    aug[:p, n] = drift
    if m == 1:
        X = aug[p:p + 1, 1:] / aug[p, 0]
    else:
        X = np.linalg.solve(aug[p:p + m, :m], aug[p:p + m, m:])
    R = aug[:, m:] - aug[:, :m].dot(X)   # passive rows of M become 0 here
    return R[:p, :-1], -R[:p, -1], R[p + m:, :-1], R[p + m:, -1], X


def _gram_inverse(A, damping: float, inverse: bool = True):
    """((A A^T + damping^2 I)^-1, sigma_min(A)) in closed form, for A with
    p <= 2 rows and at least as many columns, well conditioned
    (sigma_min^2 / sigma_max^2 >= CLOSED_FORM_MIN_RATIO2); None otherwise.
    With ``inverse=False`` the first entry is None (only sigma_min is
    wanted: the array is not built).

    A^T (A A^T)^-1 is then the right Moore-Penrose inverse of (3), and
    A^T (A A^T + damping^2 I)^-1 its damped version.
    """
    p, l = A.shape
    lam2 = damping * damping
    if p == 1 and l >= 1:
        s2 = float(A[0].dot(A[0]))
        if not s2 > 0.0:
            return None
        return (np.array([[1.0 / (s2 + lam2)]]) if inverse else None,
                math.sqrt(s2))
    if p == 2 and l >= 2:
        (a, b), (_, d) = A.dot(A.T).tolist()
        det = a * d - b * b
        tr = a + d
        if not det > CLOSED_FORM_MIN_RATIO2 * tr * tr:
            return None
        smax2 = 0.5 * tr + math.sqrt(max(0.25 * tr * tr - det, 0.0))
        sigma_min = math.sqrt(det / smax2)
        if not inverse:
            return None, sigma_min
        a += lam2
        d += lam2
        det_d = a * d - b * b
        Gi = np.array([[d / det_d, -b / det_d], [-b / det_d, a / det_d]])
        return Gi, sigma_min
    return None


def pfl_map(robot: Robot, q, dq, task: TaskSpace, *,
            null_space: str = 'none', ddq2_ref=None, alpha: float = 1.0,
            damping: float = 0.0,
            rank_threshold: float = DEFAULT_RANK_THRESHOLD) -> PflMap:
    """The task-space PFL law at (q, dq) as an affine map of v.

    Args:
        null_space: 'none' (Theorem 1, minimum norm q2''), 'reference'
            (Theorem 2, eq. 11 literally: ``alpha * (I - Jbar^+ Jbar)
            ddq2_ref`` with the same Jbar^+ as the task term, damped if
            ``damping`` > 0), or 'min_torque' (of all q2'' that give the
            same y'' as the minimum-norm law, damped or not, the one of
            least |tau|, for every v).
        ddq2_ref: (l,) rad/s^2, the lower-priority actuated-joint acceleration
            for 'reference'.
        alpha: weight of the null-space term for 'reference'.
        damping: lambda of the damped pseudo-inverse (0 = exact, eq. 3);
            > 0 keeps the law bounded near rank loss at the price of
            y'' - v = -lambda^2 (Jbar Jbar^T + lambda^2 I)^-1 w, i.e.
            |y'' - v| <= lambda^2 / (sigma_min^2 + lambda^2) |w|. With
            'reference' and damping, q2'' is the damped least-squares
            solution about alpha ddq2_ref, so y'' also moves by up to
            lambda^2 / (sigma_min^2 + lambda^2) |Jbar alpha ddq2_ref|.
        rank_threshold: sigma_min(Jbar) below this sets ``rank_ok = False``.

    Numerics: for p <= 2 and a well-conditioned Jbar (condition number up
    to 1e3) the pseudo-inverses are formed from closed-form 2 x 2 inverses
    (cheap); p > 2, rank loss or worse conditioning go through the SVD,
    which also gives the exact null-space basis used by 'min_torque' there.
    """
    if null_space not in NULL_SPACE_MODES:
        raise ValueError(f'null_space: unknown {null_space!r}; choose from '
                         f'{NULL_SPACE_MODES}')
    if not (math.isfinite(damping) and damping >= 0.0):
        raise ValueError(f'damping: must be finite and >= 0, got {damping}')
    q, dq = check_state(robot, q, dq)
    model, data = robot.model, robot.data
    # pin.crba returns M symmetrized from Python (tested on the pinned
    # version: test_dynamics.py); nonLinearEffects is h + phi.
    M = pin.crba(model, data, q)
    b = pin.nonLinearEffects(model, data, q, dq)
    ts = task.compute(robot, q, dq)             # q, dq checked above
    Jbar, w0, Mbar, bbar, X = _eliminate_passive(robot, M, b, ts.J, ts.drift)
    p, l = Jbar.shape
    min_torque = null_space == 'min_torque' and l > p
    Z = None
    # the undamped min-torque closed form needs only sigma_min of Jbar
    lazy = min_torque and damping == 0.0
    gram = _gram_inverse(Jbar, damping, inverse=not lazy)
    if gram is not None and gram[1] >= rank_threshold:
        Gi, sigma_min = gram
        if min_torque:
            out = _least_torque_closed_form(robot, q, Jbar, Mbar, bbar, w0,
                                            Gi, damping)
            if out is not None:
                return frozen_instance(
                    PflMap, robot=robot, Q=out[0], c=out[1], G=out[2],
                    g=out[3], task=ts, sigma_min=sigma_min, rank_ok=True,
                    Jbar=Jbar, X=X, Mbar=Mbar)
            if lazy:
                Gi = _gram_inverse(Jbar, damping)[0]
        Q = Jbar.T.dot(Gi)
    else:
        # SVD path. Z is an exact orthonormal basis of null(Jbar), empty
        # when p >= l.
        Uj, s, Vh = np.linalg.svd(Jbar)
        k = min(p, l)
        sigma_min = float(s[-1]) if p <= l else 0.0
        if damping > 0.0:
            inv_s = s / (s * s + damping * damping)
        else:
            inv_s = np.zeros_like(s)
            keep = s >= rank_threshold
            inv_s[keep] = 1.0 / s[keep]
        Q = (Vh[:k].T * inv_s) @ Uj[:, :k].T
        Z = Vh[k:].T
    # Theorem 1 (3): q2'' = Jbar^+ (v + w0) = Q v + c
    c = Q.dot(w0)
    if null_space == 'reference' and l > p:
        if ddq2_ref is None:
            raise ValueError("ddq2_ref: needed for null_space='reference'")
        ref = np.asarray(ddq2_ref, dtype=float)
        # (finite-sum test first, as in check_state: this runs on every
        # control cycle)
        if ref.shape != (l,) or (not math.isfinite(sum(ref.tolist()))
                                 and not np.isfinite(ref).all()):
            raise ValueError(f'ddq2_ref: need {l} finite values, got {ref}')
        # (11): + alpha (I - Jbar^+ Jbar) ddq2_ref (x * 1.0 is x, bit for
        # bit: the product is skipped for the usual alpha = 1)
        null = ref - Q @ (Jbar @ ref)
        c = c + (null if alpha == 1.0 else alpha * null)
    # (6) into (2): tau = Mbar q2'' + bbar
    G = Mbar.dot(Q)
    g = Mbar.dot(c) + bbar
    if min_torque:
        Q, c, G, g = _least_torque_lstsq(Jbar, Mbar, bbar, Q, c, G, g, Z)
    return frozen_instance(PflMap, robot=robot, Q=Q, c=c, G=G, g=g, task=ts,
                           sigma_min=sigma_min,
                           rank_ok=sigma_min >= rank_threshold, Jbar=Jbar,
                           X=X, Mbar=Mbar)


# Theorem 2 with the null-space term of least |tau|, for every v.
#
# q2'' may range over q2''_0(v) + null(Jbar) (q2''_0: the minimum-norm law)
# without changing y''. Then tau = Mbar q2'' + bbar ranges over
# tau_0(v) + Mbar null(Jbar), and Mbar null(Jbar) = null(H) with
# H = Jbar Mbar^-1 (p x l). So the least |tau| is the minimum-norm solution
# of H tau = Jbar q2''_0(v) + H bbar, tau = H^+ (Jbar q2''_0(v) + H bbar),
# and q2'' = Mbar^-1 (tau - bbar). Jbar q2''_0(v) = D (v + w0) with
# D = Jbar Jbar^+ = I - lambda^2 (Jbar Jbar^T + lambda^2 I)^-1 (= I
# undamped). Mbar^-1 = (M^-1)_AA, the inverse of a Schur complement, comes
# from Pinocchio.

def _least_torque_closed_form(robot, q, Jbar, Mbar, bbar, w0, Gi, damping):
    """(Q, c, G, g) of least torque, or None when H is poorly conditioned."""
    Minv = pin.computeMinverse(robot.model, robot.data, q)
    if robot.passive_leading:
        m = robot.passive.size
        Mbar_inv = Minv[m:, m:]
    else:
        A = robot.actuated
        Mbar_inv = Minv.take(A, 0).take(A, 1)
    H = Jbar.dot(Mbar_inv)
    gram = _gram_inverse(H, 0.0)
    if gram is None:
        return None
    Hp = H.T.dot(gram[0])
    if damping > 0.0:
        D = np.eye(Jbar.shape[0]) - (damping * damping) * Gi
        G = Hp.dot(D)
        g = Hp.dot(D.dot(w0) + H.dot(bbar))
    else:
        G = Hp
        g = Hp.dot(w0 + H.dot(bbar))
    return Mbar_inv.dot(G), Mbar_inv.dot(g - bbar), G, g


def _least_torque_lstsq(Jbar, Mbar, bbar, Q, c, G, g, Z):
    """The same, from an exact basis Z of null(Jbar) (SVD if not given):
    z = argmin |tau_0(v) + Mbar Z z|, affine in v."""
    p = Jbar.shape[0]
    if Z is None:
        Z = np.linalg.svd(Jbar)[2][p:].T
    zmap = np.linalg.lstsq(Mbar @ Z, np.column_stack([G, g]), rcond=None)[0]
    Q = Q - Z @ zmap[:, :p]
    c = c - Z @ zmap[:, p]
    return Q, c, Mbar @ Q, Mbar @ c + bbar


@dataclass(frozen=True)
class PflSolution:
    """The law's output at one state for one v."""
    tau: np.ndarray          # (n,) N m, exactly 0 on passive joints
    saturated: np.ndarray    # (n,) bool, |tau| beyond its limit (before clip)
    sigma_min: float         # smallest singular value of Jbar
    rank_ok: bool            # rank condition (5) holds
    task: TaskState          # y, y', J, J'q' at the state
    law: PflMap              # the affine map at this state
    v: np.ndarray            # (p,) the task acceleration asked for

    @property
    def ddq(self) -> np.ndarray:
        """(n,) rad/s^2 joint accelerations the law predicts for v (with
        the unclipped torque), computed on access."""
        return self.law.ddq(self.v)


def task_space_pfl(robot: Robot, q, dq, task: TaskSpace, v, *,
                   clip: bool = False, **options) -> PflSolution:
    """Torque giving y'' = v (Theorem 1, or 2 with ``null_space``).

    ``clip=True`` clips the actuated torques to the robot's limits (then
    y'' = v no longer holds where ``saturated``). Other keyword options are
    those of :func:`pfl_map`.
    """
    law = pfl_map(robot, q, dq, task, **options)
    v = np.asarray(v, dtype=float).reshape(-1)
    p = law.G.shape[1]
    # (finite-sum test first, as in check_state)
    if v.shape != (p,) or (not math.isfinite(sum(v.tolist()))
                           and not np.isfinite(v).all()):
        raise ValueError(f'v: need {p} finite values, got {v}')
    tau = np.zeros(robot.n)
    if robot.passive_leading:
        tau[robot.passive.size:] = law.G.dot(v) + law.g
    else:
        tau[robot.actuated] = law.G.dot(v) + law.g
    # limits over all n joints: a passive joint has limit 0 and torque
    # exactly 0, so it is never saturated and clipping leaves it 0
    tau, saturated = apply_torque_limits(tau, robot.torque_limits, clip=clip)
    return frozen_instance(PflSolution, tau=tau, saturated=saturated,
                           sigma_min=law.sigma_min, rank_ok=law.rank_ok,
                           task=law.task, law=law, v=v)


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
    err = task_error(task, y_d, y)
    return (np.asarray(ddy_d, dtype=float)
            + np.asarray(kd) * (np.asarray(dy_d, dtype=float) - dy)
            + np.asarray(kp) * err)
