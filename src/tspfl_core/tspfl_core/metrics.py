"""The figures of a swing-up run, computed once for every tool (no rclpy).

Input: what the simulator published on /joint_states, sample by sample or
in arrays: t (k,) s, q (k, n) rad relative joint angles, q' (k, n) rad/s,
effort (k, n) N m, where effort[i] is the torque the simulator applied over
the publish period that ended at t[i]. The bringup's run summary feeds
:class:`RunMetrics` while the run goes on (bounded memory: a chunk of
samples at a time); tspfl_review feeds it a whole bag. Both get the same
numbers from the same code.

- :class:`SwingUp`: goal levels over the run (first times, the best and the
  final level), theta_com's error from upright (best, final, when it first
  came within the tolerance), r_com, the joints' winding, the torques
  (largest per joint, within the limits, passive exactly 0, the share of
  samples at a limit).
- :class:`BalanceMetrics`: the upright deviation (per sample, the largest
  over the links of |theta_i - pi| wrapped, theta the absolute link
  angles), when the chain arrived upright (the first time after which the
  deviation stays below the tolerance to the end), how long it stayed, the
  final deviation and rates, how far theta_com turned about the pivot
  (unwrapped from the hanging start: 2 pi or more circles it), the largest
  |q_i| for i >= 2.
- :func:`effort_checks`, :func:`dynamics_consistency`: independent checks
  of recorded joint states (passive effort, limits; each state integrated
  with Pinocchio's RK4 at 1 ms to the next sample).
- :class:`RunningRms`: a root mean square taken sample by sample.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Dict, List, Optional

import numpy as np

from tspfl_core import kernels
from tspfl_core.goals import (LEVEL_NAMES, GoalSpec, goal_levels,
                              upright_deviation as _upright_deviation, wrap)

UPRIGHT_TOLERANCE = 0.02     # rad: "upright" for the arrival and the hold
HOLD_TARGET = 10.0           # s upright after arrival asked of a balanced run
REFERENCE_STEP = 1e-3        # s, RK4 step of the dynamics check
# rad and rad/s per interval. The simulator steps RK4 at 1 ms on the
# closed-form chain dynamics, equal to Pinocchio's ABA to ~1e-11 in the
# accelerations; one publish period of the same RK4 on both leaves ~1e-12
# to 1e-10. Any real inconsistency (another model, another step, a torque
# not the one recorded, a lost or altered sample) is far above 1e-6: a
# torque error of 1e-3 N m over 2 ms on the Acrobot already moves q' by
# ~1e-4 rad/s.
DYNAMICS_TOLERANCE = 1e-6
CHUNK = 512                  # samples computed together by RunMetrics


# -- per-sample quantities ----------------------------------------------------------

def link_angles(q) -> np.ndarray:
    """Absolute link angles theta (k, n): cumulative sums of q (k, n)."""
    return np.cumsum(np.atleast_2d(np.asarray(q, float)), axis=1)


def upright_deviation(q) -> np.ndarray:
    """(k,) rad: max over links of |wrap(theta_i - pi)| for states q
    (k, n) or one state (n,)."""
    return _upright_deviation(np.atleast_2d(np.asarray(q, float)))


def com_polar(robot, q, dq):
    """(theta_com, r_com) (k,) each for states q, dq (k, n)."""
    p = kernels.chain_params(robot)
    y, _, _, _ = kernels.point_polar_batch(
        p, np.atleast_2d(np.asarray(q, float)),
        np.atleast_2d(np.asarray(dq, float)), 'com', ('angle', 'radius'))
    return y[:, 0], y[:, 1]


def arrival_index(deviation, tolerance: float = UPRIGHT_TOLERANCE
                  ) -> Optional[int]:
    """The first index from which ``deviation`` stays below ``tolerance``
    to the end; None when the last sample is not below it."""
    d = np.asarray(deviation, float)
    if d.size == 0:
        return None
    bad = ~(d < tolerance)              # NaN counts as not upright
    if bad[-1]:
        return None
    above = np.flatnonzero(bad)
    return int(above[-1] + 1) if above.size else 0


class _Unwrap:
    """theta unwrapped sample by sample exactly as ``np.unwrap`` does for
    the whole array (the same corrections, summed in the same order)."""

    def __init__(self):
        self.last = None        # the previous raw angle
        self.correction = 0.0   # sum of the 2 pi corrections so far

    def extend(self, theta) -> np.ndarray:
        th = np.asarray(theta, float)
        if th.size == 0:
            return th
        prev = th[:1] if self.last is None else np.array([self.last])
        dd = np.diff(np.concatenate([prev, th]))
        ddmod = np.mod(dd + math.pi, 2 * math.pi) - math.pi
        ddmod[(ddmod == -math.pi) & (dd > 0)] = math.pi
        fix = ddmod - dd
        fix[np.abs(dd) < math.pi] = 0.0
        run = np.cumsum(np.concatenate([[self.correction], fix]))[1:]
        self.correction = float(run[-1])
        self.last = float(th[-1])
        return th + run


def com_unwound(theta_com) -> np.ndarray:
    """theta_com (k,) unwrapped along the run, shifted by 2 pi k so that the
    first sample is in (-pi, pi] (0 is hanging)."""
    th = np.asarray(theta_com, float)
    if th.size == 0:
        return th
    u = _Unwrap().extend(th)
    return u - (u[0] - wrap(u[0]))


# -- the figures -------------------------------------------------------------------------

@dataclass
class BalanceMetrics:
    tolerance: float = UPRIGHT_TOLERANCE    # rad
    arrived: bool = False
    time_arrived: Optional[float] = None    # s (the caller's time axis)
    time_upright: float = 0.0               # s, end of the run minus arrival
    upright_after_arrival: bool = False     # time_upright >= hold_target
    hold_target: float = HOLD_TARGET        # s
    final_deviation: float = float('nan')   # rad
    best_deviation: float = float('nan')    # rad
    final_link_rates: List[float] = field(default_factory=list)  # rad/s, |theta_i'|
    final_max_rate: float = float('nan')    # rad/s
    final_joint_rates: List[float] = field(default_factory=list)  # rad/s, |q_i'|
    plan_end: Optional[float] = None        # s (the caller's time axis)
    deviation_at_plan_end: Optional[float] = None   # rad
    com_angle_min: float = float('nan')     # rad, unwound from hanging
    com_angle_max: float = float('nan')
    com_angle_range: float = float('nan')   # rad, max - min
    com_circled: bool = False               # range >= 2 pi
    max_joint_winding: float = 0.0          # rad, max |q_i| for i >= 2

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class SwingUp:
    """Times in s after ``t_start``; angles in rad; torques in N m."""
    samples: int = 0
    duration: float = 0.0                 # last sample's time
    level_reached: int = 0                # best goal level over the run
    level_name: str = 'none'
    level_times: Dict[int, float] = field(default_factory=dict)  # first time at >= level
    final_level: int = 0
    time_reached: Optional[float] = None  # first time at level >= 1
    theta_error_at_reached: Optional[float] = None   # |theta_com - pi|
    r_com_at_reached: Optional[float] = None         # m
    r_com_ratio_at_reached: Optional[float] = None   # of the straight chain
    winding_at_reached: Optional[List[float]] = None  # max |q_i| until then
    time_vertical: Optional[float] = None  # first |theta_com - pi| < tolerance
    vertical_tolerance: float = 0.1
    best_theta_error: float = float('nan')
    time_best: Optional[float] = None
    final_theta_error: float = float('nan')
    final_r_com_ratio: float = float('nan')
    max_winding: List[float] = field(default_factory=list)  # max |q_i|, whole run
    max_torque: List[float] = field(default_factory=list)   # NaN: no effort recorded
    torque_within_limits: bool = True
    passive_torque_zero: bool = True
    saturated_share: float = 0.0          # of the samples with a joint at a limit

    def to_dict(self) -> dict:
        return asdict(self)


class RunMetrics:
    """:class:`SwingUp` and :class:`BalanceMetrics` of a run, fed sample by
    sample (:meth:`add`) or in arrays (:meth:`extend`), in memory that does
    not grow with the run: samples are computed a chunk at a time and only
    running figures are kept.

    ``robot``: a :class:`tspfl_core.model.Robot`, or None (then only the
    torques and the balance, with ``limits`` and ``passive`` given).
    Samples before ``t_start`` are ignored; times are reported from it
    (``t_start=None``: every sample, times as they are). A
    sample with the same stamp as the one before replaces it (the
    simulator's resends of a waiting state); one with an earlier stamp is
    ignored (counted in ``out_of_order``). q' may hold NaN (a bag without
    velocities): the goal levels and theta_com then use 0 for it.
    """

    def __init__(self, robot=None, goal: Optional[GoalSpec] = None, *,
                 t_start: Optional[float] = 0.0, plan_end: Optional[float] = None,
                 limits=None, passive=None, n: Optional[int] = None,
                 upright_tolerance: float = UPRIGHT_TOLERANCE,
                 hold_target: float = HOLD_TARGET, chunk: int = CHUNK):
        self.robot = robot
        self.goal = goal or GoalSpec()
        self.t_start = t_start     # None: every sample, times as given
        self.plan_end = plan_end
        if robot is not None:
            limits = robot.torque_limits if limits is None else limits
            passive = robot.passive if passive is None else passive
            n = robot.n
            self.r_straight = robot.straight_com_radius()
        self.limits = None if limits is None else np.asarray(limits, float)
        self.passive = np.asarray([] if passive is None else passive, int)
        if n is None and self.limits is not None:
            n = self.limits.size
        self.n = n
        self.tolerance = upright_tolerance
        self.hold_target = hold_target
        self.chunk = int(chunk)
        self._buf: List[tuple] = []
        self._pending = None              # the newest sample, not yet final
        self.out_of_order = 0
        self.s = SwingUp(vertical_tolerance=self.goal.theta_tolerance)
        self._unwrap = _Unwrap()
        self._t_first = None
        self._t_last = None
        self._winding = None
        self._max_effort = None
        self._saturated = 0
        self._arrival = None              # time of arrival if upright now
        self._com_shift = None
        self._u_min = math.inf
        self._u_max = -math.inf
        self._best_dev = math.inf
        self._plan_end_dev = None
        self._last = None                 # (dev, dq) of the newest sample

    # -- input -----------------------------------------------------------------
    def add(self, t: float, q, dq, effort) -> None:
        t = float(t)
        if self.t_start is not None and t < self.t_start - 1e-12:
            return
        if self._pending is not None:
            if t == self._pending[0]:
                self._pending = (t, q, dq, effort)
                return
            if t < self._pending[0]:
                self.out_of_order += 1
                return
            self._buf.append(self._pending)
            if len(self._buf) >= self.chunk:
                self._flush()
        self._pending = (t, q, dq, effort)

    def extend(self, t, q, dq, effort) -> None:
        for row in zip(np.asarray(t, float), np.asarray(q, float),
                       np.asarray(dq, float), np.asarray(effort, float)):
            self.add(*row)

    # -- output ----------------------------------------------------------------
    def swing_up(self) -> SwingUp:
        self._finish()
        return self.s

    def balance(self) -> BalanceMetrics:
        self._finish()
        m = BalanceMetrics(tolerance=self.tolerance,
                           hold_target=self.hold_target,
                           plan_end=self.plan_end)
        if self._t_last is None:
            return m
        if self._arrival is not None:
            m.arrived = True
            m.time_arrived = self._arrival
            m.time_upright = self._t_last - self._arrival
            m.upright_after_arrival = m.time_upright >= self.hold_target - 1e-9
        dev, dq = self._last
        m.final_deviation = dev
        m.best_deviation = (float('nan') if self._best_dev == math.inf
                            else self._best_dev)
        rates = np.abs(np.cumsum(dq))
        m.final_link_rates = rates.tolist()
        m.final_max_rate = float(rates.max()) if rates.size else 0.0
        m.final_joint_rates = np.abs(dq).tolist()
        pe = self.plan_end
        if pe is not None and self._t_first <= pe <= self._t_last + 1e-9:
            m.deviation_at_plan_end = (self._plan_end_dev
                                       if self._plan_end_dev is not None
                                       else dev)
        if self._com_shift is not None:
            m.com_angle_min = self._u_min - self._com_shift
            m.com_angle_max = self._u_max - self._com_shift
            m.com_angle_range = m.com_angle_max - m.com_angle_min
            m.com_circled = bool(m.com_angle_range >= 2 * math.pi)
        if self._winding is not None and self._winding.size > 1:
            m.max_joint_winding = float(np.max(self._winding[1:]))
        return m

    # -- the computation, a chunk at a time ---------------------------------------
    def _finish(self) -> None:
        if self._pending is not None:
            self._buf.append(self._pending)
            self._pending = None
        self._flush()

    def _flush(self) -> None:
        if not self._buf:
            return
        t = np.array([b[0] for b in self._buf], float)
        if self.t_start is not None:
            t = t - self.t_start
        q = np.array([b[1] for b in self._buf], float)
        dq = np.array([b[2] for b in self._buf], float)
        effort = np.array([b[3] for b in self._buf], float)
        self._buf = []
        s = self.s
        first = self._t_first is None
        if first:
            self._t_first = float(t[0])
        self._t_last = float(t[-1])
        k0 = s.samples
        s.samples += t.size
        s.duration = float(t[-1])
        winding = np.abs(q)
        if self._winding is not None:
            winding = np.vstack([self._winding, winding])
        winding = np.maximum.accumulate(winding, axis=0)
        if self._winding is not None:
            winding = winding[1:]
        self._winding = winding[-1].copy()
        s.max_winding = self._winding.tolist()
        self._torques(effort)
        dev = upright_deviation(q)
        self._balance(t, dev, dq)
        if self.robot is not None:
            dq0 = np.nan_to_num(dq)
            theta, r = com_polar(self.robot, q, dq0)
            self._com(theta, first)
            self._levels(t, q, dq0, theta, r, winding, first, k0)

    def _torques(self, effort) -> None:
        s = self.s
        a = np.abs(effort)
        m = np.fmax.reduce(a, axis=0)
        self._max_effort = m if self._max_effort is None else \
            np.fmax(self._max_effort, m)
        s.max_torque = self._max_effort.tolist()
        if self.passive.size:
            s.passive_torque_zero &= bool(np.all(effort[:, self.passive]
                                                 == 0.0))
        if self.limits is not None:
            s.torque_within_limits = bool(np.all(
                np.nan_to_num(self._max_effort) <= self.limits + 1e-12))
            act = self.limits > 0
            if np.any(act):
                at = a[:, act] >= self.limits[act] * (1 - 1e-9)
                self._saturated += int(np.sum(np.any(at, axis=1)))
            s.saturated_share = self._saturated / s.samples

    def _balance(self, t, dev, dq) -> None:
        bad = np.flatnonzero(~(dev < self.tolerance))
        if bad.size:
            b = int(bad[-1])
            self._arrival = float(t[b + 1]) if b + 1 < t.size else None
        elif self._arrival is None:
            self._arrival = float(t[0])
        with np.errstate(invalid='ignore'):
            best = np.nanmin(dev) if np.any(np.isfinite(dev)) else math.inf
        self._best_dev = min(self._best_dev, float(best))
        pe = self.plan_end
        if pe is not None and self._plan_end_dev is None:
            j = np.flatnonzero(t >= pe - 1e-9)
            if j.size:
                self._plan_end_dev = float(dev[j[0]])
        self._last = (float(dev[-1]), dq[-1].copy())

    def _com(self, theta, first: bool) -> None:
        u = self._unwrap.extend(theta)
        if first:
            self._com_shift = float(u[0] - wrap(u[0]))
        self._u_min = min(self._u_min, float(u.min()))
        self._u_max = max(self._u_max, float(u.max()))

    def _levels(self, t, q, dq, theta, r, winding, first: bool, k0) -> None:
        s = self.s
        levels = goal_levels(self.goal, theta, r, self.r_straight, q, dq,
                             winding)
        err = np.abs(wrap(theta - math.pi))
        top = int(levels.max())
        for lvl in range(1, top + 1):
            if lvl not in s.level_times:
                s.level_times[lvl] = float(t[int(np.argmax(levels >= lvl))])
        if top > s.level_reached:
            s.level_reached = top
            s.level_name = LEVEL_NAMES[top]
        if s.time_reached is None and top >= 1:
            i = int(np.argmax(levels >= 1))
            s.time_reached = float(t[i])
            s.theta_error_at_reached = float(err[i])
            s.r_com_at_reached = float(r[i])
            s.r_com_ratio_at_reached = float(r[i] / self.r_straight)
            s.winding_at_reached = winding[i].tolist()
        if s.time_vertical is None:
            hit = np.flatnonzero(err < s.vertical_tolerance)
            if hit.size:
                s.time_vertical = float(t[hit[0]])
        i = int(np.argmin(err))
        if first or err[i] < s.best_theta_error:
            s.best_theta_error = float(err[i])
            s.time_best = float(t[i])
        s.final_theta_error = float(err[-1])
        s.final_r_com_ratio = float(r[-1] / self.r_straight)
        s.final_level = int(levels[-1])


def run_metrics(robot, t, q, dq, effort, **kwargs) -> RunMetrics:
    """A :class:`RunMetrics` fed the arrays t (k,), q, dq, effort (k, n)."""
    m = RunMetrics(robot, **kwargs)
    m.extend(t, q, dq, effort)
    return m


def balance_metrics(t, q, dq, theta_com=None, *,
                    tolerance: float = UPRIGHT_TOLERANCE,
                    hold_target: float = HOLD_TARGET,
                    plan_end: Optional[float] = None) -> BalanceMetrics:
    """The balance of a run from whole arrays t (k,), q, dq (k, n) and the
    COM angle theta_com (k,) (None: the COM figures stay NaN); the same
    figures as :meth:`RunMetrics.balance`."""
    t = np.asarray(t, float)
    q = np.atleast_2d(np.asarray(q, float))
    dq = np.atleast_2d(np.asarray(dq, float))
    m = RunMetrics(None, n=q.shape[1], t_start=None, plan_end=plan_end,
                   upright_tolerance=tolerance, hold_target=hold_target,
                   chunk=max(1, t.size))
    m.extend(t, q, dq, np.zeros_like(q))
    b = m.balance()
    if theta_com is not None and t.size:
        u = com_unwound(theta_com)
        b.com_angle_min, b.com_angle_max = float(u.min()), float(u.max())
        b.com_angle_range = b.com_angle_max - b.com_angle_min
        b.com_circled = bool(b.com_angle_range >= 2 * math.pi)
    return b


class RunningRms:
    """The root mean square per component of vectors added one at a time."""

    def __init__(self):
        self.count = 0
        self._sum = None

    def add(self, x) -> None:
        x = np.asarray(x, float)
        self._sum = x * x if self._sum is None else self._sum + x * x
        self.count += 1

    def value(self) -> np.ndarray:
        if not self.count:
            return np.zeros(0)
        return np.sqrt(self._sum / self.count)


def rms(x) -> List[float]:
    """Root mean square over the rows of x (k, p); [] when empty."""
    x = np.asarray(x, float)
    if x.size == 0:
        return []
    return np.sqrt(np.mean(x ** 2, axis=0)).tolist()


# -- checks of recorded joint states ---------------------------------------------------

@dataclass
class EffortChecks:
    samples: int = 0
    passive_zero: bool = True       # effort exactly 0.0 on every passive joint
    passive_max: float = 0.0        # N m, largest |effort| on a passive joint
    within_limits: bool = True      # |effort| <= limit on every joint
    worst_ratio: float = 0.0        # largest |effort| / limit (actuated)
    nonfinite: int = 0              # samples with a NaN or inf effort

    def to_dict(self) -> dict:
        return asdict(self)


def effort_checks(effort, passive, limits) -> EffortChecks:
    """effort (k, n); passive: indices of the passive joints; limits (n,)
    N m (0 on passive joints)."""
    e = np.atleast_2d(np.asarray(effort, float))
    limits = np.asarray(limits, float)
    passive = np.asarray(passive, int)
    c = EffortChecks(samples=int(e.shape[0]))
    if e.shape[0] == 0:
        return c
    c.nonfinite = int(np.sum(~np.all(np.isfinite(e), axis=1)))
    if passive.size:
        pe = e[:, passive]
        c.passive_zero = bool(np.all(pe == 0.0))   # NaN is not zero
        c.passive_max = float(np.max(np.abs(np.nan_to_num(pe, nan=np.inf))))
    c.within_limits = bool(c.nonfinite == 0
                           and np.all(np.abs(e) <= limits + 1e-12))
    act = limits > 0
    if np.any(act):
        c.worst_ratio = float(np.max(np.abs(np.nan_to_num(e[:, act], nan=np.inf))
                                     / limits[act]))
    return c


@dataclass
class DynamicsCheck:
    intervals: int = 0              # consecutive sample pairs checked
    step: float = REFERENCE_STEP    # s, RK4 step of the reference
    period: float = 0.0             # s, the most common sample spacing
    other_periods: int = 0          # intervals of another spacing
    max_position_error: float = 0.0   # rad
    max_velocity_error: float = 0.0   # rad/s
    worst_time: Optional[float] = None  # s, start of the worst interval
    failing_intervals: int = 0      # mismatch above the tolerance
    tolerance: float = DYNAMICS_TOLERANCE
    consistent: bool = False

    def to_dict(self) -> dict:
        return asdict(self)


def dynamics_consistency(robot, t, q, dq, effort, *,
                         step: float = REFERENCE_STEP,
                         tolerance: float = DYNAMICS_TOLERANCE
                         ) -> DynamicsCheck:
    """Integrate every recorded state (t[i], q[i], dq[i]) to t[i+1] with the
    recorded effort[i+1] held (the torque applied over that period), in
    ceil((t[i+1] - t[i]) / step) equal RK4 steps of Pinocchio's ABA, and
    compare with (q[i+1], dq[i+1]). ``robot``: a tspfl_core.model.Robot."""
    from tspfl_core.dynamics import rk4_step
    t = np.asarray(t, float)
    q = np.atleast_2d(np.asarray(q, float))
    dq = np.atleast_2d(np.asarray(dq, float))
    e = np.atleast_2d(np.asarray(effort, float))
    c = DynamicsCheck(step=step, tolerance=tolerance)
    k = t.size
    if k < 2:
        return c
    gaps = np.diff(t)
    c.intervals = k - 1
    rounded = np.round(gaps, 9)
    vals, counts = np.unique(rounded, return_counts=True)
    c.period = float(vals[int(np.argmax(counts))])
    c.other_periods = int(np.sum(np.abs(rounded - c.period) > 1e-9))
    worst, worst_i = -1.0, None
    for i in range(k - 1):
        h = gaps[i]
        if not h > 0:
            ep, ev = math.inf, math.inf
        else:
            steps = max(1, int(math.ceil(h / step - 1e-6)))
            qi, vi, tau = q[i].copy(), dq[i].copy(), e[i + 1]
            for _ in range(steps):
                qi, vi = rk4_step(robot, qi, vi, tau, h / steps)
            ep = float(np.max(np.abs(qi - q[i + 1])))
            ev = float(np.max(np.abs(vi - dq[i + 1])))
            if not (math.isfinite(ep) and math.isfinite(ev)):
                ep, ev = math.inf, math.inf
        c.max_position_error = max(c.max_position_error, ep)
        c.max_velocity_error = max(c.max_velocity_error, ev)
        if max(ep, ev) > tolerance:
            c.failing_intervals += 1
        if max(ep, ev) > worst:
            worst, worst_i = max(ep, ev), i
    c.worst_time = None if worst_i is None else float(t[worst_i])
    c.consistent = c.failing_intervals == 0
    return c


# -- text ----------------------------------------------------------------------------------

def format_balance(b: BalanceMetrics, indent: str = '') -> List[str]:
    """The balance lines of a summary (the bringup's and tspfl_review's);
    times in s on the caller's axis."""
    if not np.isfinite(b.final_deviation):
        return [indent + 'balance:        n/a (no joint states)']
    plan = ('' if b.plan_end is None else
            f"; the plan ends at t = {b.plan_end:.3f} s"
            + ('' if b.deviation_at_plan_end is None else
               f', deviation there {b.deviation_at_plan_end:.2g} rad'))
    if b.arrived:
        head = (f'arrived upright (every link within {b.tolerance:g} rad of '
                f'pi) at t = {b.time_arrived:.3f} s and stayed, '
                f'{b.time_upright:.2f} s upright to the end'
                + (f': upright {b.hold_target:g} s after arrival'
                   if b.upright_after_arrival else
                   f' (less than {b.hold_target:g} s)'))
    else:
        head = (f'NOT upright at the end (every link within {b.tolerance:g} '
                f'rad of pi); best deviation {b.best_deviation:.2g} rad')
    lines = [
        indent + 'balance:        ' + head + plan,
        indent + f'  at the end:   deviation max_i |theta_i - pi| = '
        f'{b.final_deviation:.2g} rad, |theta_i\'| = '
        + ' '.join(f'{x:.2g}' for x in b.final_link_rates) + ' rad/s',
    ]
    if np.isfinite(b.com_angle_range):
        lines.append(
            indent + f'unwound:        COM angle from hanging '
            f'{b.com_angle_min:+.2f}..{b.com_angle_max:+.2f} rad (range '
            f'{b.com_angle_range:.2f} rad: '
            + ('CIRCLED the pivot' if b.com_circled else
               'did not circle the pivot')
            + f'); max |q_i|, i >= 2: {b.max_joint_winding:.2f} rad')
    else:
        lines.append(indent + f'unwound:        max |q_i|, i >= 2: '
                     f'{b.max_joint_winding:.2f} rad')
    return lines
