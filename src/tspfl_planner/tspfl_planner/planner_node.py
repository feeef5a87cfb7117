"""The planner node: serves /plan_swing_up, as a service and as an action
(tspfl_msgs/action/PlanSwingUp: the same request, with progress feedback
and cancel), and publishes verified plans on /plan (transient-local).

Both run the same code (``_answer``). Planning takes seconds, so they run in
a reentrant callback group on a multi-threaded executor: parameter
services, cancel requests and other callbacks keep being answered, and a
second request while one runs is refused at once (the service answers
ERROR_BUSY, the action rejects the goal; it would otherwise wait without a
word). The batch kernels release the GIL.

The action sends feedback every ``FEEDBACK_PERIOD`` s (``progress.
ProgressRelay``); a cancelled goal stops the search within a batch of
children, answers CANCELED (ERROR_CANCELED) and frees the node for the next
request.
"""

from __future__ import annotations

import math
import time
from dataclasses import fields

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from tspfl_msgs.action import PlanSwingUp as PlanSwingUpAction
from tspfl_msgs.msg import SwingUpPlan
from tspfl_msgs.srv import PlanSwingUp

from tspfl_core.tracking import TrackingGains
from tspfl_core import kernels
from tspfl_planner.balanced import BalanceOptions
from tspfl_planner.busy import BusySlot
from tspfl_ros.messages import plan_to_msg
from tspfl_planner.feedback import FeedbackOptions
from tspfl_core.goals import LEVEL_BALANCED, GoalSpec
from tspfl_planner.planning import (ERROR_BUSY, ERROR_INTERNAL,
                                    ERROR_INVALID_REQUEST, VerifyOptions,
                                    plan_swing_up, validate_start)
from tspfl_planner.progress import ProgressRelay, cancel_message
from tspfl_planner.progress_msgs import progress_to_feedback
from tspfl_planner.refine import RefineOptions
from tspfl_planner.search import SearchOptions
from tspfl_planner.shooting import IntervalFunctions, ShootingOptions
from tspfl_core.model import Robot
from tspfl_ros.robot_params import declare_robot
from tspfl_ros.spinning import run_node

#: s between two feedback messages of the action (4 Hz)
FEEDBACK_PERIOD = 0.25

#: Defaults of this node (the tuned settings); config/<robot>.yaml overrides.
NODE_DEFAULTS = SearchOptions(max_time=60.0)

