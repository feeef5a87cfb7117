"""Tracking a planned trajectory with task-space PFL (pure functions).

    v       = y_d'' + Kd (y_d' - y') + Kp (y_d - y)                 PD on y
    q2''ref = q2_d'' + Kd_j (q2_d' - q2') + Kp_j (q2_d - q2)        null space
    q2''    = Jbar^+ w(v) + (I - Jbar^+ Jbar) q2''ref               Theorem 2

On the plan (q = q_d, q' = q_d') this reproduces the plan's own torque
exactly: Jbar q2_d'' = w(y_d'') holds along the plan, so the null-space term
restores q2_d''. Feedback then acts through the same law. With
``feedforward=True`` the plan's torque is added explicitly instead:
tau = tau_d + [law(v, q2''ref) - law(y_d'', q2_d'')], both at the actual
state, which keeps the plan's torque where the model's terms disagree.
Torques are clipped to the limits (saturation reported).

A plan may carry its own feedback (``ReferenceTrajectory.feedback_gains``,
designed by the planner: tspfl_planner/feedback.py): a gain K (p x 2n) per
control period, and along the plan v = y_d'' - K [q - q_d; q' - q_d'] takes
the place of the PD on y (which then only holds the last target after the
plan's end). ``TrackingGains.plan_feedback=False`` ignores such gains.

Both laws in that bracket share the state, so they share Jbar, its
pseudo-inverse Q and the map tau(v) = G v + g; they differ only in v and in
the null-space reference. With Mbar = M22 - M21 M11^-1 M12 (the actuated
rows after eliminating q1'', see pfl.py) the bracket is

    G (v - y_d'') + Mbar (I - Q Jbar) (q2''ref - q2_d'')

(the second term only where Theorem 2 has a null space, l > p), so one law
map per control cycle suffices.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np

from tspfl_core.chain import chain_params
from tspfl_core.dynamics import check_state
from tspfl_core.model import Robot
from tspfl_core.pfl import CLOSED_FORM_MIN_RATIO2, pfl_map
from tspfl_core.task_space import PointPolar, TaskSpace, frozen_instance
from tspfl_core.tracking_kernel import ANGLE, RADIUS, STATUS_OK, track

Gain = Union[float, Sequence[float]]


@dataclass(frozen=True)
class TrackingGains:
    kp: Gain = 100.0        # 1/s^2, PD on the task coordinates y
    kd: Gain = 20.0         # 1/s
    kp_joint: float = 100.0  # 1/s^2, null-space PD on actuated joints
    kd_joint: float = 20.0   # 1/s
    feedforward: bool = True   # add the plan's torque explicitly
    damping: float = 1e-4   # damped pseudo-inverse lambda near rank loss
    rank_threshold: float = 1e-6
    plan_feedback: bool = True  # use the plan's feedback gains if it has any


@dataclass(frozen=True)
class Reference:
    """One sample of a plan: task y, y', y'' (p,), joints q, q', q'' and the
    planned torque tau (n,)."""
    y: np.ndarray
    dy: np.ndarray
    ddy: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    K: Optional[np.ndarray] = None   # the plan's feedback gain, if any: (p, 2n) on v, or (l, 2n) on the actuated torques (balance.TorqueFeedbackLaw)


@dataclass
class ReferenceTrajectory:
    """A sampled plan to track: times (k,) s; task y, y', y'' (k, p); joints
    q, q', q'' (k, n); torque tau (k, n) held from t[i] to t[i+1]; optional
    feedback gains (j, p, 2n), gain i held from i * feedback_period s
    (units: those of y'' per rad and per rad/s), or, for plans with
    joint-torque feedback, (j, l, 2n) in N m per rad and per rad/s (at()
    returns gain i as it is, whatever its rows)."""
    t: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    ddy: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    feedback_gains: Optional[np.ndarray] = None
    feedback_period: float = 0.0
    # (k, 3p + 3n) [y | dy | ddy | q | dq | ddq] and t as a list, built on
    # the first at(): one interpolation per sample instead of six
    _stack: np.ndarray = field(default=None, init=False, repr=False,
                               compare=False)
    _times: list = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.feedback_gains is not None and not (
                math.isfinite(self.feedback_period)
                and self.feedback_period > 0.0):
            raise ValueError(f'feedback_period: must be > 0 s with '
                             f'feedback_gains, got {self.feedback_period}')

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def at(self, time: float) -> Reference:
        """The reference at ``time`` (s): linear interpolation between
        samples (the torque held per segment); before the start the first
        sample; after the end the last pose at rest (hold the final target).
        """
        t = self.t
        if time >= t[-1] - 1e-9:            # (1 ns: see below)
            zero = np.zeros_like(self.dq[-1])
            return Reference(self.y[-1], np.zeros_like(self.dy[-1]),
                             np.zeros_like(self.ddy[-1]), self.q[-1], zero,
                             zero, self.tau[-1])
        if self._stack is None:
            self._stack = np.hstack([self.y, self.dy, self.ddy, self.q,
                                     self.dq, self.ddq])
            self._times = [float(x) for x in t]
        times = self._times
        # A time within 1 ns of a knot belongs to the segment that starts
        # there. Plan times travel as whole ns (builtin_interfaces/Duration)
        # and so do sim stamps: the same instant can differ in its last bit
        # between the planner's closed-loop check (k * step) and the
        # controller (stamp * 1e-9), and must not pick another segment's
        # held torque.
        i = min(max(bisect.bisect_right(times, time + 1e-9) - 1, 0),
                len(times) - 2)
        a = min(max((time - times[i]) / (times[i + 1] - times[i]), 0.0), 1.0)
        x = (1.0 - a) * self._stack[i] + a * self._stack[i + 1]
        p, n = self.y.shape[1], self.q.shape[1]
        K = None
        if self.feedback_gains is not None:
            # held per period; the same 1 ns rule as for the samples
            j = int((max(time, 0.0) + 1e-9) / self.feedback_period)
            K = self.feedback_gains[min(j, len(self.feedback_gains) - 1)]
        return frozen_instance(      # (every control cycle: no __init__)
            Reference, y=x[:p], dy=x[p:2 * p], ddy=x[2 * p:3 * p],
            q=x[3 * p:3 * p + n], dq=x[3 * p + n:3 * p + 2 * n],
            ddq=x[3 * p + 2 * n:], tau=self.tau[i], K=K)


def feedback_gain_count(duration: float, period: float) -> int:
    """How many feedback gains a plan of ``duration`` s has at one per
    ``period`` s (the last one may be held for less than a period)."""
    return max(1, math.ceil(duration / period - 1e-9))


@dataclass(frozen=True)
class TrackingOutput:
    tau: np.ndarray          # (n,) N m applied (clipped), 0 on passive joints
    tau_unclipped: np.ndarray
    v: np.ndarray            # (p,) commanded task acceleration
    y: np.ndarray            # (p,) measured task coordinates
    dy: np.ndarray
    error: np.ndarray        # (p,) y_d - y (angles wrapped)
    saturated: np.ndarray    # (n,) bool
    sigma_min: float         # smallest singular value of Jbar
    rank_ok: bool
    plan_feedback: bool = False  # v from the plan's gains, not PD on y


def _null_space_torque(law, dr) -> np.ndarray:
    """Mbar (I - Q Jbar) dr (l,): the torque that moving the null-space
    reference of ``law`` by dr (l,) adds, at the law's state."""
    return law.Mbar @ (dr - law.Q @ (law.Jbar @ dr))


