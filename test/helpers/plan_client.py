"""Test helper process: calls /plan_swing_up and checks the answers.

    python plan_client.py [--service /plan_swing_up] [--timeout 20]

Sends a fully populated request (msg_samples.make_request(seed=5)) and
compares the whole response with make_response(request); then sends one with
NaN in start_position and checks the refusal. Prints one line per check,
'VALID MATCH' and 'INVALID REFUSED <message>'; exits 0 when both hold, 1 when
an answer is wrong, 2 on a timeout.
"""

import argparse
import sys
import time

import _common  # noqa: F401  (sys.path)
import rclpy
from msg_samples import make_request, make_response
from rclpy.node import Node

from tspfl_msgs.srv import PlanSwingUp


def call(node: Node, client, request, timeout: float):
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    return future.result() if future.done() else None


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--service', default='/plan_swing_up')
    parser.add_argument('--timeout', type=float, default=20.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('tspfl_test_plan_client')
    client = node.create_client(PlanSwingUp, args.service)
    rc = 0
    try:
        start = time.monotonic()
        if not client.wait_for_service(timeout_sec=args.timeout):
            print(f'TIMEOUT waiting for {args.service}', flush=True)
            sys.exit(2)
        print(f'SERVICE FOUND after {time.monotonic() - start:.2f} s', flush=True)

        request = make_request(seed=5)
        response = call(node, client, request, args.timeout)
        if response is None:
            print('TIMEOUT waiting for the answer to the valid request', flush=True)
            sys.exit(2)
        if response == make_response(request):
            print('VALID MATCH', flush=True)
        else:
            print(f'VALID MISMATCH {response}', flush=True)
            rc = 1

        bad = make_request(seed=6)
        bad.start_position[2] = float('nan')
        response = call(node, client, bad, args.timeout)
        if response is None:
            print('TIMEOUT waiting for the answer to the invalid request', flush=True)
            sys.exit(2)
        if (not response.success
                and response.error_code == PlanSwingUp.Response.ERROR_INVALID_REQUEST
                and 'start_position' in response.message):
            print(f'INVALID REFUSED {response.message}', flush=True)
        else:
            print(f'INVALID WRONG ANSWER {response}', flush=True)
            rc = 1
    finally:
        node.destroy_client(client)
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(rc)


if __name__ == '__main__':
    main()
