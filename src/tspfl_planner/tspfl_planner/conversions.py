"""Plan -> tspfl_msgs/SwingUpPlan (the controller reads it back with
``tspfl_controller.plan_msgs.reference_from_msg``)."""

from __future__ import annotations


import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectoryPoint
from tspfl_msgs.msg import (PlannerStatistics, PlanVerification, SwingUpPlan,
                            TaskSpacePoint)

from tspfl_controller.plan_msgs import fill_feedback, fill_hold
from tspfl_planner import kernels
from tspfl_planner.balanced import com_angle_range
from tspfl_planner.planning import PlanOutcome
from tspfl_planner.search import PLANNING_TASKS

UNITS = {'angle': 'rad', 'radius': 'm'}


def duration(seconds: float) -> Duration:
    ns = int(round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def plan_to_msg(robot, outcome: PlanOutcome, *, seed: int, header,
                verify_step: float, segment_tolerance: float) -> SwingUpPlan:
    plan = outcome.plan
    res = plan.result
    opts = res.options
    tr = plan.trajectory
    msg = SwingUpPlan()
    msg.header = header
    msg.joint_pattern = robot.pattern
    msg.joint_names = list(robot.joint_names)
    msg.torque_limits = robot.torque_limits.tolist()
    msg.torque_margin = float(opts.torque_margin)
    msg.seed = int(seed)
    msg.goal_level_requested = int(opts.goal.level)
    jt = msg.joint_trajectory
    jt.header = header
    jt.joint_names = list(robot.joint_names)
    ts = msg.task_space_trajectory
    ts.task_space = plan.task
    ts.coordinate_names = list(plan.task_names)
    ts.coordinate_units = [UNITS[c] for c in PLANNING_TASKS[plan.task][1]]
    for k in range(tr.t.size):
        stamp = duration(tr.t[k])
        jt.points.append(JointTrajectoryPoint(
            positions=tr.q[k].tolist(), velocities=tr.dq[k].tolist(),
            accelerations=tr.ddq[k].tolist(), effort=tr.tau[k].tolist(),
            time_from_start=stamp))
        ts.points.append(TaskSpacePoint(
            y=tr.y[k].tolist(), y_dot=tr.dy[k].tolist(),
            y_ddot=tr.ddy[k].tolist(), time_from_start=stamp))
    if tr.feedback_gains is not None:
        fill_feedback(msg, SwingUpPlan.FEEDBACK_JOINT_TORQUE
                      if plan.feedback_kind == 'joint_torque'
                      else SwingUpPlan.FEEDBACK_TASK_ACCELERATION,
                      tr.feedback_gains, float(tr.feedback_period))
    if plan.hold is not None:
        h = plan.hold
        fill_hold(msg, h.position, h.gain, h.period, h.region)
    p = kernels.chain_params(robot)
    yq, _, _, _ = kernels.point_polar_batch(p, res.q[-1:], res.dq[-1:], 'com',
                                            ('angle', 'radius'))
    energy = kernels.energy_batch(p, res.q[-1:], res.dq[-1:])[0]
    msg.statistics = PlannerStatistics(
        nodes_simulated=int(res.stats.children_simulated),
        nodes_kept_per_depth=[int(x) for x in res.stats.nodes_per_depth],
        depth_reached=int(res.stats.depth_reached),
        step_duration=float(opts.step_duration),
        planning_time=float(outcome.planning_time),
        final_goal_error=float(res.goal_error),
        final_r_com_ratio=float(yq[0, 1] / robot.straight_com_radius()),
        final_energy_error=float(energy - kernels.upright_energy(p)),
        goal_level_reached=int(res.level),
        joint_winding=res.q[-1].tolist(),
        max_joint_winding=np.max(np.abs(tr.q), axis=0).tolist(),
        com_angle_range=com_angle_range(robot, tr.q))
    ref = plan.refinement
    if ref is not None:
        st = msg.statistics
        st.refine_warm_start = ref.warm_start
        st.refine_iterations = int(ref.iterations)
        st.refine_time = float(ref.time)
        if ref.final is not None:
            st.refine_cost = float(ref.final.cost)
            st.refine_max_defect = float(ref.final.max_defect)
    v = PlanVerification(integration_step=float(verify_step),
                         segment_tolerance=float(segment_tolerance))
    seg, cl = outcome.segments, outcome.closed_loop
    v.performed = seg is not None
    if seg is not None:
        v.segments_ok = bool(seg.ok)
        v.segment_max_error = float(seg.max_error)
        lim = robot.torque_limits[robot.actuated]
        v.max_torque_ratio = float(np.max(np.abs(res.tau[:, robot.actuated])
                                          / lim)) if res.tau.size else 0.0
    if cl is not None:
        v.closed_loop_ok = bool(cl.level >= opts.goal.level)
        v.closed_loop_goal_level = int(cl.level)
        v.hold_duration = float(getattr(cl, 'hold_duration', 0.0))
        v.final_deviation = float(getattr(cl, 'final_deviation', 0.0))
    v.message = '' if outcome.success else outcome.message
    msg.verification = v
    return msg