def _error_and_v(task: TaskSpace, ref: Reference, y, dy, kp, kd, dx=None):
    """(y_d - y with angle errors wrapped, v = y_d'' + Kd (y_d' - y') +
    Kp (y_d - y)): task_error and pd_task_acceleration with the error
    computed once (the same operations, so the same bits). With ``dx``
    (x - x_d, 2n) v is the plan's feedback y_d'' - K dx instead."""
    err = ref.y - y
    periodic = _periodic_mask(task)
    if periodic.size == err.size:
        err = np.where(periodic, np.pi - np.mod(np.pi - err, 2.0 * np.pi),
                       err)
    if dx is not None:
        return err, ref.ddy - ref.K @ dx
    return err, ref.ddy + kd * (ref.dy - dy) + kp * err


_PERIODIC = {}


def _periodic_mask(task: TaskSpace) -> np.ndarray:
    """np.array(task.periodic, dtype=bool), cached per value (read-only)."""
    key = tuple(task.periodic)
    mask = _PERIODIC.get(key)
    if mask is None:
        mask = np.array(key, dtype=bool)
        mask.flags.writeable = False
        if len(_PERIODIC) < 64:
            _PERIODIC[key] = mask
    return mask


def tracking_control(robot: Robot, task: TaskSpace, q, dq, ref: Reference,
                     gains: TrackingGains = TrackingGains(), *,
                     clip: bool = True) -> TrackingOutput:
    # (this runs every control cycle: the actuated joints as a slice when
    # they are the last ones, one error for v and the output, and the same
    # floating-point operations as the plain form, so the same bits)
    A = robot.actuated
    act = slice(robot.passive.size, None) if robot.passive_leading else A
    q_ref, dq_ref, ddq_ref = ref.q[act], ref.dq[act], ref.ddq[act]
    ddq2_ref = (ddq_ref + gains.kd_joint * (dq_ref - dq[act])
                + gains.kp_joint * (q_ref - q[act]))
    law = pfl_map(robot, q, dq, task, null_space='reference',
                  ddq2_ref=ddq2_ref, damping=gains.damping,
                  rank_threshold=gains.rank_threshold)
    ts = law.task
    kp, kd = _gain_arrays(gains)
    plan_feedback = ref.K is not None and gains.plan_feedback
    dx = np.concatenate((q - ref.q, dq - ref.dq)) if plan_feedback else None
    error, v = _error_and_v(task, ref, ts.y, ts.dy, kp, kd, dx)
    if gains.feedforward:
        # tau_d + law(v, ddq2_ref) - law(y_d'', q2_d''): see the docstring
        tau_a = ref.tau[act] + law.G @ (v - ref.ddy)
        if A.size > v.size:
            tau_a = tau_a + _null_space_torque(law, ddq2_ref - ddq_ref)
    else:
        tau_a = law.torque(v)
    limits = robot.torque_limits[act]
    sat = np.abs(tau_a) > limits
    clipped = np.clip(tau_a, -limits, limits) if clip else tau_a
    n = robot.n
    tau, tau_unclipped = np.zeros(n), np.zeros(n)
    tau[act] = clipped
    tau_unclipped[act] = tau_a
    saturated = np.zeros(n, dtype=bool)
    saturated[act] = sat
    return frozen_instance(
        TrackingOutput, tau=tau, tau_unclipped=tau_unclipped, v=v, y=ts.y,
        dy=ts.dy, error=error, saturated=saturated, sigma_min=law.sigma_min,
        rank_ok=law.rank_ok, plan_feedback=plan_feedback)