SEARCH_DESCRIPTIONS = {
    'task': "task space: 'com_polar' (theta_com, r_com), 'theta_com' or "
            "'theta_end'",
    'actions_per_dim': 'N, task accelerations per task coordinate',
    'depth_limit': 'D, largest search depth (steps of step_duration)',
    'branching': 'K: leaves kept per depth B = K N^p when nodes_per_depth = 0',
    'nodes_per_depth': 'B, leaves kept per depth (0 = K N^p)',
    'step_duration': 's, dT: how long each action is held',
    'integrator': "'dopri5' (Dormand-Prince 5(4), error-controlled) or "
                  "'rk4' (fixed substeps)",
    'tolerance': "rad and rad/s, dopri5's largest local error per step",
    'substep': 's, longest integration step inside dT',
    'substep_angle': 'rad a joint may turn in one RK4 step (rk4 only: '
                     'shorter steps for fast joints)',
    'law': "'min_torque' (Theorem 2, least-torque null space) or 'min_norm' "
           "(Theorem 1, the paper's)",
    'action_grid': "'least_torque' (grid centred per node on its least-torque"
                   " action), 'feasible' (that grid stretched per node to the "
                   "torque-feasible extent) or 'fixed' (the paper's)",
    'action_half_width': 'rad/s^2 and m/s^2 per task coordinate: half width '
                         'of the action grid',
    'damping': 'lambda of the damped pseudo-inverse near rank loss',
    'torque_margin': 'fraction of each torque limit held back for feedback, '
                     'in [0, 1)',
    'pruning_alpha': 'alpha of Algorithm 2, in (0, 1]',
    'energy_weight': 'metric weight of |E - E_goal| / E_goal',
    'energy': "E in the metric: 'total' (the paper's), 'com' (the energy "
              "of the COM's motion alone: whirling links do not count) or "
              "'both' (their mean)",
    'posture_weight': 'metric weight of the base-weighted |q_i| / pi, i >= 2',
    'whirl_limit': 'forbid |q_i| > pi (i >= 2) along every step',
    'max_joint_speed': 'rad/s, forbid faster joints along every step (0 = no '
                       'limit)',
    'max_time': 's, default wall-clock budget of one search',
    'evaluation': "'all' (the paper's: every child simulated and goal-tested)"
                  " or 'lazy' (only the children Algorithm 2 could keep)",
    'goal_headroom': 'the search aims at theta_tolerance * (1 - this) (and a '
                     'slightly larger r_com), in [0, 1)',
    'internal_weight': "metric weight of (E - E_com) / E_goal, the energy "
                       "of the links' motion about the COM (0 = none)",
    'goal_weight': 'metric weight of the COM angle and r_com shortfall near '
                   'the goal energy (0 = the paper\'s metric)',
}
GOAL_DESCRIPTIONS = {
    'level': 'goal level planned for by default: 1, 2, 3 or 4 (balanced: '
             'the search, then trajectory optimization to the upright at '
             'rest)',
    'theta_tolerance': 'rad, |theta_com - pi| accepted as upright',
    'radius_fraction': 'of the straight chain r_com, least accepted r_com',
    'straight_tolerance': 'rad, |q_i| (i >= 2) accepted as straight (level 3)',
    'speed_tolerance': 'rad/s, |q_i\'| accepted as slow (level 3)',
}
VERIFY_DESCRIPTIONS = {
    'fine_step': 's, Pinocchio RK4 step of both plan checks',
    'segment_tolerance': 'rad and rad/s, allowed knot mismatch of a segment',
    'closed_loop': 'run the closed-loop check before answering',
    'control_period': 's, tracking-law period in the closed-loop check',
    'hold': 's, time after the plan kept in the closed-loop check',
}
FEEDBACK_DESCRIPTIONS = {
    'enabled': "design each plan's own feedback, a time-varying LQR on the "
               'whole state (used by the closed-loop check and the '
               'controller instead of PD on y along the plan)',
    'q_weight': '1/rad^2, LQR cost of joint-angle error',
    'dq_weight': 's^2/rad^2, LQR cost of joint-rate error',
    'torque_weight': '1/(N m)^2, LQR cost of the torque the feedback adds',
    'regularization': 'LQR cost of the task acceleration itself (keeps the '
                      'problem well posed where torque costs nothing)',
}

REFINE_DESCRIPTIONS = {     # refine.* (goal level 4 only)
    'interval': 's, each optimized torque is held this long',
    'substeps': 'RK4 steps per interval in the final solve',
    'coarse_substeps': 'RK4 steps per interval in the first solves '
                       '(cheaper; the final solve uses substeps)',
    'torque_margin': 'fraction of each torque limit the optimized motion '
                     'leaves to feedback, in [0, 1)',
    'rate_weight': 's^2/rad^2, cost weight of the absolute link rates',
    'tolerance': "IPOPT's convergence tolerance",
    'max_iterations': 'IPOPT iterations per solve',
    'threads': "threads evaluating the intervals' derivatives",
    'feasible_tolerance': 'rad and rad/s: a solve stops at the first '
                          'iterate whose knot defects are all below this '
                          '(0 = run IPOPT to its own optimality test)',
    'unwound': 'end as goal level 2 allows: relative joints within +-pi, '
               'the base within +-2 pi (the COM rises once)',
    'linear_duration': 's, horizon of the straight-line guess',
    'guesses': "warm starts tried in order: 'search' (the search's plan) "
               "and 'linear' (a straight line to the upright)",
    'max_joint_speed': 'rad/s, bound on every |q_i\'| of the optimized '
                       'motion (0 = none)',
    'stage_tolerance': 'rad and rad/s: knot defects at which the first '
                       'solves stop (they only warm-start the next)',
    'bound_margin': 'rad kept inside the unwound bounds for the tracking '
                    'error',
}
BALANCE_DESCRIPTIONS = {    # balance.* (goal level 4 only)
    'hold_time': 's of balancing after the plan in the closed-loop check',
    'hold_region': 'rad and rad/s: the controller balances while every '
                   '|q_i - q_i*| and |q_i\'| stays below this',
    'q_weight': '1/rad^2, LQR cost of joint-angle error (plan and hold)',
    'dq_weight': 's^2/rad^2, LQR cost of joint-rate error',
    'torque_weight': '1/(N m)^2, LQR cost of feedback torque',
}

