"""The result of a closed-loop run, from what the simulator published (no rclpy).

Input: the /joint_states the simulator published (t, q, q', effort) and, for
the tracking error, the reference y_d the controller reported per stamp
(/controller_state). When the simulated robot is imperfect the motion is
judged on its true state (/sim/true_joint_states, matched to /joint_states
by stamp: :class:`StatePairs`), with the motors' torque from /joint_states;
:class:`MeasurementError` compares the two, :class:`PushRecovery` says
whether and when the chain was upright again after each push. Every figure of the motion (goal levels, theta_com,
r_com, winding, torques, the balance at the upright) is computed by
:class:`tspfl_core.metrics.RunMetrics`, the same code tspfl_review uses;
this module holds the summary's record and its text.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Dict, List, Optional

import numpy as np

from tspfl_core.goals import GoalSpec, wrap
from tspfl_core.metrics import (UPRIGHT_TOLERANCE, BalanceMetrics, RunMetrics,
                                RunningRms, format_balance, upright_deviation)
from tspfl_core.model import Robot
from tspfl_core.task_space import make_task_space, task_error


MEASURED = '/joint_states'
TRUE = '/sim/true_joint_states'


@dataclass
class PushResult:
    """One push the bringup asked /sim/push for, and the chain after it;
    times in s after the start of tracking."""
    joint: str
    torque: float                          # N m
    duration: float                        # s
    after_plan_end: float                  # s, as asked
    scheduled: bool = False                # /sim/push accepted it
    message: str = ''                      # its answer
    time: Optional[float] = None           # s, the push's start
    max_deviation: Optional[float] = None  # rad, from its start to the next push or the end
    left_upright: bool = False             # the deviation reached the tolerance after it
    recovered: bool = False                # upright again before the next push or the end
    recovery_time: Optional[float] = None  # s from the push's start to back within the tolerance (and stayed)


@dataclass
class RunSummary:
    pattern: str
    planned: bool
    plan_message: str = ''
    planning_time: float = 0.0            # s, the planner's own figure
    plan_call_time: float = 0.0           # s of wall time the service call took
    plan_duration: float = 0.0            # s
    plan_goal_level: int = 0              # what the plan itself reached
    goal_level_requested: int = 0
    samples: int = 0                      # /joint_states messages used
    duration: float = 0.0                 # s of sim time covered from the start
    level_reached: int = 0                # best level over the run
    level_name: str = 'none'
    time_reached: Optional[float] = None  # s after the start, first at level >= 1
    level_times: Dict[int, float] = field(default_factory=dict)
    theta_error_at_reached: Optional[float] = None   # rad, |theta_com - pi|
    r_com_at_reached: Optional[float] = None         # m
    r_com_ratio_at_reached: Optional[float] = None   # of the straight chain
    best_theta_error: float = float('nan')           # rad, over the run
    final_theta_error: float = float('nan')          # rad
    final_r_com_ratio: float = float('nan')
    final_level: int = 0
    winding_at_reached: Optional[List[float]] = None  # rad, max |q_i| so far
    max_winding: List[float] = field(default_factory=list)  # rad, whole run
    replans: int = 0                      # re-plans adopted over the run
    replan_attempts: int = 0              # re-plan requests
    replans_before_reached: Optional[int] = None   # adopted before level 1
    plan_feedback_share: Optional[float] = None  # of the tracking reports: v from the plan's gains
    max_torque: List[float] = field(default_factory=list)    # N m per joint
    torque_limits: List[float] = field(default_factory=list)  # N m per joint
    torque_within_limits: bool = True
    passive_torque_zero: bool = True
    rms_task_error: List[float] = field(default_factory=list)  # unit_i
    task_coordinates: List[str] = field(default_factory=list)
    saturated_share: float = 0.0          # of the sim's samples at a limit
    wall_time: float = 0.0                # s, the execution part
    real_time_factor: float = 0.0         # sim s per wall s while executing
    # upright deviation (max over links of |theta_i - pi|), arrival, time
    # upright, final rates, the COM's unwound angle range, max |q_i| (i >= 2);
    # times in s after the start, like time_reached
    balance: BalanceMetrics = field(default_factory=BalanceMetrics)
    # an imperfect robot: what the motion was judged on (MEASURED or TRUE),
    # the simulator's perturbations (/sim/status), the measured minus the
    # true state (RMS per joint, matched stamps from the start of tracking)
    judged_on: str = MEASURED
    perturbations: str = ''
    estimator: str = ''                   # the controller's (ControllerState.estimator)
    measured_position_rms: List[float] = field(default_factory=list)  # rad
    measured_velocity_rms: List[float] = field(default_factory=list)  # rad/s
    measured_samples: int = 0             # matched pairs
    # pushes asked for on /sim/push; pushes_applied from /sim/status
    pushes: List[PushResult] = field(default_factory=list)
    pushes_applied: Optional[int] = None
    upright_before_push: Optional[float] = None   # s: upright from then to the first push

    def to_dict(self) -> dict:
        return asdict(self)


def apply_metrics(metrics: RunMetrics, summary: RunSummary) -> RunSummary:
    """Fill the motion part of ``summary`` from ``metrics``."""
    m = metrics.swing_up()
    s = summary
    s.torque_limits = metrics.limits.tolist()
    s.samples = m.samples
    if not m.samples:
        return s
    for name in ('duration', 'level_reached', 'level_name', 'level_times',
                 'time_reached', 'theta_error_at_reached', 'r_com_at_reached',
                 'r_com_ratio_at_reached', 'winding_at_reached',
                 'best_theta_error', 'final_theta_error', 'final_r_com_ratio',
                 'final_level', 'max_winding', 'max_torque',
                 'torque_within_limits', 'passive_torque_zero',
                 'saturated_share'):
        setattr(s, name, getattr(m, name))
    s.balance = metrics.balance()
    return s


def summarize_motion(robot: Robot, goal: GoalSpec, t, q, dq, effort, *,
                     t_start: float, summary: RunSummary) -> RunSummary:
    """Fill the motion part of ``summary`` from the simulator's samples at
    t >= t_start (t in s of sim time, q, dq, effort (k, n))."""
    metrics = RunMetrics(robot, goal, t_start=t_start,
                         plan_end=summary.plan_duration
                         if summary.plan_duration > 0 else None)
    metrics.extend(t, q, dq, effort)
    return apply_metrics(metrics, summary)


class StatePairs:
    """Measured and true joint states matched by their stamp (ns), as the
    two topics arrive in either order; each stamp is paired once (a
    resend of a waiting state repeats it). Memory: at most ``window``
    unmatched states of each kind."""

    def __init__(self, window: int = 2000):
        self.window = window
        self.measured: Dict[int, tuple] = {}
        self.true: Dict[int, tuple] = {}
        self.last: Optional[int] = None   # stamp of the newest pair

    def _keep(self, box, ns, value):
        box[ns] = value
        while len(box) > self.window:
            del box[next(iter(box))]

    def add_measured(self, ns: int, q, dq, effort):
        """(ns, q_meas, dq_meas, effort, q_true, dq_true) when the true
        state of this stamp is there, else None."""
        if self.last is not None and ns <= self.last:
            return None
        true = self.true.pop(ns, None)
        if true is None:
            self._keep(self.measured, ns, (q, dq, effort))
            return None
        return self._pair(ns, (q, dq, effort), true)

    def add_true(self, ns: int, q, dq):
        if self.last is not None and ns <= self.last:
            return None
        meas = self.measured.pop(ns, None)
        if meas is None:
            self._keep(self.true, ns, (q, dq))
            return None
        return self._pair(ns, meas, (q, dq))

    def _pair(self, ns, meas, true):
        self.last = ns
        for box in (self.measured, self.true):
            for k in [k for k in box if k <= ns]:
                del box[k]
        return (ns, meas[0], meas[1], meas[2], true[0], true[1])


class MeasurementError:
    """RMS per joint of the measured minus the true positions (wrapped)
    and velocities."""

    def __init__(self):
        self.position, self.velocity = RunningRms(), RunningRms()

    def add(self, q_meas, dq_meas, q_true, dq_true) -> None:
        self.position.add(wrap(np.asarray(q_meas, float)
                               - np.asarray(q_true, float)))
        self.velocity.add(np.asarray(dq_meas, float)
                          - np.asarray(dq_true, float))

    @property
    def samples(self) -> int:
        return self.position.count


class PushRecovery:
    """Whether the chain was upright (every link within ``tolerance`` of
    pi, :func:`tspfl_core.metrics.upright_deviation`) before the first push
    and again after each one, from samples (t, q) fed in time order. Each
    push's window runs from its start to the next push's start or the end
    of the run; the chain recovered when it was within the tolerance at
    the window's end, and its recovery time is from the push's start to
    the beginning of that last stretch within the tolerance. Push times
    (s, the samples' axis) may be added while the samples come, before the
    samples reach them."""

    def __init__(self, tolerance: float = UPRIGHT_TOLERANCE):
        self.tolerance = tolerance
        self.starts: List[float] = []
        # per window (0: before the first push): [since, max_dev, left, seen]
        self.windows: List[list] = [[None, 0.0, False, False]]

    def add_push(self, start: float) -> None:
        self.starts.append(float(start))
        self.starts.sort()
        self.windows.append([None, 0.0, False, False])

    def add(self, t: float, q) -> None:
        k = int(np.searchsorted(self.starts, t, side='right'))
        w = self.windows[k]
        dev = float(upright_deviation(q)[0])
        w[3] = True
        w[1] = max(w[1], dev) if np.isfinite(dev) else float('inf')
        if dev < self.tolerance:
            if w[0] is None:
                w[0] = float(t)
        else:
            w[0] = None
            w[2] = True

    def upright_since(self, k: int) -> Optional[float]:
        """The start of window k's last stretch within the tolerance that
        lasts to its end (None: not upright at its end)."""
        return self.windows[k][0]

    def result(self, k: int) -> dict:
        """Push k (0-based, in time order): max_deviation, left_upright,
        recovered, recovery_time."""
        since, max_dev, left, seen = self.windows[k + 1]
        if not seen:
            return {}
        return {'max_deviation': max_dev, 'left_upright': left,
                'recovered': since is not None,
                'recovery_time': (None if since is None
                                  else max(0.0, since - self.starts[k]))}


class TrackingError:
    """RMS over matching stamps of y_d (reported by the controller) minus y
    computed from the simulator's q (angles wrapped), taken as the two
    streams arrive, in bounded memory: the last ``window`` joint states
    and the references not yet matched are kept; for each stamp the last
    joint state and the last reference count. A reference is matched once
    ``lag`` newer joint states have arrived (or at :meth:`value`); one
    whose stamp is no longer in the window is dropped."""

    def __init__(self, robot: Robot, task_name: str, window: int = 4096,
                 lag: int = 256):
        self.robot, self.task = robot, make_task_space(task_name)
        self.window, self.lag = window, lag
        self.states: Dict[float, tuple] = {}   # stamp -> (q, dq), in order
        self.refs: Dict[float, list] = {}      # stamp -> y_d, in order
        self.rms = RunningRms()
        self._since = 0

    def add_state(self, t: float, q, dq) -> None:
        self.states.pop(t, None)
        self.states[t] = (q, dq)
        while len(self.states) > self.window:
            del self.states[next(iter(self.states))]
        self._since += 1
        if self._since >= self.lag:
            self._since = 0
            stamps = list(self.states)
            self._match(stamps[-self.lag] if len(stamps) >= self.lag
                        else stamps[0])

    def add_reference(self, t: float, y_desired) -> None:
        self.refs.pop(t, None)
        self.refs[t] = list(y_desired)
        while len(self.refs) > self.window:
            del self.refs[next(iter(self.refs))]

    def _match(self, up_to: float) -> None:
        for t in [t for t in self.refs if t <= up_to]:
            yd = self.refs.pop(t)
            state = self.states.get(t)
            if state is None:
                continue
            y = self.task.evaluate(self.robot, np.asarray(state[0], float),
                                   np.asarray(state[1], float)).y
            self.rms.add(task_error(self.task, yd, y))

    def value(self) -> np.ndarray:
        self._match(float('inf'))
        return self.rms.value()


def rms_tracking_error(robot: Robot, task_name: str, t, q, dq,
                       ref_t, ref_y) -> np.ndarray:
    """RMS over matching stamps of y_d minus y, from whole arrays; (p,)."""
    e = TrackingError(robot, task_name, window=max(1, len(t), len(ref_t)))
    for tt, yd in zip(ref_t, ref_y):
        e.add_reference(round(float(tt), 9), yd)
    for i, tt in enumerate(t):
        e.add_state(round(float(tt), 9), q[i], dq[i])
    return e.value()


def format_summary(s: RunSummary) -> str:
    def f(x, fmt='{:.3f}'):
        return 'n/a' if x is None else fmt.format(x)
    lines = [f'=== tspfl closed-loop run: {s.pattern} ===']
    if not s.planned:
        lines.append(f'planned:        NO ({s.plan_message})')
        lines.append(f'planning time:  {s.planning_time:.2f} s (call took '
                     f'{s.plan_call_time:.2f} s)')
        return '\n'.join(lines)
    lines += [
        f'planned:        yes in {s.planning_time:.2f} s (call took '
        f'{s.plan_call_time:.2f} s): {s.plan_duration:.2f} s plan, plan '
        f'reaches level {s.plan_goal_level} (requested '
        f'{s.goal_level_requested})',
        f'executed:       {s.duration:.2f} s of sim time in {s.wall_time:.2f} '
        f's of wall time ({s.real_time_factor:.2f} x real time), '
        f'{s.samples} joint states',
        f'goal level:     {s.level_reached} ({s.level_name})'
        + (f', first reached at t = {s.time_reached:.3f} s after the start'
           if s.time_reached is not None else ': level 1 never reached'),
    ]
    if s.time_reached is not None:
        lines.append(
            f'  at that time: |theta_com - pi| = '
            f'{f(s.theta_error_at_reached)} rad, r_com = '
            f'{f(s.r_com_at_reached)} m ({f(s.r_com_ratio_at_reached, "{:.2f}")}'
            f' of straight), joint winding max |q_i| = '
            + ' '.join(f'{x:.2f}' for x in s.winding_at_reached) + ' rad')
        if len(s.level_times) > 1:
            lines.append('  levels:       ' + ', '.join(
                f'{k} at {v:.3f} s' for k, v in sorted(s.level_times.items())))
    lines += [
        f'best |theta_com - pi|: {s.best_theta_error:.3f} rad; at the end '
        f'{s.final_theta_error:.3f} rad, r_com {s.final_r_com_ratio:.2f} of '
        f'straight, level {s.final_level}',
        'max winding:    ' + ' '.join(f'{x:.2f}' for x in s.max_winding)
        + ' rad (max |q_i| over the run)',
        f're-plans:       {s.replans} received ({s.replan_attempts} '
        f'requested)' + (f', {s.replans_before_reached} of them before '
                         f'level 1' if s.replans_before_reached is not None
                         else ''),
        'feedback:       ' + ('n/a' if s.plan_feedback_share is None else
                             f"the plan's time-varying LQR in "
                             f'{100 * s.plan_feedback_share:.0f}% of the '
                             f"controller's tracking reports (else PD on y)"),
        'max |torque|:   ' + ', '.join(
            f'{m:.3f}/{lim:.1f}' for m, lim in zip(s.max_torque,
                                                   s.torque_limits))
        + ' N m (applied/limit per joint)'
        + ('' if s.torque_within_limits else '  BEYOND A LIMIT')
        + ('' if s.passive_torque_zero else '  PASSIVE TORQUE NOT ZERO'),
        f'saturation:     {100 * s.saturated_share:.0f}% of the samples had '
        f'a joint at its limit',
        'RMS task error: ' + (', '.join(
            f'{name} {e:.4f}' for name, e in zip(s.task_coordinates,
                                                 s.rms_task_error))
            or 'n/a') + ' (y_d - y, y from the simulator'
        + (', true state)' if s.judged_on == TRUE else ')'),
    ]
    lines += format_imperfect(s)
    lines += format_balance(s.balance)
    lines += format_pushes(s)
    return '\n'.join(lines)


def _values(x, fmt='{:.2g}') -> str:
    return ' '.join(fmt.format(v) for v in x)


def format_imperfect(s: RunSummary) -> List[str]:
    """What the run was judged on and how far the measurement was from the
    truth (nothing for a perfect robot with no push)."""
    lines = []
    if s.judged_on == TRUE:
        lines.append(f'judged on:      the true state ({TRUE}); the '
                     f'controller saw {MEASURED} as measured')
    if s.perturbations:
        lines.append(f'imperfect:      {s.perturbations}')
    if s.measured_samples:
        lines.append(f'measured-true:  RMS per joint: positions '
                     f'{_values(s.measured_position_rms)} rad, velocities '
                     f'{_values(s.measured_velocity_rms)} rad/s '
                     f'({s.measured_samples} matched stamps)')
    if s.estimator and (s.judged_on == TRUE or s.estimator != 'none'):
        lines.append(f'estimator:      {s.estimator} (the controller\'s '
                     f'estimator.kind)')
    return lines


def format_pushes(s: RunSummary) -> List[str]:
    if not s.pushes:
        return []
    scheduled = sum(p.scheduled for p in s.pushes)
    applied = ('' if s.pushes_applied is None else
               f', {s.pushes_applied} applied (/sim/status pushes_applied)')
    tol = s.balance.tolerance
    before = ('' if s.upright_before_push is None else
              f'; upright (within {tol:g} rad) from t = '
              f'{s.upright_before_push:.3f} s to the first push')
    lines = [f'pushes:         {len(s.pushes)} asked for, {scheduled} '
             f'scheduled{applied}{before}']
    for i, p in enumerate(s.pushes, 1):
        head = (f'  push {i}:       {p.torque:g} N m for {p.duration:g} s on '
                f'{p.joint}')
        if not p.scheduled:
            lines.append(f'{head}: NOT SCHEDULED ({p.message})')
            continue
        when = (f' at t = {p.time:.3f} s ({p.after_plan_end:g} s after the '
                f"plan's end)" if p.time is not None else '')
        if p.max_deviation is None:
            lines.append(f'{head}{when}: the run ended before it')
            continue
        if not p.left_upright:
            after = f'stayed within {tol:g} rad'
        elif p.recovered:
            after = f'recovered after {p.recovery_time:.3f} s'
        else:
            after = 'did not recover'
        lines.append(f'{head}{when}: max deviation {p.max_deviation:.2g} '
                     f'rad, {after}'
                     + (f' (back within {tol:g} rad and stayed)'
                        if p.left_upright and p.recovered else ''))
    return lines

