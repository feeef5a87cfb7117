"""Checks of a plan at a fine step: against Pinocchio, and in closed loop.

The system is chaotic (docs/design.md: plan and replay separate about x2
per 0.15 s), so a whole-plan open-loop replay proves nothing. Two checks instead:

(a) segments: from the plan's state at each knot, Pinocchio RK4 at
    ``fine_step`` with the plan's held torque reproduces the next knot
    within ``tolerance``; every torque within its limit; passive torques
    exactly zero.
(b) closed loop: the task-space PFL tracking law (``tspfl_core.tracking``,
    the controller node's ``TrackingLaw``) tracks the plan on the simulator
    node's own physics (``tspfl_core.chain``: RK4 on the closed-form
    dynamics, tested against Pinocchio) with the torque limits enforced,
    from the plan's start, and must reach the plan's goal level. Both are
    the nodes' own code, so in lockstep the nodes reproduce this run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.dynamics import rk4_step
from tspfl_core.goals import GoalSpec, goal_levels, wrap
from tspfl_core.model import Robot
from tspfl_core.task_space import make_task_space
from tspfl_core.tracking import TrackingGains, TrackingLaw
from tspfl_planner.progress import poll


@dataclass
class SegmentReport:
    ok: bool
    max_error: float        # largest |state difference| at a knot (rad, rad/s)
    worst_segment: int
    torque_ok: bool
    passive_zero: bool
    message: str
    max_speed: float = 0.0  # rad/s, fastest joint at any fine step
    speed_ok: bool = True


def verify_segments(robot: Robot, plan, *, fine_step: float = 1e-3,
                    tolerance: float = 1e-3, max_joint_speed: float = 0.0,
                    speed_tolerance: float = 1e-3,
                    should_stop=None) -> SegmentReport:
    """Each segment integrated with Pinocchio at ``fine_step`` from its
    knot. With ``max_joint_speed`` > 0 (rad/s) every |q_i'| at every fine
    step must stay within it (relative ``speed_tolerance``).
    ``should_stop()`` (optional) is polled per segment: raises
    progress.Cancelled."""
    res = plan.result
    limits = robot.torque_limits
    passive_zero = bool(np.all(res.tau[:, robot.passive] == 0.0))
    torque_ok = bool(np.all(np.abs(res.tau) <= limits[None, :] + 1e-12))
    worst, worst_i = 0.0, -1
    fastest = float(np.max(np.abs(res.dq)))
    for i in range(res.tau.shape[0]):
        poll(should_stop, 'during the segment check')
        span = res.t[i + 1] - res.t[i]
        # the reference steps at least 4 times finer than the search did
        steps = max(1, int(round(span / fine_step)), 4 * res.substeps[i])
        h = span / steps
        q, dq = res.q[i].copy(), res.dq[i].copy()
        for _ in range(steps):
            q, dq = rk4_step(robot, q, dq, res.tau[i], h)
            fastest = max(fastest, float(np.max(np.abs(dq))))
        err = max(np.abs(q - res.q[i + 1]).max(),
                  np.abs(dq - res.dq[i + 1]).max())
        if err > worst:
            worst, worst_i = err, i
    speed_ok = max_joint_speed <= 0 or \
        fastest <= max_joint_speed * (1 + speed_tolerance)
    ok = passive_zero and torque_ok and worst <= tolerance and speed_ok
    parts = []
    if not passive_zero:
        parts.append('non-zero torque on a passive joint')
    if not torque_ok:
        parts.append('a torque beyond its limit')
    if worst > tolerance:
        parts.append(f'segment {worst_i} misses its knot by {worst:.2e} '
                     f'> {tolerance:.0e}')
    if not speed_ok:
        parts.append(f'a joint reaches {fastest:.2f} rad/s > the bound '
                     f'{max_joint_speed:g} rad/s')
    bound = (f', joints within {fastest:.2f} rad/s (bound '
             f'{max_joint_speed:g})' if max_joint_speed > 0 else '')
    return SegmentReport(ok, worst, worst_i, torque_ok, passive_zero,
                         '; '.join(parts) or
                         f'{res.tau.shape[0]} segments reproduce their knots '
                         f'within {worst:.1e} (tolerance {tolerance:.0e})'
                         f'{bound}', fastest, speed_ok)


def state_level(goal: GoalSpec, com_polar, robot: Robot, r_straight: float,
                q, dq, winding) -> int:
    """The goal level of one state (q, dq (n,)) whose path wound the joints
    up to ``winding`` (n,); ``com_polar`` the (theta_com, r_com) task space."""
    theta, r = com_polar.evaluate(robot, q, dq).y
    return int(goal_levels(goal, np.array([theta]), np.array([r]),
                           r_straight, q[None], dq[None], winding[None])[0])


@dataclass
class ClosedLoopReport:
    level: int               # best goal level reached by the tracked motion
    time_reached: Optional[float]   # s, first time at the plan's level
    rms_error: np.ndarray    # (p,) RMS of y_d - y over the plan's duration
    max_torque: np.ndarray   # (n,) N m, largest |tau| applied
    saturated_fraction: float
    final_theta_error: float  # rad, |theta_com - pi| at the end
    t: np.ndarray = field(repr=False, default=None)
    q: np.ndarray = field(repr=False, default=None)
    tau: np.ndarray = field(repr=False, default=None)


def track_in_closed_loop(robot: Robot, plan, *, gains: TrackingGains =
                         TrackingGains(), physics_step: float = 1e-3,
                         control_period: float = 2e-3, hold: float = 0.5,
                         goal: Optional[GoalSpec] = None,
                         record: bool = False,
                         should_stop=None) -> ClosedLoopReport:
    """Simulate the tracking law on the plan (RK4 at ``physics_step``, control
    held for ``control_period``, torques clipped), for the plan's duration
    plus ``hold`` s holding the last target. ``should_stop()`` (optional) is
    polled every 50 control periods: raises progress.Cancelled."""
    goal = goal or plan.result.options.goal
    task = make_task_space(plan.task)
    law = TrackingLaw(robot, task, gains)      # as the controller node runs it
    chain = chain_params(robot)                # as the simulator integrates
    com_polar = make_task_space('com_polar')   # (theta_com, r_com) for goals
    traj = plan.trajectory
    q, dq = traj.q[0].copy(), traj.dq[0].copy()
    per = max(1, int(round(control_period / physics_step)))
    total = int(round((plan.duration + hold) / physics_step))
    r_straight = robot.straight_com_radius()
    winding = np.abs(q)
    best_level, t_reached = 0, None
    errs, sat_count, ctrl_count = [], 0, 0
    max_tau = np.zeros(robot.n)
    log_t, log_q, log_tau = [], [], []
    tau = np.zeros(robot.n)
    for k in range(total):
        t = k * physics_step
        if k % per == 0:
            if k % (50 * per) == 0:
                poll(should_stop, 'during the closed-loop check')
            ref = traj.at(t)
            out = law(q, dq, ref)
            tau = out.tau
            ctrl_count += 1
            sat_count += bool(np.any(out.saturated))
            if t <= plan.duration:
                errs.append(out.error)
            lvl = state_level(goal, com_polar, robot, r_straight, q, dq,
                              winding)
            if lvl > best_level:
                best_level = lvl
                if lvl >= goal.level and t_reached is None:
                    t_reached = t
        max_tau = np.maximum(max_tau, np.abs(tau))
        if record:
            log_t.append(t)
            log_q.append(q.copy())
            log_tau.append(tau.copy())
        q, dq = rk4_steps(chain, q, dq, tau, physics_step)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            break
        winding = np.maximum(winding, np.abs(q))
    final_err = abs(wrap(com_polar.evaluate(robot, q, dq).y[0] - np.pi))
    errs = np.array(errs) if errs else np.zeros((1, traj.y.shape[1]))
    return ClosedLoopReport(
        level=best_level, time_reached=t_reached,
        rms_error=np.sqrt(np.mean(errs ** 2, axis=0)), max_torque=max_tau,
        saturated_fraction=sat_count / max(ctrl_count, 1),
        final_theta_error=float(final_err),
        t=np.array(log_t) if record else None,
        q=np.array(log_q) if record else None,
        tau=np.array(log_tau) if record else None)