GAIN_DESCRIPTIONS = {
    'kp': '1/s^2, PD on the task coordinates y (closed-loop check)',
    'kd': '1/s, PD on y',
    'kp_joint': '1/s^2, null-space PD toward the planned actuated joints',
    'kd_joint': '1/s, null-space PD toward the planned actuated joints',
    'feedforward': "add the plan's torque as feed-forward",
    'damping': 'lambda of the damped pseudo-inverse of Jbar near rank loss',
}

# request field -> SearchOptions field (0 in the request = node parameter)
REQUEST_OVERRIDES = ('depth_limit', 'actions_per_dim', 'nodes_per_depth',
                     'step_duration', 'pruning_alpha', 'torque_margin')


def _ros_value(x):
    if isinstance(x, tuple):
        return [v if isinstance(v, str) else float(v) for v in x]
    return x


class PlannerNode(Node):
    def __init__(self):
        super().__init__('planner')
        t0 = time.monotonic()
        self.robot = Robot(declare_robot(self))
        self.chain = kernels.chain_params(self.robot)
        self._busy = BusySlot()
        self._stopping = False
        self.declare_parameter(
            'seed', 0, ParameterDescriptor(
                description='seed used when a request leaves it at 0'))
        self.declare_parameter(
            'attempts', 3, ParameterDescriptor(
                description='searches with seeds seed, seed+1, ... until one '
                            'plan passes both checks, within the time budget'))
        self.publisher = self.create_publisher(
            SwingUpPlan, 'plan',
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE))
        # check the parameters now, so a bad config fails at start-up, and
        # compile before serving: a request is answered as fast as the next
        self._defaults()
        self._balance_options()
        t_warm = time.monotonic()
        self._warm_up()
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

    def _declare_group(self, prefix, obj, descriptions):
        values = {}
        for f in fields(obj):
            if f.name not in descriptions:
                continue
            name = f'{prefix}.{f.name}'
            if not self.has_parameter(name):
                self.declare_parameter(
                    name, _ros_value(getattr(obj, f.name)),
                    ParameterDescriptor(description=descriptions[f.name]))
            values[f.name] = self.get_parameter(name).value
        return values

    def _defaults(self):
        """(SearchOptions, VerifyOptions) from the node's parameters."""
        goal = GoalSpec(**self._declare_group('goal', GoalSpec(),
                                              GOAL_DESCRIPTIONS))
        search = self._declare_group('search', NODE_DEFAULTS,
                                     SEARCH_DESCRIPTIONS)
        search['action_half_width'] = tuple(search['action_half_width'])
        opts = NODE_DEFAULTS.with_overrides(goal=goal, **search).validate()
        gains = TrackingGains(**self._declare_group(
            'verify.gains', TrackingGains(), GAIN_DESCRIPTIONS))
        feedback = FeedbackOptions(**self._declare_group(
            'feedback', FeedbackOptions(), FEEDBACK_DESCRIPTIONS))
        verify = VerifyOptions(gains=gains, feedback=feedback,
                               **self._declare_group(
                                   'verify', VerifyOptions(),
                                   VERIFY_DESCRIPTIONS)).validate()
        return opts, verify

    def _balance_options(self) -> BalanceOptions:
        """BalanceOptions (goal level 4) from the node's parameters."""
        shooting = ShootingOptions(**self._declare_group(
            'refine', ShootingOptions(), REFINE_DESCRIPTIONS))
        refine = self._declare_group('refine', RefineOptions(),
                                     REFINE_DESCRIPTIONS)
        refine['guesses'] = tuple(refine['guesses'])
        return BalanceOptions(
            refine=RefineOptions(shooting=shooting, **refine),
            **self._declare_group('balance', BalanceOptions(),
                                  BALANCE_DESCRIPTIONS)).validate()

    def _warm_up(self):
        """Compile the kernels now (or load them from numba's cache, filled
        by ``make setup``), not on the first request."""
        kernels.warm_up(self.chain)
        opts, _ = self._defaults()
        if opts.goal.level >= LEVEL_BALANCED:
            # the refinement's compiled functions (built once per robot)
            refine = self._balance_options().refine
            for substeps in {refine.shooting.substeps,
                             refine.coarse_substeps}:
                IntervalFunctions(self.robot, refine.shooting.interval,
                                  substeps, log=self.get_logger().info)

    def options_for(self, req):
        """(q0, dq0, SearchOptions, seed, VerifyOptions) for a request, or
        ValueError naming the bad field."""
        opts, verify = self._defaults()
        q0, dq0 = validate_start(self.robot, list(req.start_position),
                                 list(req.start_velocity))
        overrides = {}
        for name in REQUEST_OVERRIDES:
            value = getattr(req, name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f'{name}: must be finite, got {value}')
            if value < 0:
                raise ValueError(f'{name}: must be >= 0 (0 = node default), '
                                 f'got {value}')
            if value != 0:
                overrides[name] = value
        t = req.max_planning_time
        if not math.isfinite(t) or t < 0:
            raise ValueError(f'max_planning_time: must be >= 0 s (0 = node '
                             f'default), got {t}')
        if t > 0:
            overrides['max_time'] = t
        if req.goal_level != 0:
            if req.goal_level not in (1, 2, 3, 4):
                raise ValueError(f'goal_level: must be 0 (default), 1, 2, 3 '
                                 f'or 4, got {req.goal_level}')
            overrides['goal'] = GoalSpec(**{**opts.goal.__dict__,
                                            'level': int(req.goal_level)})
        try:
            opts = opts.with_overrides(**overrides).validate()
        except ValueError as exc:
            raise ValueError(str(exc)) from None
        seed = int(req.seed) or int(self.get_parameter('seed').value)
        return q0, dq0, opts, seed, verify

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
        try:
            q0, dq0, opts, seed, verify = self.options_for(req)
        except ValueError as exc:
            resp.success = False
            resp.error_code = ERROR_INVALID_REQUEST
            resp.message = f'invalid request: {exc}'
            self.get_logger().warning(resp.message)
            return resp
        self.get_logger().info(
            f'planning from q0={np.round(q0, 3).tolist()} to level '
            f'{opts.goal.level} (seed {seed}, at most {opts.max_time:.1f} s)')
        attempts = int(self.get_parameter('attempts').value)
        outcome = plan_swing_up(self.robot, q0, dq0, opts, seed=seed,
                                verify=verify, params=self.chain,
                                should_stop=should_stop,
                                attempts=max(1, attempts),
                                balance=self._balance_options(),
                                log=self.get_logger().info,
                                progress=progress)
        resp.success = outcome.success
        resp.error_code = outcome.code
        resp.message = outcome.message
        resp.goal_level_reached = int(outcome.level)
        header = Header(stamp=self.get_clock().now().to_msg(),
                        frame_id='pivot')
        if outcome.plan is not None:
            resp.plan = plan_to_msg(self.robot, outcome, seed=outcome.seed,
                                    header=header, verify_step=verify.fine_step,
                                    segment_tolerance=verify.segment_tolerance)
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


def _spin(node):
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    executor.spin()


def _close(node):
    node._stopping = True   # a search in progress stops at its next depth
    node.destroy_node()


def main(args=None):
    run_node('planner', PlannerNode, _spin, _close, args)


if __name__ == '__main__':
    main()
