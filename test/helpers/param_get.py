"""Test helper process: asks a node for one parameter through its parameter
service and prints 'VALUE <value>' (exit 0), or 'NO ANSWER' (exit 2).

    python param_get.py --node planner --name robot.pattern --timeout 10
"""

import argparse
import sys

import _common  # noqa: F401  (sys.path)
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--node', required=True)
    ap.add_argument('--name', required=True)
    ap.add_argument('--timeout', type=float, default=10.0)
    args = ap.parse_args()
    rclpy.init()
    node = Node('tspfl_test_param_get')
    try:
        client = node.create_client(GetParameters,
                                    f'/{args.node}/get_parameters')
        if not client.wait_for_service(timeout_sec=args.timeout):
            print('NO ANSWER', flush=True)
            return 2
        future = client.call_async(GetParameters.Request(names=[args.name]))
        rclpy.spin_until_future_complete(node, future,
                                         timeout_sec=args.timeout)
        if not future.done():
            print('NO ANSWER', flush=True)
            return 2
        value = future.result().values[0]
        print(f'VALUE {value.string_value or value.integer_value}',
              flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
