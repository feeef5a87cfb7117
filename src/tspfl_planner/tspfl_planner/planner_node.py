"""The planner node: serves /plan_swing_up, as a service and as an action
(tspfl_msgs/action/PlanSwingUp: the same request, with progress feedback
and cancel), and publishes verified plans on /plan (transient-local).

Both run the same code (``_answer``). Planning takes seconds, so they run in
a reentrant callback group on a multi-threaded executor: parameter
services, cancel requests and other callbacks keep being answered, and a
second request while one runs is refused at once (the service answers
ERROR_BUSY, the action rejects the goal; it would otherwise wait without a
word). The batch kernels release the GIL.

The node keeps the parameters (``planner_parameters``, applied from the
next request on when set at run time), the service and action wiring and
the conversion to messages; a request's fields are checked by
``requests.options_for`` and planned by ``planning.plan_swing_up``, or
answered from the plan library (``library``) when the same request was
planned before.

The action sends feedback every ``FEEDBACK_PERIOD`` s (``progress.
ProgressRelay``); a cancelled goal stops the search within a piece of a
depth, answers CANCELED (ERROR_CANCELED) and frees the node for the next
request.
"""

from __future__ import annotations

import time

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Header
from tspfl_msgs.action import PlanSwingUp as PlanSwingUpAction
from tspfl_msgs.msg import SwingUpPlan
from tspfl_msgs.srv import PlanSwingUp

from tspfl_core import kernels
from tspfl_core.model import Robot
from tspfl_planner.busy import BusySlot
from tspfl_planner.library import PlanLibrary, library_dir, plan_key
from tspfl_planner.planner_parameters import (  # noqa: F401 (NODE_DEFAULTS:
    NODE_DEFAULTS, PLANNER_PARAMETERS, NodeOptions, node_options)  # helpers)
from tspfl_planner.planning import (ERROR_BUSY, ERROR_INTERNAL,
                                    ERROR_INVALID_REQUEST, plan_swing_up,
                                    warm_up)
from tspfl_planner.progress import ProgressRelay, cancel_message
from tspfl_planner.progress_msgs import progress_to_feedback
from tspfl_planner.requests import describe, options_for
from tspfl_ros.messages import plan_to_msg
from tspfl_ros.parameters import declare, watch
from tspfl_ros.qos import latched
from tspfl_ros.robot_params import declare_robot
from tspfl_ros.spinning import run_node

