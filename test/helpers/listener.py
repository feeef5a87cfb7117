"""Test helper process: receives tspfl_msgs/SwingUpPlan and checks every field.

    python listener.py --topic /t --messages 3 --timeout 20 [--durability transient_local]

For each message it rebuilds the expected message from its seed
(msg_samples.make_plan) and prints 'RECEIVED <seed> MATCH' or
'RECEIVED <seed> MISMATCH'. Exits 0 after --messages distinct matching
messages, 1 on a mismatch, 2 when the timeout passes first.
"""

import argparse
import sys
import time

import _common  # noqa: F401  (sys.path)
import rclpy
from msg_samples import make_plan
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from tspfl_msgs.msg import SwingUpPlan


class Listener(Node):

    def __init__(self, topic: str, durability: str):
        super().__init__('tspfl_test_listener')
        self.seeds = set()
        self.mismatch = False
        self._subscription = self.create_subscription(
            SwingUpPlan, topic, self._on_plan, _common.qos(durability))
        print('READY', flush=True)

    def _on_plan(self, msg: SwingUpPlan):
        ok = msg == make_plan(msg.seed)
        print(f'RECEIVED {msg.seed} {"MATCH" if ok else "MISMATCH"}', flush=True)
        if ok:
            self.seeds.add(msg.seed)
        else:
            self.mismatch = True


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--topic', default='/tspfl_test/plan')
    parser.add_argument('--messages', type=int, default=3)
    parser.add_argument('--timeout', type=float, default=20.0)
    parser.add_argument('--durability', choices=['volatile', 'transient_local'], default='volatile')
    args = parser.parse_args()
    rclpy.init()
    node = Listener(args.topic, args.durability)
    rc = 2
    try:
        deadline = time.monotonic() + args.timeout
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            if node.mismatch:
                rc = 1
                break
            if len(node.seeds) >= args.messages:
                rc = 0
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if rc == 2:
        print(f'TIMEOUT after {args.timeout} s with {len(node.seeds)} message(s)', flush=True)
    sys.exit(rc)


if __name__ == '__main__':
    main()
