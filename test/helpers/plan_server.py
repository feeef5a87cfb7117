"""Test helper process: a trivial /plan_swing_up server (no planning at all).

    python plan_server.py [--service /plan_swing_up]

Answers a valid request with msg_samples.make_response(request); a request
whose start_position holds NaN or inf gets success=false,
ERROR_INVALID_REQUEST and a message naming the field. Prints 'READY' once
serving and 'SERVED <seed> <error_code>' per request. It tests the
interfaces over DDS apart from the planner (test_planner_node.py tests
the real one).
"""

import argparse
import math

import _common  # noqa: F401  (sys.path)
import rclpy
from msg_samples import make_response
from rclpy.node import Node

from tspfl_msgs.srv import PlanSwingUp
from tspfl_ros.spinning import run_node


class TrivialPlanServer(Node):

    def __init__(self, service: str):
        super().__init__('tspfl_test_plan_server')
        self._service = self.create_service(PlanSwingUp, service, self._on_request)
        print('READY', flush=True)

    def _on_request(self, request: PlanSwingUp.Request, response: PlanSwingUp.Response):
        if not all(math.isfinite(x) for x in request.start_position):
            response.success = False
            response.error_code = PlanSwingUp.Response.ERROR_INVALID_REQUEST
            response.message = 'start_position: every value must be finite'
        else:
            response = make_response(request)
        print(f'SERVED {request.seed} {response.error_code}', flush=True)
        return response


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--service', default='/plan_swing_up')
    args = parser.parse_args()
    run_node('plan_server', lambda: TrivialPlanServer(args.service),
             rclpy.spin)


if __name__ == '__main__':
    main()
