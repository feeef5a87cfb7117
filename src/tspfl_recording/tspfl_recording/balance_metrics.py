"""Balance metrics and independent checks of recorded joint states (no rclpy).

Used by the bringup's run summary (:mod:`tspfl_bringup.summary`) and by
tspfl_review (:mod:`tspfl_recording.review`), so that each number is computed
once, the same way, from what the simulator published on /joint_states:
t (k,) s, q (k, n) rad relative joint angles, q' (k, n) rad/s, effort (k, n)
N m, where effort[i] is the torque the simulator applied over the publish
period that ended at t[i].

- :func:`upright_deviation`: per sample, the largest over links of
  |theta_i - pi| wrapped to [-pi, pi], theta the absolute link angles
  (cumulative sums of q; 0 hanging, pi upright).
- :func:`balance_metrics`: when the chain arrived upright (the first time
  after which the deviation stays below ``tolerance`` to the end of the
  run), how long it stayed there, the final deviation and absolute link
  rates, how far the COM's angle turned about the pivot (unwrapped from the
  hanging start; 2 pi or more means it circled the pivot), and how wound
  the joints got (largest |q_i|, i >= 2).
- :func:`effort_checks`: passive effort exactly 0, |effort| within limits.
- :func:`dynamics_consistency`: each recorded state integrated with the
  recorded effort held to the next sample's stamp, with Pinocchio's RK4 at
  1 ms (:func:`tspfl_core.dynamics.rk4_step`: the reference model, not the
  simulator's compiled chain), against the next recorded sample.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import List, Optional

import numpy as np

from tspfl_core.goals import upright_deviation as goal_upright_deviation
from tspfl_core.goals import wrap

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


def link_angles(q) -> np.ndarray:
    """Absolute link angles theta (k, n): cumulative sums of q (k, n)."""
    return np.cumsum(np.atleast_2d(np.asarray(q, float)), axis=1)


def upright_deviation(q) -> np.ndarray:
    """(k,) rad: max over links of |wrap(theta_i - pi)| for states q
    (k, n) or one state (n,) (goals.upright_deviation, per sample)."""
    return goal_upright_deviation(np.atleast_2d(np.asarray(q, float)))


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


def com_unwound(theta_com) -> np.ndarray:
    """theta_com (k,) unwrapped along the run, shifted by 2 pi k so that the
    first sample is in (-pi, pi] (0 is hanging)."""
    th = np.asarray(theta_com, float)
    if th.size == 0:
        return th
    u = np.unwrap(th)
    return u - (u[0] - wrap(u[0]))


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


def balance_metrics(t, q, dq, theta_com=None, *,
                    tolerance: float = UPRIGHT_TOLERANCE,
                    hold_target: float = HOLD_TARGET,
                    plan_end: Optional[float] = None) -> BalanceMetrics:
    """The balance of a run from its samples t (k,), q, dq (k, n) and the
    COM angle theta_com (k,) (None: the COM figures stay NaN)."""
    t = np.asarray(t, float)
    q = np.atleast_2d(np.asarray(q, float))
    dq = np.atleast_2d(np.asarray(dq, float))
    m = BalanceMetrics(tolerance=tolerance, hold_target=hold_target,
                       plan_end=plan_end)
    if t.size == 0:
        return m
    dev = upright_deviation(q)
    i = arrival_index(dev, tolerance)
    if i is not None:
        m.arrived = True
        m.time_arrived = float(t[i])
        m.time_upright = float(t[-1] - t[i])
        m.upright_after_arrival = m.time_upright >= hold_target - 1e-9
    m.final_deviation = float(dev[-1])
    m.best_deviation = float(np.nanmin(dev))
    rates = np.abs(link_angles(dq)[-1])
    m.final_link_rates = rates.tolist()
    m.final_max_rate = float(rates.max()) if rates.size else 0.0
    m.final_joint_rates = np.abs(dq[-1]).tolist()
    if plan_end is not None and t[0] <= plan_end <= t[-1] + 1e-9:
        j = min(int(np.searchsorted(t, plan_end - 1e-9)), t.size - 1)
        m.deviation_at_plan_end = float(dev[j])
    if theta_com is not None:
        u = com_unwound(theta_com)
        m.com_angle_min, m.com_angle_max = float(u.min()), float(u.max())
        m.com_angle_range = m.com_angle_max - m.com_angle_min
        m.com_circled = bool(m.com_angle_range >= 2 * math.pi)
    if q.shape[1] > 1:
        m.max_joint_winding = float(np.max(np.abs(q[:, 1:])))
    return m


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
