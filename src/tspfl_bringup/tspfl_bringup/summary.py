"""The result of a closed-loop run, from what the simulator published (no rclpy).

Input: the /joint_states the simulator published (t, q, q', effort) and, for
the tracking error, the reference y_d the controller reported per stamp
(/controller_state). Everything about the motion (goal levels, theta_com,
r_com, winding, torques, the balance at the upright) is computed from the
simulator's own messages; the balance metrics are those of
:mod:`tspfl_recording.balance_metrics`, shared with tspfl_review.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Dict, List, Optional

import numpy as np

from tspfl_recording.balance_metrics import (BalanceMetrics, balance_metrics,
                                           format_balance)
from tspfl_core.task_space import make_task_space, task_error
from tspfl_core import kernels
from tspfl_core.goals import LEVEL_NAMES, GoalSpec, goal_levels, wrap
from tspfl_core.model import Robot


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

    def to_dict(self) -> dict:
        return asdict(self)


def com_polar(robot: Robot, q, dq):
    """(theta_com, r_com) (k,) each for states q, dq (k, n)."""
    p = kernels.chain_params(robot)
    y, _, _, _ = kernels.point_polar_batch(p, np.asarray(q, float),
                                           np.asarray(dq, float), 'com',
                                           ('angle', 'radius'))
    return y[:, 0], y[:, 1]


def summarize_motion(robot: Robot, goal: GoalSpec, t, q, dq, effort, *,
                     t_start: float, summary: RunSummary) -> RunSummary:
    """Fill the motion part of ``summary`` from the simulator's samples at
    t >= t_start (t in s of sim time, q, dq, effort (k, n))."""
    t = np.asarray(t, float)
    keep = t >= t_start - 1e-12
    t, q, dq = t[keep], np.asarray(q, float)[keep], np.asarray(dq, float)[keep]
    effort = np.asarray(effort, float)[keep]
    s = summary
    s.samples = int(t.size)
    s.torque_limits = robot.torque_limits.tolist()
    if t.size == 0:
        return s
    s.duration = float(t[-1] - t_start)
    theta, r = com_polar(robot, q, dq)
    r_straight = robot.straight_com_radius()
    winding = np.maximum.accumulate(np.abs(q), axis=0)
    levels = goal_levels(goal, theta, r, r_straight, q, dq, winding)
    err = np.abs(wrap(theta - np.pi))
    s.level_reached = int(levels.max())
    s.level_name = LEVEL_NAMES[s.level_reached]
    for lvl in range(1, s.level_reached + 1):
        s.level_times[lvl] = float(t[np.argmax(levels >= lvl)] - t_start)
    if s.level_reached >= 1:
        i = int(np.argmax(levels >= 1))
        s.time_reached = float(t[i] - t_start)
        s.theta_error_at_reached = float(err[i])
        s.r_com_at_reached = float(r[i])
        s.r_com_ratio_at_reached = float(r[i] / r_straight)
        s.winding_at_reached = winding[i].tolist()
    s.best_theta_error = float(err.min())
    s.final_theta_error = float(err[-1])
    s.final_r_com_ratio = float(r[-1] / r_straight)
    s.final_level = int(levels[-1])
    s.max_winding = winding[-1].tolist()
    s.max_torque = np.max(np.abs(effort), axis=0).tolist()
    limits = robot.torque_limits
    s.torque_within_limits = bool(np.all(np.abs(effort) <= limits + 1e-12))
    s.passive_torque_zero = bool(np.all(effort[:, robot.passive] == 0.0))
    A = robot.actuated
    at_limit = np.abs(effort[:, A]) >= limits[A] * (1 - 1e-9)
    s.saturated_share = float(np.mean(np.any(at_limit, axis=1)))
    s.balance = balance_metrics(
        t - t_start, q, dq, theta,
        plan_end=s.plan_duration if s.plan_duration > 0 else None)
    return s


def rms_tracking_error(robot: Robot, task_name: str, t, q, dq,
                       ref_t, ref_y) -> np.ndarray:
    """RMS over matching stamps of y_d (reported by the controller) minus y
    computed from the simulator's q (angles wrapped); (p,)."""
    task = make_task_space(task_name)
    index = {round(float(x), 9): i for i, x in enumerate(t)}
    errs = []
    for tt, yd in zip(ref_t, ref_y):
        i = index.get(round(float(tt), 9))
        if i is None:
            continue
        y = task.evaluate(robot, q[i], dq[i]).y
        errs.append(task_error(task, yd, y))
    if not errs:
        return np.zeros(0)
    e = np.array(errs)
    return np.sqrt(np.mean(e ** 2, axis=0))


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
            or 'n/a') + ' (y_d - y, y from the simulator)',
    ]
    lines += format_balance(s.balance)
    return '\n'.join(lines)

