"""Test helper process: sets one parameter of a node through its parameter
service and prints 'SET OK' or 'REFUSED <reason>' (exit 0), or 'NO ANSWER'
(exit 2).

    python param_set.py --node planner --name search.depth_limit \
        --integer 3 --timeout 10
    python param_set.py --node planner --name search.substep --double 0.5
"""

import argparse
import sys

import _common  # noqa: F401  (sys.path)
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--node', required=True)
    ap.add_argument('--name', required=True)
    kind = ap.add_mutually_exclusive_group(required=True)
    kind.add_argument('--integer', type=int)
    kind.add_argument('--double', type=float)
    ap.add_argument('--timeout', type=float, default=10.0)
    args = ap.parse_args()
    if args.integer is not None:
        value = ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                               integer_value=args.integer)
    else:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                               double_value=args.double)
    rclpy.init()
    node = Node('tspfl_test_param_set')
    try:
        client = node.create_client(SetParameters,
                                    f'/{args.node}/set_parameters')
        if not client.wait_for_service(timeout_sec=args.timeout):
            print('NO ANSWER', flush=True)
            return 2
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name=args.name, value=value)]))
        rclpy.spin_until_future_complete(node, future,
                                         timeout_sec=args.timeout)
        if not future.done():
            print('NO ANSWER', flush=True)
            return 2
        result = future.result().results[0]
        print('SET OK' if result.successful else
              f'REFUSED {result.reason}', flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