#: s between two feedback messages of the action (4 Hz)
FEEDBACK_PERIOD = 0.25


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        t0 = time.monotonic()
        self.robot = Robot(declare_robot(self))
        self.chain = kernels.chain_params(self.robot)
        self._busy = BusySlot()
        self._stopping = False
        # a bad config fails at start-up, naming the parameter
        self._values = declare(self, PLANNER_PARAMETERS)
        self.options: NodeOptions = node_options(self._values)
        watch(self, PLANNER_PARAMETERS, self._apply)
        self.library = PlanLibrary(library_dir(),
                                   self.options.library_capacity)
        # the last plan served: the 'plan' warm start of a re-plan from
        # near it (refine.guesses)
        self.reference = None
        self.publisher = self.create_publisher(SwingUpPlan, 'plan',
                                               latched())
        # compile before serving: a request is answered as fast as the next
        t_warm = time.monotonic()
        warm_up(self.robot, self.options.search, self.options.balance,
                self.chain, log=self.get_logger().info)
        t_warm = time.monotonic() - t_warm
        group = ReentrantCallbackGroup()
        self.service = self.create_service(
            PlanSwingUp, 'plan_swing_up', self.on_request,
            callback_group=group)
        # (the action's topics and services are plan_swing_up/_action/*:
        # no clash with the service's name)
        self.action = ActionServer(
            self, PlanSwingUpAction, 'plan_swing_up', self.on_goal_execute,
            goal_callback=self.on_goal, cancel_callback=self.on_cancel,
            callback_group=group)
        self.get_logger().info(
            f'planning swing-ups for {self.robot.pattern} on /plan_swing_up '
            f'(service and action; node ready in '
            f'{time.monotonic() - t0:.2f} s, kernels {t_warm:.2f} s)')

    def _apply(self, name, value):
        """A parameter set at run time: taken (from the next request on) if
        the options stay valid with it, else refused saying why."""
        values = {**self._values, name: value}
        try:
            options = node_options(values)
        except ValueError as exc:
            return str(exc).split(': ', 1)[-1] if str(exc).startswith(
                name + ':') else str(exc)
        self._values, self.options = values, options
        return None

    # -- the service ---------------------------------------------------------
    def on_request(self, req, resp):
        if not self._busy.claim(req):
            return self._refuse(resp)
        try:
            return self._answer(req, resp, lambda: self._stopping)
        finally:
            self._busy.release(req)

    @staticmethod
    def _refuse(out):
        out.success = False
        out.error_code = ERROR_BUSY
        out.message = ('busy: another swing-up is being planned; try again '
                       'when it is answered')
        return out

    # -- the action ----------------------------------------------------------
    def on_goal(self, goal):
        """Accept a goal only when no other request is being planned (the
        node stays busy from here to the end of the goal's execution)."""
        if not self._busy.claim(goal, pending=True):
            self.get_logger().warning(
                'refused a goal: busy, another swing-up is being planned')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def on_cancel(self, goal_handle):
        return CancelResponse.ACCEPT

    def on_goal_execute(self, goal_handle):
        goal = goal_handle.request
        result = PlanSwingUpAction.Result()
        if not self._busy.start(goal):
            # (accepted, but its claim lapsed before it started: rare)
            goal_handle.abort()
            return self._refuse(result)
        try:
            def cancelled():
                return self._stopping or goal_handle.is_cancel_requested

            relay = ProgressRelay(
                lambda p: goal_handle.publish_feedback(
                    progress_to_feedback(p)), period=FEEDBACK_PERIOD)
            with relay.running():
                self._answer(goal_handle.request, result, cancelled, relay)
            if goal_handle.is_cancel_requested and not result.success:
                result.error_code = PlanSwingUpAction.Result.ERROR_CANCELED
                result.message = cancel_message(
                    relay.clock() - relay.start, relay.latest,
                    result.message)
                self.get_logger().info(result.message)
                goal_handle.canceled()
            elif result.success:
                # (a cancel that came after the plan was ready: the plan
                # is answered all the same)
                goal_handle.succeed()
            else:
                goal_handle.abort()
            return result
        finally:
            self._busy.release(goal)

    # -- both ------------------------------------------------------------------
    def _answer(self, req, out, should_stop, progress=None):
        """Plan for a service request or an action goal (the same fields)
        and fill ``out``, a service response or an action result (the same
        fields); returns ``out``."""
        try:
            return self._plan(req, out, should_stop, progress)
        except Exception as exc:  # keep serving whatever happened
            self.get_logger().error(f'planning failed: {exc!r}')
            out.success = False
            out.error_code = ERROR_INTERNAL
            out.message = f'internal error: {exc!r}'
            return out

    def _plan(self, req, resp, should_stop, progress):
        node = self.options    # (a run-time change applies to the next one)
        try:
            request = options_for(req, self.robot, node)
        except ValueError as exc:
            resp.success = False
            resp.error_code = ERROR_INVALID_REQUEST
            resp.message = f'invalid request: {exc}'
            self.get_logger().warning(resp.message)
            return resp
        self.get_logger().info(describe(request))
        key = plan_key(self.robot, request.q0, request.dq0, request.search,
                       request.seed, node.verify, node.balance,
                       node.attempts) if node.library else None
        self.library.capacity = node.library_capacity
        outcome = self.library.answer(key) if key else None
        if outcome is None:
            outcome = plan_swing_up(self.robot, request.q0, request.dq0,
                                    request.search, seed=request.seed,
                                    verify=node.verify, params=self.chain,
                                    should_stop=should_stop,
                                    attempts=node.attempts,
                                    balance=node.balance,
                                    log=self.get_logger().info,
                                    progress=progress,
                                    reference=self.reference)
            if key:
                self.library.put(key, outcome)
        if outcome.success and outcome.plan is not None:
            self.reference = outcome.plan.trajectory
        resp.success = outcome.success
        resp.error_code = outcome.code
        resp.message = outcome.message
        resp.goal_level_reached = int(outcome.level)
        header = Header(stamp=self.get_clock().now().to_msg(),
                        frame_id='pivot')
        if outcome.plan is not None:
            resp.plan = plan_to_msg(
                self.robot, outcome, seed=outcome.seed, header=header,
                verify_step=node.verify.fine_step,
                segment_tolerance=node.verify.segment_tolerance)
        # two call sites: rclpy refuses a call site whose severity changes
        # between calls ("Logger severity cannot be changed between calls")
        said = f'in {outcome.planning_time:.2f} s: {outcome.message}'
        if outcome.success:
            self.get_logger().info(f'plan ready {said}')
        else:
            self.get_logger().warning(f'no plan {said}')
        if outcome.success:
            self.publisher.publish(resp.plan)
        return resp

    def destroy_node(self) -> None:
        self._stopping = True   # a search in progress stops at its next piece
        super().destroy_node()


def _spin(node):
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    executor.spin()


def main(args=None):
    run_node('planner', PlannerNode, _spin, args=args)


if __name__ == '__main__':
    main()
