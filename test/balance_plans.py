"""Hand-built plans that end at the upright, as SwingUpPlan messages: the
chain resting at the upright equilibrium for ``duration`` s, with the
joint-torque time-varying LQR along it and the upright's hold gain
(tspfl_core.balance), written with plan_msgs.fill_feedback and
fill_hold. Shared by the plain tests and the DDS tests."""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tspfl_core import balance
from tspfl_core.task_space import make_task_space
from tspfl_core.tracking import ReferenceTrajectory
from tspfl_msgs.msg import SwingUpPlan, TaskSpacePoint, TaskSpaceTrajectory
from tspfl_ros.messages import FEEDBACK_JOINT_TORQUE, fill_feedback, fill_hold


def _duration(t: float) -> Duration:
    ns = int(round(t * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def upright_trajectory(robot, duration: float, knot: float = 0.02):
    """The upright equilibrium at rest for ``duration`` s, a knot every
    ``knot`` s: (ReferenceTrajectory, the upright q)."""
    n = robot.n
    q_star = np.zeros(n)
    q_star[0] = math.pi
    k = round(duration / knot)
    t = knot * np.arange(k + 1)
    q = np.repeat(q_star[None], k + 1, 0)
    zero = np.zeros((k + 1, n))
    y = make_task_space('com_polar').compute(robot, q_star, zero[0]).y
    ys = np.repeat(y[None], k + 1, 0)
    return ReferenceTrajectory(t=t, y=ys, dy=np.zeros_like(ys),
                               ddy=np.zeros_like(ys), q=q, dq=zero,
                               ddq=zero.copy(), tau=zero.copy()), q_star


def upright_plan_msg(robot, duration: float = 1.0, *, period: float = 0.002,
                     physics_step: float = 0.001, region: float = 1.0,
                     seed: int = 7, stamp_sec: int = 0) -> SwingUpPlan:
    """A SwingUpPlan along the upright at rest with joint-torque TVLQR
    gains and the hold (joints in the robot's order)."""
    traj, q_star = upright_trajectory(robot, duration)
    K_hold, S = balance.upright_hold_gain(robot, q_star, period, physics_step)
    gains = balance.joint_tvlqr(robot, traj, period, physics_step, S)
    names = list(robot.joint_names)
    header = Header(stamp=Time(sec=stamp_sec), frame_id='base_link')
    jt = JointTrajectory(header=header, joint_names=names)
    ts = TaskSpaceTrajectory(task_space='com_polar',
                             coordinate_names=['theta_com', 'r_com'],
                             coordinate_units=['rad', 'm'])
    for k in range(traj.t.size):
        stamp = _duration(traj.t[k])
        jt.points.append(JointTrajectoryPoint(
            positions=traj.q[k].tolist(), velocities=traj.dq[k].tolist(),
            accelerations=traj.ddq[k].tolist(), effort=traj.tau[k].tolist(),
            time_from_start=stamp))
        ts.points.append(TaskSpacePoint(
            y=traj.y[k].tolist(), y_dot=traj.dy[k].tolist(),
            y_ddot=traj.ddy[k].tolist(), time_from_start=stamp))
    msg = SwingUpPlan(
        header=header, joint_pattern=robot.pattern, joint_names=names,
        torque_limits=robot.torque_limits.tolist(), torque_margin=0.1,
        seed=seed, goal_level_requested=SwingUpPlan.GOAL_LEVEL_BALANCED,
        joint_trajectory=jt, task_space_trajectory=ts)
    fill_feedback(msg, FEEDBACK_JOINT_TORQUE, gains, period)
    fill_hold(msg, q_star, K_hold, period, region)
    return msg
