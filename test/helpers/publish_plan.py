"""Test helper process: computes a short swing-up plan with the planner's own
code and publishes it on /plan (transient-local, like the planner node).

    python publish_plan.py --pattern PAAAA --depth 8 --seed 1 [--torque-limit 2.0]

The search is cut at --depth steps, so the plan does not reach the goal: it
is a real plan message (planner search, densify, plan_to_msg) to give the
controller something to track without waiting minutes for a full plan.
Prints 'PUBLISHED <points> <duration>' and keeps the publisher alive until
SIGINT.
"""

import argparse

import _common  # noqa: F401  (sys.path)
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from tspfl_core.model import Robot
from tspfl_msgs.msg import SwingUpPlan
from tspfl_planner.planner_node import NODE_DEFAULTS
from tspfl_planner.planning import VerifyOptions, plan_swing_up
from tspfl_ros.messages import plan_to_msg
from tspfl_ros.spinning import run_node


def make_plan_msg(pattern, torque_limit, depth, seed, stamp=None):
    robot = Robot.from_pattern(pattern, torque_limit=torque_limit)
    opts = NODE_DEFAULTS.with_overrides(depth_limit=depth, max_time=60.0)
    if robot.actuated.size < 2:
        opts = opts.with_overrides(task='theta_com', action_half_width=(1.5,))
    out = plan_swing_up(robot, np.zeros(robot.n), np.zeros(robot.n), opts,
                        seed=seed, verify=VerifyOptions(closed_loop=False))
    header = Header(frame_id='pivot')
    if stamp is not None:
        header.stamp = stamp
    return plan_to_msg(robot, out, seed=seed, header=header,
                       verify_step=1e-3, segment_tolerance=5e-3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--pattern', default='PAAAA')
    ap.add_argument('--torque-limit', type=float, default=2.0)
    ap.add_argument('--depth', type=int, default=8)
    ap.add_argument('--seed', type=int, default=1)
    args = ap.parse_args()
    msg = make_plan_msg(args.pattern, args.torque_limit, args.depth, args.seed)

    def publishing_node():
        node = Node('tspfl_test_plan_publisher')
        pub = node.create_publisher(
            SwingUpPlan, 'plan',
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE))
        pub.publish(msg)
        pts = msg.joint_trajectory.points
        t = pts[-1].time_from_start
        print(f'PUBLISHED {len(pts)} {t.sec + 1e-9 * t.nanosec:.3f}',
              flush=True)
        return node
    run_node('publish_plan', publishing_node, rclpy.spin)


if __name__ == '__main__':
    main()
