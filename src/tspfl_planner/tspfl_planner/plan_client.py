"""plan_client: call /plan_swing_up from the command line (what
``ros2 service call /plan_swing_up tspfl_msgs/srv/PlanSwingUp ...`` does on a
full ROS install), print the outcome and statistics, optionally save the plan.

    plan_client --seed 3 --max-planning-time 30 --goal-level 1 --save plan.json
"""

from __future__ import annotations

import argparse
import json
import sys

import rclpy
from rclpy.node import Node
from tspfl_msgs.srv import PlanSwingUp

ERROR_NAMES = {getattr(PlanSwingUp.Response, k): k for k in
               dir(PlanSwingUp.Response) if k.startswith('ERROR_')}


def floats(text: str):
    return [float(x) for x in text.replace(',', ' ').split()] if text else []


def build_request(args) -> PlanSwingUp.Request:
    req = PlanSwingUp.Request()
    req.start_position = floats(args.start_position)
    req.start_velocity = floats(args.start_velocity)
    req.max_planning_time = args.max_planning_time
    req.seed = args.seed
    req.goal_level = args.goal_level
    req.depth_limit = args.depth_limit
    req.actions_per_dim = args.actions_per_dim
    req.nodes_per_depth = args.nodes_per_depth
    req.step_duration = args.step_duration
    req.pruning_alpha = args.pruning_alpha
    req.torque_margin = args.torque_margin
    return req


def plan_to_dict(plan) -> dict:
    """The plan as plain JSON-able data (lists of floats)."""
    def t(d):
        return d.sec + 1e-9 * d.nanosec
    jt, ts, st = plan.joint_trajectory, plan.task_space_trajectory, \
        plan.statistics
    return {
        'joint_pattern': plan.joint_pattern,
        'joint_names': list(plan.joint_names),
        'torque_limits': list(plan.torque_limits),
        'seed': plan.seed,
        'time': [t(p.time_from_start) for p in jt.points],
        'positions': [list(p.positions) for p in jt.points],
        'velocities': [list(p.velocities) for p in jt.points],
        'accelerations': [list(p.accelerations) for p in jt.points],
        'effort': [list(p.effort) for p in jt.points],
        'task_space': ts.task_space,
        'task_coordinates': list(ts.coordinate_names),
        'y': [list(p.y) for p in ts.points],
        'y_dot': [list(p.y_dot) for p in ts.points],
        'y_ddot': [list(p.y_ddot) for p in ts.points],
        # the plan's own feedback: gains (k, p, 2n) row-major, one per
        # period (empty: none)
        'feedback_period': plan.feedback_period,
        'feedback_gains': list(plan.feedback_gains),
        'statistics': {
            'nodes_simulated': st.nodes_simulated,
            'depth_reached': st.depth_reached,
            'planning_time': st.planning_time,
            'final_goal_error': st.final_goal_error,
            'goal_level_reached': st.goal_level_reached,
            'max_joint_winding': list(st.max_joint_winding),
        },
    }


def summary(resp) -> str:
    st = resp.plan.statistics
    v = resp.plan.verification
    lines = [
        f'success: {resp.success} '
        f'({ERROR_NAMES.get(resp.error_code, resp.error_code)})',
        f'message: {resp.message}',
        f'goal level reached: {resp.goal_level_reached}',
    ]
    if resp.plan.joint_trajectory.points:
        lines += [
            f'plan: {len(resp.plan.joint_trajectory.points)} points, '
            f'depth {st.depth_reached} x {st.step_duration:.3f} s',
            f'nodes simulated: {st.nodes_simulated}, planning time '
            f'{st.planning_time:.2f} s',
            f'final |theta_com - pi|: {st.final_goal_error:.4f} rad, r_com '
            f'{st.final_r_com_ratio:.2f} of straight',
            'max |q_i| along the plan (rad): '
            + ' '.join(f'{x:.2f}' for x in st.max_joint_winding),
            (f"feedback: {len(resp.plan.feedback_gains)} gain values, one "
             f"gain per {resp.plan.feedback_period * 1e3:g} ms (the plan's "
             f"time-varying LQR)" if len(resp.plan.feedback_gains)
             else 'feedback: none (PD on y)'),
            f'verified: segments {v.segments_ok} (max error '
            f'{v.segment_max_error:.1e}), closed loop {v.closed_loop_ok} '
            f'(level {v.closed_loop_goal_level})',
        ]
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--service', default='/plan_swing_up')
    ap.add_argument('--start-position', default='',
                    help='rad, relative joint angles, e.g. "0.1 0 0 0 0" '
                         '(empty: hanging at rest)')
    ap.add_argument('--start-velocity', default='', help='rad/s (empty: 0)')
    ap.add_argument('--max-planning-time', type=float, default=0.0,
                    help='s (0: node default)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--goal-level', type=int, default=0, help='1, 2, 3 '
                    '(0: node default)')
    for name, typ in (('depth-limit', int), ('actions-per-dim', int),
                      ('nodes-per-depth', int), ('step-duration', float),
                      ('pruning-alpha', float), ('torque-margin', float)):
        ap.add_argument(f'--{name}', type=typ, default=typ(0),
                        help='override (0: node parameter)')
    ap.add_argument('--save', default='', help='write the plan as JSON here')
    ap.add_argument('--timeout', type=float, default=300.0,
                    help='s to wait for the service and its answer')
    args, ros_args = ap.parse_known_args(argv)
    try:
        req = build_request(args)
    except ValueError as exc:
        ap.error(str(exc))
    rclpy.init(args=ros_args)
    node = Node('plan_client')
    try:
        client = node.create_client(PlanSwingUp, args.service)
        if not client.wait_for_service(timeout_sec=min(args.timeout, 30.0)):
            print(f'plan_client: {args.service} is not available',
                  file=sys.stderr)
            return 3
        future = client.call_async(req)
        rclpy.spin_until_future_complete(node, future,
                                         timeout_sec=args.timeout)
        if not future.done():
            print(f'plan_client: no answer within {args.timeout} s',
                  file=sys.stderr)
            return 4
        resp = future.result()
        print(summary(resp), flush=True)
        if args.save and resp.plan.joint_trajectory.points:
            with open(args.save, 'w', encoding='utf-8') as f:
                json.dump(plan_to_dict(resp.plan), f)
            print(f'plan saved to {args.save}')
        return 0 if resp.success else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
