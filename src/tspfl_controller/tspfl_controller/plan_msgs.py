"""tspfl_msgs/SwingUpPlan -> what the controller tracks (no rclpy).

The planner writes a plan with ``tspfl_planner.conversions.plan_to_msg``;
:func:`reference_from_msg` reads it back into a
:class:`~tspfl_controller.tracking.ReferenceTrajectory` (times in s from the
plan's start; joints in the robot's order) and checks it against the robot
the controller was configured with. Anything inconsistent raises
:class:`PlanError` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from tspfl_controller.task_space import TASK_SPACES, PointPolar, make_task_space
from tspfl_controller.tracking import (ReferenceTrajectory,
                                       feedback_gain_count)
from tspfl_sim.model import Robot


class PlanError(ValueError):
    """A plan message that cannot be tracked by this robot; says why."""


@dataclass(frozen=True)
class TrackedPlan:
    trajectory: ReferenceTrajectory
    task: str                     # a key of TASK_SPACES
    coordinate_names: Tuple[str, ...]
    coordinate_units: Tuple[str, ...]
    seed: int
    goal_level: int               # the level the planner searched for
    key: tuple                    # identifies the message (see plan_key)

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def seconds(duration) -> float:
    """builtin_interfaces Duration or Time -> s."""
    return duration.sec + 1e-9 * duration.nanosec


def plan_key(msg) -> tuple:
    """What tells two plan messages apart: stamp, seed, planning time, size.

    (Stamps alone are not enough: under use_sim_time in lockstep two plans
    can be made at the same sim time.)
    """
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, int(msg.seed),
            float(msg.statistics.planning_time),
            len(msg.joint_trajectory.points))


def _rows(points, field: str, width: int, what: str) -> np.ndarray:
    rows = [getattr(p, field) for p in points]
    bad = [i for i, r in enumerate(rows) if len(r) != width]
    if bad:
        raise PlanError(f'{what}.{field}: point {bad[0]} has '
                        f'{len(rows[bad[0]])} values, expected {width}')
    out = np.array([list(r) for r in rows], dtype=float).reshape(-1, width)
    if not np.all(np.isfinite(out)):
        raise PlanError(f'{what}.{field}: holds NaN or inf')
    return out


def _feedback(msg, p: int, n: int, order, duration: float):
    """(gains (k, p, 2n) in the robot's joint order, period s), or (None,
    0.0) for a plan without feedback. k must cover the plan: one gain per
    period of its ``duration`` (s)."""
    K = np.asarray(msg.feedback_gains, dtype=float)
    period = float(msg.feedback_period)
    if K.size == 0:
        return None, 0.0
    if not (math.isfinite(period) and period > 0.0):
        raise PlanError(f'feedback_period: must be > 0 with feedback_gains, '
                        f'got {period}')
    if K.size % (p * 2 * n):
        raise PlanError(f'feedback_gains: {K.size} values are not a whole '
                        f'number of {p} x {2 * n} gains')
    if not np.all(np.isfinite(K)):
        raise PlanError('feedback_gains: holds NaN or inf')
    K = K.reshape(-1, p, 2 * n)
    need = feedback_gain_count(duration, period)
    if K.shape[0] != need:
        raise PlanError(f'feedback_gains: {K.shape[0]} gains of '
                        f'{period} s, but the {duration:.3f} s plan needs '
                        f'{need}')
    cols = list(order) + [n + i for i in order]
    return K[:, :, cols], period


def reference_from_msg(robot: Robot, msg) -> TrackedPlan:
    """The plan as a ReferenceTrajectory in the robot's joint order."""
    if msg.joint_pattern.upper() != robot.pattern:
        raise PlanError(f'joint_pattern: the plan is for '
                        f'{msg.joint_pattern!r}, this robot is '
                        f'{robot.pattern!r}')
    jt, ts = msg.joint_trajectory, msg.task_space_trajectory
    names = list(jt.joint_names) or list(msg.joint_names)
    if sorted(names) != sorted(robot.joint_names):
        raise PlanError(f'joint_names: {names} are not the joints '
                        f'{list(robot.joint_names)}')
    order = [names.index(name) for name in robot.joint_names]
    if ts.task_space not in TASK_SPACES:
        raise PlanError(f'task_space_trajectory.task_space: unknown '
                        f'{ts.task_space!r}; known: {sorted(TASK_SPACES)}')
    if not jt.points:
        raise PlanError('joint_trajectory: no points')
    if len(ts.points) != len(jt.points):
        raise PlanError(f'task_space_trajectory: {len(ts.points)} points '
                        f'but joint_trajectory has {len(jt.points)}')
    t = np.array([seconds(p.time_from_start) for p in jt.points])
    t_task = np.array([seconds(p.time_from_start) for p in ts.points])
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise PlanError('joint_trajectory: time_from_start must increase')
    if np.max(np.abs(t - t_task)) > 1e-9:
        raise PlanError('task_space_trajectory: its times differ from '
                        'joint_trajectory')
    n = robot.n
    cols = {f: _rows(jt.points, f, n, 'joint_trajectory')[:, order]
            for f in ('positions', 'velocities', 'accelerations', 'effort')}
    p = len(ts.coordinate_names)
    task = make_task_space(ts.task_space)
    if isinstance(task, PointPolar) and task.dim != p:
        raise PlanError(f'task_space_trajectory.coordinate_names: '
                        f'{ts.task_space} has {task.dim} coordinates, the '
                        f'plan names {p}')
    task_rows = {f: _rows(ts.points, f, p, 'task_space_trajectory')
                 for f in ('y', 'y_dot', 'y_ddot')}
    tau = cols['effort']
    if np.any(tau[:, robot.passive] != 0.0):
        raise PlanError('joint_trajectory.effort: non-zero torque on a '
                        'passive joint')
    if t.size == 1:       # a single point: hold it (at() needs two samples)
        t = np.array([0.0, 1e-9])
        cols = {k: np.repeat(v, 2, 0) for k, v in cols.items()}
        task_rows = {k: np.repeat(v, 2, 0) for k, v in task_rows.items()}
    gains, period = _feedback(msg, p, n, order, float(t[-1] - t[0]))
    traj = ReferenceTrajectory(
        t=t - t[0], y=task_rows['y'], dy=task_rows['y_dot'],
        ddy=task_rows['y_ddot'], q=cols['positions'], dq=cols['velocities'],
        ddq=cols['accelerations'], tau=cols['effort'],
        feedback_gains=gains, feedback_period=period)
    return TrackedPlan(trajectory=traj, task=ts.task_space,
                       coordinate_names=tuple(ts.coordinate_names),
                       coordinate_units=tuple(ts.coordinate_units),
                       seed=int(msg.seed),
                       goal_level=int(msg.goal_level_requested),
                       key=plan_key(msg))
