"""Test helper process: waits for one tspfl_msgs/SwingUpPlan on /plan
(transient-local, so a plan published before it started still arrives) and
prints 'PLAN <pattern> <points> <seed> <goal level>'. Exits 0 on a plan,
2 on timeout.

    python plan_listener.py --timeout 30
"""

import argparse
import sys
import time

import _common  # noqa: F401  (sys.path)
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from tspfl_msgs.msg import SwingUpPlan


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--timeout', type=float, default=30.0)
    args = ap.parse_args()
    rclpy.init()
    node = Node('tspfl_test_plan_listener')
    got = []
    qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(SwingUpPlan, '/plan', got.append, qos)
    deadline = time.monotonic() + args.timeout
    try:
        while not got and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        if not got:
            print('TIMEOUT', flush=True)
            return 2
        plan = got[0]
        print(f'PLAN {plan.joint_pattern} {len(plan.joint_trajectory.points)} '
              f'{plan.seed} {plan.statistics.goal_level_reached}', flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
