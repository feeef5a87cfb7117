"""Test helper process: publishes fully populated tspfl_msgs/SwingUpPlan messages.

    python talker.py --topic /t --period 0.1 [--count N] [--durability transient_local]

Message k carries seed k (msg_samples.make_plan(k)); prints 'PUBLISHED k'.
With --count it stops publishing after N messages but keeps running (so a
transient-local late joiner still gets the last one) until SIGINT.
"""

import argparse

import _common  # noqa: F401  (sys.path)
import rclpy
from msg_samples import make_plan
from rclpy.node import Node

from tspfl_msgs.msg import SwingUpPlan
from tspfl_ros.spinning import run_node


class Talker(Node):

    def __init__(self, topic: str, period: float, count: int, durability: str):
        super().__init__('tspfl_test_talker')
        self._publisher = self.create_publisher(SwingUpPlan, topic, _common.qos(durability))
        self._count = count
        self._sent = 0
        self._timer = self.create_timer(period, self._on_timer)

    def _on_timer(self):
        if self._count and self._sent >= self._count:
            self._timer.cancel()
            return
        self._publisher.publish(make_plan(self._sent))
        print(f'PUBLISHED {self._sent}', flush=True)
        self._sent += 1


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--topic', default='/tspfl_test/plan')
    parser.add_argument('--period', type=float, default=0.1)
    parser.add_argument('--count', type=int, default=0, help='0 = publish until stopped')
    parser.add_argument('--durability', choices=['volatile', 'transient_local'], default='volatile')
    args = parser.parse_args()
    run_node('talker', lambda: Talker(args.topic, args.period, args.count,
                                      args.durability), rclpy.spin)


if __name__ == '__main__':
    main()
