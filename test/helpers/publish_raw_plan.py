"""Test helper process: publishes a serialized SwingUpPlan read from a file
on /plan (transient-local, like the planner node), so that the test's own
process is not the one a publish of many megabytes holds up.

    python publish_raw_plan.py PLAN.cdr

Prints 'PUBLISHED <bytes>' and keeps the publisher alive until SIGINT.
"""

import sys
from pathlib import Path

import _common  # noqa: F401  (sys.path)
import rclpy
from rclpy.node import Node

from tspfl_msgs.msg import SwingUpPlan
from tspfl_ros.qos import LATCHED
from tspfl_ros.spinning import run_node


def main():
    raw = Path(sys.argv[1]).read_bytes()

    def publishing_node():
        node = Node('tspfl_test_raw_plan_publisher')
        node.create_publisher(SwingUpPlan, 'plan', LATCHED).publish(raw)
        print(f'PUBLISHED {len(raw)}', flush=True)
        return node
    run_node('publish_raw_plan', publishing_node, rclpy.spin)


if __name__ == '__main__':
    main()
