"""The controller node: tracks a swing-up plan with task-space PFL over DDS.

Subscribes /joint_states and /plan (tspfl_msgs/SwingUpPlan, transient-local);
publishes /effort_command (sensor_msgs/JointState: name + effort of the
actuated joints, header.stamp = the stamp of the /joint_states message the
command answers), /controller_state (tspfl_msgs/ControllerState) and
/task_target (geometry_msgs/PointStamped: where the plan wants the task
point, for the simulator's markers). Services: ~/start and ~/stop
(std_srvs/Trigger). Calls /plan_swing_up to re-plan.

What the controller decides is ``controller_core.ControllerCore`` (modes,
the control-period hold, watchdogs, re-planning, adoption, a restarted
simulator); this node holds the parameters (``controller_parameters``),
the topics, services and timers, converts messages, and carries out what
the core returns. The control step runs in the /joint_states callback, on
a small node of its own (``controller_loop``, tspfl_ros.spinning); with
``serialized_io`` it takes the joint states serialized and publishes the
commands as bytes (tspfl_ros.joint_state_cdr). A plan is taken by a helper
process (``plan_relay``: rclpy holds the interpreter for the whole take of
a message, long for a large plan), read and prepared off the loop
(``plan_intake``: a worker thread over the serialized plan) and switched
in between two control steps. Input that cannot be read is
refused, counted and logged at most once a second per kind
(``ThrottledLog``); an unexpected error in any callback puts the core in
SAFE_ZERO (``ControllerCore.fault``) and the node keeps running.
"""

from __future__ import annotations

import os
import time
from functools import partial

from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from tspfl_msgs.msg import ControllerState, SwingUpPlan
from tspfl_msgs.srv import PlanSwingUp

from tspfl_controller.controller_messages import (ControllerStateWriter,
                                                  JointStateOrder)
from tspfl_controller.plan_relay import PARAM as RELAY_PARAM, PlanRelay
from tspfl_ros import parameters
from tspfl_ros.joint_state_cdr import (JointStateReader, JointStateWriter,
                                       joint_state_problem)
from tspfl_ros.qos import LATCHED, RELIABLE
from tspfl_ros.spinning import (guard, loop_node, run_node, serialized_codecs,
                                spin_loop_and_rest, subscribe_loop)
from tspfl_ros.stamps import ns_of, set_stamp
from tspfl_ros.throttle import ThrottledLog
from tspfl_ros.transport import restored, udp_only

# (the laws, the plan conversions and the robot model load in __init__,
# once the plan relay is on its way: their imports take most of a start)


