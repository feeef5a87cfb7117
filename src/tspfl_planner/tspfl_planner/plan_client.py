"""plan_client: plan a swing-up over /plan_swing_up from the command line
(what ``ros2 action send_goal --feedback /plan_swing_up
tspfl_msgs/action/PlanSwingUp ...`` does on a full ROS install): shows the
planner's progress while it works, prints the outcome and statistics,
optionally saves the plan. Ctrl-C cancels the goal.

    plan_client --seed 3 --max-planning-time 30 --goal-level 1 --save plan.json

Progress is one updating line on a terminal, plain lines in a pipe or a
file (``--quiet``: none). ``--service NAME`` calls the service of that name
instead (no progress, no cancel). Exit code: 0 for a verified plan, 1 for
any other answer, 3 when the planner is not available, 4 without an answer
within --timeout, 5 when the planner left the graph while planning (it
stopped or died), 130 when cancelled with Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from tspfl_msgs.srv import PlanSwingUp

from tspfl_planner.plan_action import (ERROR_NAMES, PlanGoal, ServerGone,
                                       goal_from_request, spin_until)
from tspfl_planner.progress_display import ProgressDisplay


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
        # the plan's own feedback: gains (k, p, 2n) on the task acceleration
        # or (k, l, 2n) on the joint torques (feedback_kind), row-major, one
        # per period (empty: none); the hold of a balanced plan
        'feedback_kind': plan.feedback_kind,
        'hold_position': list(plan.hold_position),
        'hold_gain': list(plan.hold_gain),
        'hold_period': plan.hold_period,
        'feedback_period': plan.feedback_period,
        'feedback_gains': list(plan.feedback_gains),
        'statistics': {
            'nodes_simulated': st.nodes_simulated,
            'depth_reached': st.depth_reached,
            'planning_time': st.planning_time,
            'final_goal_error': st.final_goal_error,
            'goal_level_reached': st.goal_level_reached,
            'max_joint_winding': list(st.max_joint_winding),
            'com_angle_range': st.com_angle_range,
            'refine_iterations': st.refine_iterations,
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
            f'COM angle range along the plan: {st.com_angle_range:.2f} rad '
            + ('(circled the pivot)' if st.com_angle_range >= 2 * math.pi
               else '(did not circle the pivot)'),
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
    ap.add_argument('--action', default='/plan_swing_up',
                    help='name of the planning action')
    ap.add_argument('--service', default='',
                    help='call the planning service of this name instead of '
                         'the action (no progress, no cancel)')
    ap.add_argument('--quiet', action='store_true',
                    help='no progress while planning')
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
                    help='s to wait for the planner and its answer')
    args, ros_args = ap.parse_known_args(argv)
    try:
        req = build_request(args)
    except ValueError as exc:
        ap.error(str(exc))
    # Ctrl-C (and SIGTERM) raise KeyboardInterrupt here, with the context
    # still up: the goal can then be cancelled
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    node = Node('plan_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin_once():
        executor.spin_once(timeout_sec=0.05)
    try:
        if args.service:
            resp = _call_service(node, spin_once, req, args)
        else:
            resp = _run_goal(node, spin_once, req, args)
        if isinstance(resp, int):
            return resp
        print(summary(resp), flush=True)
        if args.save and resp.plan.joint_trajectory.points:
            with open(args.save, 'w', encoding='utf-8') as f:
                json.dump(plan_to_dict(resp.plan), f)
            print(f'plan saved to {args.save}')
        return 0 if resp.success else 1
    except KeyboardInterrupt:
        print('plan_client: interrupted', file=sys.stderr, flush=True)
        return 130
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


def _wait_ready(spin_once, ready, name, timeout) -> bool:
    if spin_until(spin_once, ready, min(timeout, 30.0)):
        return True
    print(f'plan_client: {name} is not available', file=sys.stderr)
    return False


def _call_service(node, spin_once, req, args):
    client = node.create_client(PlanSwingUp, args.service)
    if not _wait_ready(spin_once, client.service_is_ready, args.service,
                       args.timeout):
        return 3
    future = client.call_async(req)
    if not spin_until(spin_once, future.done, args.timeout):
        print(f'plan_client: no answer within {args.timeout} s',
              file=sys.stderr)
        return 4
    return future.result()


def _run_goal(node, spin_once, req, args):
    """The action's result (or an exit code), progress shown meanwhile;
    Ctrl-C cancels the goal and answers its (cancelled) result."""
    goal = PlanGoal(node, args.action)
    if not _wait_ready(spin_once, goal.server_is_ready, args.action,
                       args.timeout):
        return 3
    display = ProgressDisplay(sys.stdout, prefix='progress: ')
    show = None if args.quiet else display.update
    try:
        outcome = goal.run(goal_from_request(req), spin_once,
                           timeout=args.timeout, on_progress=show)
    except KeyboardInterrupt:
        display.finish()
        print('plan_client: Ctrl-C: cancelling the goal ...', flush=True)
        outcome = goal.cancel(spin_once)
        if outcome is None:
            print('plan_client: the planner did not confirm the cancel',
                  file=sys.stderr)
            return 130
        print(f'plan_client: goal {outcome.status_name}', flush=True)
        print(summary(outcome.result), flush=True)
        return 130
    except TimeoutError as exc:
        display.finish()
        goal.cancel(spin_once, timeout=5.0)
        print(f'plan_client: {exc}', file=sys.stderr)
        return 4
    except ServerGone as exc:
        display.finish()
        print(f'plan_client: {exc}', file=sys.stderr)
        return 5
    display.finish()
    if outcome.accepted:
        print(f'goal {outcome.status_name} ({goal.feedback_count} feedback '
              f'messages)', flush=True)
    return outcome.result


if __name__ == '__main__':
    sys.exit(main())