_GAINS = {}


def _gain_arrays(gains: TrackingGains):
    """(kp, kd) as numpy arrays (a scalar gain as a 0-d array), cached per
    gains value, as pd_task_acceleration converts them."""
    try:
        out = _GAINS.get(gains)
    except TypeError:               # a list in a field: not hashable
        return np.asarray(gains.kp), np.asarray(gains.kd)
    if out is None:
        out = (np.asarray(gains.kp), np.asarray(gains.kd))
        for a in out:
            a.flags.writeable = False
        if len(_GAINS) < 64:
            _GAINS[gains] = out
    return out


class TrackingLaw:
    """``tracking_control`` for one robot, task space and gains, compiled
    where it can be (``tracking_kernel``: the task spaces of plans, a
    chain point's polar coordinates) and the reference law elsewhere: other
    task spaces, and states where the compiled law defers to it (an
    ill-conditioned or rank-deficient Jbar). The controller node and the
    planner's closed-loop check both call this, so the check predicts the
    loop exactly.

    ``law(q, dq, ref)`` returns a :class:`TrackingOutput`; it raises
    ValueError where ``tracking_control`` does (a non-finite or wrongly
    sized state or reference, a point at the pivot), because every call
    the compiled law cannot answer as the reference would goes to the
    reference: a reference of other sizes or types than the compiled law
    takes (lists, read-only arrays), a non-finite result, or a state where
    the closed form does not hold. ``deferred`` counts those calls.
    """

    def __init__(self, robot: Robot, task: TaskSpace,
                 gains: TrackingGains = TrackingGains(), *, clip: bool = True):
        if not (math.isfinite(gains.damping) and gains.damping >= 0.0):
            raise ValueError(f'damping: must be finite and >= 0, got '
                             f'{gains.damping}')
        self.robot, self.task, self.gains, self.clip = robot, task, gains, clip
        self.deferred = 0
        self.compiled = isinstance(task, PointPolar)
        if not self.compiled:
            return
        chain = chain_params(robot)
        self._chain = (chain.inertia, chain.beta, chain.ggamma,
                       robot.passive.astype(np.int64),
                       robot.actuated.astype(np.int64),
                       chain.com_weights if task.point == 'com'
                       else chain.lengths,
                       np.array([ANGLE if k == 'angle' else RADIUS
                                 for k in task.coords], dtype=np.int64),
                       task.min_radius2(robot))
        p = task.dim
        kp, kd = (np.broadcast_to(np.asarray(x, dtype=float), (p,)).copy()
                  for x in (gains.kp, gains.kd))
        self._limits = robot.torque_limits[robot.actuated].astype(float)
        self._gains = (kp, kd, float(gains.kp_joint), float(gains.kd_joint),
                       bool(gains.feedforward))
        self._no_K = np.zeros((p, 2 * robot.n))

    def __call__(self, q, dq, ref: Reference) -> TrackingOutput:
        if self.compiled:
            out = self._compiled(q, dq, ref)
            if out is not None:
                return out
            # the reference law: the same answer where the closed form
            # does not hold, and its errors (a point at the pivot, a
            # non-finite reference)
            self.deferred += 1
        return tracking_control(self.robot, self.task, q, dq, ref,
                                self.gains, clip=self.clip)

    def _compiled(self, q, dq, ref: Reference) -> Optional[TrackingOutput]:
        """The compiled law's answer, or None where it defers."""
        q, dq = check_state(self.robot, q, dq)
        n, p = self.robot.n, self.task.dim
        gains = self.gains
        use_K = ref.K is not None and gains.plan_feedback
        tau, tau_unclipped = np.empty(n), np.empty(n)
        v, y, dy, err = np.empty(p), np.empty(p), np.empty(p), np.empty(p)
        saturated = np.empty(n, dtype=np.bool_)
        try:
            status, sigma_min = track(
                q, dq, *self._chain, ref.y, ref.dy, ref.ddy, ref.q, ref.dq,
                ref.ddq, ref.tau, ref.K if use_K else self._no_K, use_K,
                *self._gains, gains.damping, gains.rank_threshold,
                CLOSED_FORM_MIN_RATIO2, self._limits, self.clip, tau,
                tau_unclipped, v, y, dy, err, saturated)
        except TypeError:       # not writable float64 arrays: not for it
            return None
        # (a NaN in the reference gives a non-finite torque)
        if status != STATUS_OK or not math.isfinite(
                sum(tau_unclipped.tolist())):
            return None
        return frozen_instance(
            TrackingOutput, tau=tau, tau_unclipped=tau_unclipped, v=v, y=y,
            dy=dy, error=err, saturated=saturated, sigma_min=sigma_min,
            rank_ok=True, plan_feedback=use_K)