class ControllerNode(Node):

    def __init__(self, *, transport=({}, ''), **kwargs):
        """``transport``: what ``tspfl_ros.transport.udp_only`` returned
        (the plan relay gets the environment from before it)."""
        super().__init__('controller', **kwargs)
        relay = parameters.declare(self, [RELAY_PARAM])[RELAY_PARAM.name]
        log = self.get_logger()
        saved, said = transport
        if said:
            log.info(said)
        self.relay = None
        if relay:                   # /plan taken in a helper process
            self.relay = PlanRelay(f'{self.get_name()}_plan_relay',
                                   self.resolve_topic_name('plan'),
                                   log.warning,
                                   env=restored(os.environ, saved))
        from tspfl_controller.controller_core import ControllerCore
        from tspfl_controller.controller_parameters import (
            PARAMETERS, core_settings, replan_settings, tracking_gains)
        from tspfl_controller.plan_intake import PlanIntake
        from tspfl_core.model import Robot
        from tspfl_ros.robot_params import declare_robot
        self.robot = Robot(declare_robot(self))
        schema = [q for q in PARAMETERS if q is not RELAY_PARAM]
        self.params = p = parameters.declare(self, schema)
        p[RELAY_PARAM.name] = relay
        self.core = ControllerCore(
            self.robot, core_settings(p), tracking_gains(p),
            replan_settings(p), planner_ready=self.planner_ready)
        parameters.watch(self, PARAMETERS, self.on_parameter)
        self.refused = ThrottledLog(log.warning, 1.0)
        self.names = list(self.robot.joint_names)
        A = self.robot.actuated
        self.act_names = [self.names[i] for i in A]
        m = self.robot.passive.size     # actuated joints last: a view
        self.act_slice = slice(m, None) if self.robot.passive_leading else A
        self.cmd_pub = self.create_publisher(JointState, 'effort_command',
                                             RELIABLE)
        self.state_pub = self.create_publisher(ControllerState,
                                               'controller_state', RELIABLE)
        self.target_pub = self.create_publisher(PointStamped, 'task_target',
                                                RELIABLE)
        n = self.robot.n
        self.state_reader, self.cmd_writer = serialized_codecs(
            self, p['serialized_io'], JointStateReader(self.names, n, n, n),
            JointStateWriter(self.act_names, effort=len(A)))
        self.loop = loop_node('controller_loop')
        subscribe_loop(self.loop, JointState, 'joint_states', RELIABLE,
                       self.state_reader, self.guarded(self.on_state_raw),
                       self.guarded(self.on_state_msg))
        self.intake = PlanIntake(self.robot, self.core.prepare)
        self.intake_wake = self.create_guard_condition(
            self.guarded(self.on_intake))
        self.intake.on_ready = self.intake_wake.trigger
        if self.relay is not None:
            self.relay.attach(self.intake)
        else:
            self.create_subscription(SwingUpPlan, 'plan',
                                     self.guarded(self.on_plan), LATCHED,
                                     raw=True)
        self.planner = self.create_client(PlanSwingUp, p['replan.service'])
        self.create_service(Trigger, '~/start', self.guarded(self.on_start))
        self.create_service(Trigger, '~/stop', self.guarded(self.on_stop))
        self.create_timer(0.05, self.guarded(self.on_watchdog),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.cmd_msg = JointState(name=self.act_names)
        self.state_order = JointStateOrder(self.names)
        self.state_writer = ControllerStateWriter(
            self.names, self.core.settings.estimator.kind)
        self.target_msg = PointStamped()
        self.target_msg.header.frame_id = 'base_link'
        g = self.core.gains
        log.info(f'controller for {self.robot.pattern}: waiting for a plan on'
                 f' /plan (gains kp={g.kp}, kd={g.kd}, kp_joint={g.kp_joint},'
                 f' kd_joint={g.kd_joint}, feedforward={g.feedforward})')

    # -- every callback ---------------------------------------------------------
    def guarded(self, callback):
        """``callback`` with any exception a fault (:meth:`on_fault`); the
        node keeps running."""
        return guard(callback, self.on_fault)

    def on_fault(self, where: str, exc: BaseException) -> None:
        try:
            self.carry_out(self.core.fault(where, exc))
        except Exception as again:          # noqa: BLE001 (the node's net)
            self.get_logger().error(f'fault handling failed: {again!r}')

    def carry_out(self, o) -> None:
        log = self.get_logger()
        for level, text in o.logs:      # (rclpy: one severity per call site)
            if level == 'info':
                log.info(text)
            elif level == 'warning':
                log.warning(text)
            else:
                log.error(text)
        for stamp, tau in o.commands:
            self.publish_command(stamp, tau)
        for report in o.states:
            self.publish_state(report)
        for stamp, (x, y, z) in o.targets:
            m = self.target_msg
            set_stamp(m.header.stamp, stamp)
            m.point.x, m.point.y, m.point.z = x, y, z
            self.target_pub.publish(m)
        if o.replan is not None:
            self.send_replan(o.replan)

    # -- joint states ---------------------------------------------------------
    def on_state_raw(self, raw: bytes) -> None:
        got = self.state_reader.read(raw)
        if got is not None:
            self.carry_out(self.core.joint_state(got[0], got[1], got[2],
                                                 time.monotonic()))
            return
        why = joint_state_problem(raw)
        if why is not None:
            self.refused('joint_states', f'refused a /joint_states message '
                         f'that is not a sensor_msgs/JointState: {why}')
            return
        self.on_state_msg(deserialize_message(raw, JointState))

    def on_state_msg(self, msg: JointState) -> None:
        stamp = ns_of(msg.header.stamp)
        try:
            q, dq = self.state_order.read(msg)
        except ValueError as exc:
            o = self.core.malformed_state(stamp, str(exc), time.monotonic())
        else:
            o = self.core.joint_state(stamp, q, dq, time.monotonic())
        self.carry_out(o)

    # -- plans ----------------------------------------------------------------
    def on_plan(self, raw: bytes) -> None:
        """A serialized plan: read and prepared by the intake's worker."""
        self.intake.submit(raw)

    def on_intake(self) -> None:
        for key, active, why in self.intake.take():
            if key is not None and not self.core.offer(key):
                continue        # seen before, or a re-plan is on its way
            if why is not None:
                self.refused('plan', f'refused a plan (received on /plan): '
                             f'{why}')
                self.carry_out(self.core.refuse('received on /plan', why))
            else:
                self.carry_out(self.core.plan_received(active,
                                                       'received on /plan'))

    def on_start(self, req, resp):
        resp.success, resp.message, o = self.core.start()
        self.carry_out(o)
        return resp

    def on_stop(self, req, resp):
        self.carry_out(self.core.stop())
        resp.success, resp.message = True, self.core.status
        return resp

    def on_parameter(self, name, value):
        from tspfl_controller.controller_parameters import (
            core_settings, replan_settings, tracking_gains)
        p = dict(self.params)
        p[name] = value
        try:
            self.core.reconfigure(core_settings(p), tracking_gains(p),
                                  replan_settings(p))
        except ValueError as exc:
            return str(exc)
        self.params = p
        return None

    # -- re-planning ----------------------------------------------------------
    def planner_ready(self) -> bool:
        return self.planner.service_is_ready()

    def send_replan(self, r) -> None:
        req = PlanSwingUp.Request(
            start_position=r.q.tolist(), start_velocity=r.dq.tolist(),
            max_planning_time=r.max_planning_time, seed=r.seed,
            goal_level=r.goal_level)
        future = self.planner.call_async(req)
        self.core.replan_sent(r.token, time.monotonic())
        future.add_done_callback(self.guarded(
            lambda f, token=r.token: self.on_replan_done(token, f)))

    def on_replan_done(self, token, future) -> None:
        from tspfl_controller.controller_core import PlanRefused
        from tspfl_ros.messages import PlanError, reference_from_msg
        active, failure = None, None
        try:
            resp = future.result()
        except Exception as exc:  # noqa: BLE001 (a failed call: say so)
            resp, failure = None, f'the call failed: {exc!r}'
        if resp is not None and not resp.success:
            failure = resp.message
        elif resp is not None:
            try:
                active = self.core.prepare_replan(
                    token, reference_from_msg(self.robot, resp.plan))
            except (PlanError, PlanRefused, ValueError) as exc:
                failure = f'its plan was refused: {exc}'
        self.carry_out(self.core.replan_done(token, time.monotonic(), active,
                                             failure))

    def on_watchdog(self) -> None:
        self.carry_out(self.core.watchdog(time.monotonic()))

    # -- output -----------------------------------------------------------------
    def publish_command(self, stamp: int, tau) -> None:
        w = self.cmd_writer
        if w is not None:
            w.effort[:] = tau[self.act_slice]
            self.cmd_pub.publish(w.pack(stamp))
        else:
            m = self.cmd_msg
            set_stamp(m.header.stamp, stamp)
            m.effort = tau[self.act_slice].tolist()
            self.cmd_pub.publish(m)

    def publish_state(self, r) -> None:
        self.state_pub.publish(self.state_writer.fill(
            r, self.core.gains.rank_threshold))

    def destroy_node(self) -> None:
        """Also ends the plan relay's process, the intake's worker and the
        loop's node (a controller built in another program, then destroyed,
        leaves no helper process behind)."""
        if self.relay is not None:
            self.relay.close()
        self.intake.close()
        self.loop.destroy_node()
        super().destroy_node()


def main(args=None):
    # before rclpy.init: the participant's transport (tspfl_ros.transport)
    try:
        transport = udp_only()
    except ValueError as exc:
        print(f'controller: {exc}', flush=True)
        raise SystemExit(2)
    run_node('controller', partial(ControllerNode, transport=transport),
             lambda node: spin_loop_and_rest(node.loop, node), args=args)


if __name__ == '__main__':
    main()
