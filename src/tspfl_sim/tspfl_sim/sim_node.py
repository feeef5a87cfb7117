"""The simulator node: the full underactuated dynamics over ROS 2.

Publishes /joint_states (sensor_msgs/JointState: position rad, velocity
rad/s as the robot's sensors measure them, effort = the torque the motors
applied over the last physics step of the period that ended at the stamp,
N m), /clock (sim time), /robot_description (URDF, transient-local),
/markers (links, joints, COM and the controller's task-space target) and
/sim/status (tspfl_msgs/SimulatorStatus). Takes effort commands on
/effort_command (sensor_msgs/JointState: name + effort of every actuated
joint; header.stamp = the stamp of the /joint_states they answer),
/sim/reset (tspfl_msgs/srv/ResetSimulation) and /sim/push
(tspfl_msgs/srv/ApplyPush). When the simulated robot is imperfect (the
``plant.*``, ``sensor.*``, ``actuator.*`` and ``pushes.*`` parameters, or
once a push was asked for) the true state goes out too, with the same
stamp, on /sim/true_joint_states (effort = motor torque + push torque);
otherwise /joint_states is the true state and nothing more is sent.

The rules (lockstep and realtime timing, refusals, status, reset) are in
:mod:`tspfl_sim.sim_core`, the parameters in :mod:`tspfl_sim.sim_parameters`,
the plant in :mod:`tspfl_core.simulator`; this file turns messages into
calls and answers into messages and log lines. The effort-command
subscription (and the realtime pacing timer) sit on a small node of their
own, ``sim_loop``, spun by an executor of its own (:mod:`tspfl_ros.spinning`).
With ``serialized_io`` (default) the commands are taken serialized and
/joint_states published as bytes (:mod:`tspfl_ros.joint_state_cdr`); a
command with other names, order or sizes is parsed in full with every size
checked, and bytes that are no JointState are refused like any malformed
command. An unexpected error in a callback is caught here: the core drops
the held command (zero torque), the error is logged, the node runs on.
"""

from __future__ import annotations

import time
import traceback

import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tspfl_msgs.msg import SimulatorStatus
from tspfl_msgs.srv import ApplyPush, ResetSimulation
from visualization_msgs.msg import MarkerArray

from tspfl_core.model import Robot, to_urdf
from tspfl_core.simulator import CommandError
from tspfl_ros import qos
from tspfl_ros.joint_state_cdr import (JointStateReader, JointStateWriter,
                                       MalformedMessage, parse_joint_state)
from tspfl_ros.parameters import declare, watch
from tspfl_ros.robot_params import declare_robot
from tspfl_ros.spinning import (guard, loop_node, run_node, serialized_codecs,
                                spin_loop_and_rest, subscribe_loop)
from tspfl_ros.stamps import ns_of, set_stamp, stamp_of
from tspfl_ros.throttle import ThrottledLog
from tspfl_sim.sim_core import SimConfig, SimCore
from tspfl_sim.sim_messages import (Markers, clipped_text, push_text,
                                    state_text, status_message)
from tspfl_sim.sim_parameters import SIM_PARAMETERS

STEADY = ClockType.STEADY_TIME


class SimNode(Node):

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.robot = Robot(declare_robot(self))
        p = declare(self, SIM_PARAMETERS)
        self.core = core = SimCore(self.robot, SimConfig.from_parameters(p),
                                   time.monotonic())
        self.sim = core.sim
        self.frame_id = p['frame_id']
        self.max_command_bytes = p['max_command_bytes']
        log = self.get_logger()
        # (each severity from a call site of its own: rclpy refuses a second
        # severity from the line that logged the first)
        self.warn = ThrottledLog(lambda text: log.warning(text),
                                 p['report_period'])
        self.report_error = ThrottledLog(lambda text: log.error(text),
                                         p['report_period'])

        self.js_pub = self.create_publisher(JointState, 'joint_states',
                                            qos.JOINT_STATES)
        # (made at start-up, so that subscribers have matched by the time
        # a push switches it on)
        self.true_pub = self.create_publisher(
            JointState, '~/true_joint_states', qos.JOINT_STATES)
        self.clock_pub = self.create_publisher(ClockMsg, 'clock', qos.RELIABLE)
        self.description_pub = self.create_publisher(
            String, 'robot_description', qos.LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, 'markers',
                                                qos.RELIABLE)
        self.status_pub = self.create_publisher(SimulatorStatus, '~/status',
                                                qos.RELIABLE)
        n, act = self.robot.n, core.checker.actuated_names
        self.command_reader, self.js_writer = serialized_codecs(
            self, p['serialized_io'],
            JointStateReader(act, effort=len(act)),
            JointStateWriter(core.names, n, n, n))
        self.true_writer = (None if self.js_writer is None else
                            JointStateWriter(core.names, n, n, n))
        self.loop = loop_node('sim_loop', context=self.context)
        subscribe_loop(self.loop, JointState, 'effort_command', qos.RELIABLE,
                       self.command_reader, self.guard(self.on_command_raw),
                       self.guard(self.on_command))
        self.create_subscription(PointStamped, 'task_target',
                                 self.guard(self.on_target), qos.RELIABLE)
        self.create_service(ResetSimulation, '~/reset',
                            self.guard(self.on_reset))
        self.create_service(ApplyPush, '~/push', self.guard(self.on_push))
        steady = Clock(clock_type=STEADY)
        self.status_timer = self.create_timer(
            p['status_period'], self.guard(self.publish_status), clock=steady)
        if core.lockstep:
            self.pace_timer = self.create_timer(
                core.watchdog_period, self.guard(self.on_watchdog),
                clock=steady)
        else:
            self.pace_timer = self.loop.create_timer(
                core.tick_period, self.guard(self.on_tick), clock=steady)
        watch(self, SIM_PARAMETERS, self.apply_parameter)

        self.js = JointState()              # built once, refilled
        self.js.name = core.names
        self.true_js = JointState()
        self.true_js.name = core.names
        self.clock_msg = ClockMsg()
        self.markers = None
        self.description_pub.publish(String(data=to_urdf(self.robot.spec)))
        log.info(f'simulating {self.robot.pattern} ({p["mode"]}, physics step '
                 f'{p["physics_step"] * 1e3:g} ms, publish period '
                 f'{p["publish_period"] * 1e3:g} ms) from '
                 f'{state_text(self.sim)}')
        if core.perturbations:
            log.info(f'imperfect: {core.perturbations} (seed '
                     f'{p["perturbation.seed"]}); the true state on '
                     f'{self.true_pub.topic_name}')
        self.publish_state()

    # -- faults and parameters ------------------------------------------------
    def guard(self, callback):
        """``callback`` with any unexpected error a fault (:meth:`on_fault`),
        the node running on."""
        return guard(callback, self.on_fault)

    def on_fault(self, where: str, exc: BaseException) -> None:
        self.core.fault()
        self.report_error('fault', f'{where}: unexpected '
                          f'{type(exc).__name__}: {exc}; holding zero torque '
                          f'and running on ({self.core.faults} so far)\n'
                          + ''.join(traceback.format_exception(exc)[-3:]))

    def apply_parameter(self, name, value):
        now = time.monotonic()
        if name == 'status_period':
            self.status_timer.timer_period_ns = int(value * 1e9)
        elif name == 'report_period':
            self.warn.period = self.report_error.period = value
        else:
            why = self.core.set_parameter(name, value, now)
            if why:
                return why
            if name == 'realtime.real_time_factor' and not self.core.lockstep:
                self.pace_timer.timer_period_ns = int(
                    self.core.tick_period * 1e9)
            elif name == 'lockstep.resend_period' and self.core.lockstep:
                self.pace_timer.timer_period_ns = int(
                    self.core.watchdog_period * 1e9)
        return None

    # -- publishing ---------------------------------------------------------
    def publish_state(self, t0: float = None) -> None:
        """/joint_states and /clock for the current state (the critical path
        of lockstep: kept first and short), then markers. ``t0``: when the
        period's work began (thread CPU time), for the timing on /sim/status."""
        sim = self.sim
        out = self.core.publication(time.monotonic())
        q, dq = sim.measured            # (sim.q, sim.dq themselves if exact)
        w = self.js_writer
        if w is not None:
            w.position[:] = q
            w.velocity[:] = dq
            w.effort[:] = sim.tau
            self.js_pub.publish(w.pack(out.time_ns))
        else:
            js = self.js
            set_stamp(js.header.stamp, out.time_ns)
            js.position = q.tolist()
            js.velocity = dq.tolist()
            js.effort = sim.tau.tolist()
            self.js_pub.publish(js)
        if out.clock:
            set_stamp(self.clock_msg.clock, out.time_ns)
            self.clock_pub.publish(self.clock_msg)
        t1 = time.thread_time()
        if self.core.publish_true:
            self.publish_true(out.time_ns)
        if out.markers:
            self.publish_markers(out.time_ns)
        if t0 is not None:
            self.core.timed(t1 - t0, time.thread_time() - t0)

    def publish_true(self, time_ns: int) -> None:
        """/sim/true_joint_states: the true state, effort = motor torque +
        push torque (over the last physics step)."""
        sim = self.sim
        w = self.true_writer
        if w is not None:
            w.position[:] = sim.q
            w.velocity[:] = sim.dq
            np.add(sim.tau, sim.push_torque, out=w.effort)
            self.true_pub.publish(w.pack(time_ns))
        else:
            js = self.true_js
            set_stamp(js.header.stamp, time_ns)
            js.position = sim.q.tolist()
            js.velocity = sim.dq.tolist()
            js.effort = (sim.tau + sim.push_torque).tolist()
            self.true_pub.publish(js)

    def publish_markers(self, time_ns: int) -> None:
        if self.markers is None:
            self.markers = Markers(self.robot.pattern, self.frame_id)
        self.marker_pub.publish(self.markers.update(
            time_ns, self.sim.chain_points().tolist(),
            self.sim.center_of_mass().tolist(), self.core.shown_target()))

    def publish_status(self) -> None:
        self.status_pub.publish(status_message(
            self.core.status(time.monotonic()), self.frame_id,
            self.core.names, self.robot.torque_limits.tolist()))

    # -- commands -----------------------------------------------------------
    def on_command_raw(self, raw: bytes) -> None:
        """A serialized effort command: the usual one (every actuated joint
        in joint order) read at once, anything else parsed and checked in
        full; bytes that are no JointState refused."""
        t0 = time.thread_time()
        if len(raw) <= self.max_command_bytes:
            got = self.command_reader.read(raw)
            if got is not None:
                return self.command(self.core.checker.actuated_names, got[3],
                                    got[0], t0)
        try:
            stamp_ns, _, names, _, _, effort = parse_joint_state(
                raw, self.max_command_bytes)
        except MalformedMessage as exc:
            return self.refused(self.core.refuse(CommandError(
                'length', f'not a sensor_msgs/JointState: {exc}'),
                time.monotonic()))
        self.command(names, effort, stamp_ns, t0)

    def on_command(self, msg: JointState) -> None:
        self.command(msg.name, msg.effort, ns_of(msg.header.stamp),
                     time.thread_time())

    def command(self, names, efforts, stamp_ns: int, t0: float) -> None:
        d = self.core.on_command(names, efforts, stamp_ns, time.monotonic())
        if d.outcome == 'refused':
            return self.refused(d)
        if d.outcome == 'stale':
            return
        cmd = d.command
        if cmd.any_clipped:
            self.warn('clipped', clipped_text(self.core.names, cmd))
            if d.push_status:
                self.publish_status()
        if d.diverged:
            self.said_diverged(d.diverged)
        if d.stepped:
            self.publish_state(t0)
            self.core.stepped(time.monotonic())
        if d.resumed:
            self.get_logger().info('lockstep: commands are back, running'
                                   if self.core.lockstep else
                                   'effort commands are back')

    def refused(self, d) -> None:
        kind = d.error.kind
        self.warn(kind, f'refused effort command ({kind}): {d.error}; the '
                  f'torque stays as it was')
        if d.push_status:
            self.publish_status()

    def said_diverged(self, text: str) -> None:
        self.get_logger().error(f'{text}: holding the last finite state; '
                                f'call ~/reset to go on')

    def on_watchdog(self) -> None:
        w = self.core.on_watchdog(time.monotonic())
        if w.resend:
            self.publish_state()        # same stamp: a late controller hears it
        if w.report_wait:
            self.get_logger().info(
                f'lockstep: waiting for the effort command for t = '
                f'{self.sim.time:.3f} s (sim time stands still until a '
                f'controller answers /joint_states)')

    def on_tick(self) -> None:
        t0 = time.thread_time()
        t = self.core.on_tick(time.monotonic())
        if t.behind:
            self.warn('behind', f'realtime: {t.behind:.3f} s behind the wall '
                      f'clock: the simulation runs slower than real time '
                      f'(see real_time_factor on /sim/status)')
        if t.timed_out:
            self.get_logger().warning(
                f'no effort command for {self.core.config.command_timeout} s '
                f'of sim time: applying zero torque until one arrives')
        if t.diverged:
            self.said_diverged(t.diverged)
        if t.periods:
            self.publish_state(t0)

    def on_target(self, msg: PointStamped) -> None:
        self.core.on_target(ns_of(msg.header.stamp), msg.point)

    def on_reset(self, req, resp):
        try:
            self.core.reset(req.position, req.velocity, time.monotonic())
        except ValueError as exc:
            resp.success = False
            resp.message = f'refused: {exc}'
            self.get_logger().warning(f'reset {resp.message}')
            return resp
        resp.success = True
        resp.stamp = stamp_of(self.sim.time_ns)
        resp.message = f'reset to {state_text(self.sim)}'
        self.get_logger().info(resp.message)
        self.publish_state()
        self.core.stepped(time.monotonic())
        return resp

    def on_push(self, req, resp):
        try:
            p = self.core.push(req.joint, req.torque, req.duration,
                               req.start_time, req.shape)
        except ValueError as exc:
            resp.success = False
            resp.message = f'refused: {exc}'
            self.get_logger().warning(f'push {resp.message}')
            return resp
        resp.success = True
        resp.start_time = p.start
        resp.message = push_text(self.core.names, p)
        self.get_logger().info(resp.message)
        return resp

    # -- spinning -------------------------------------------------------------
    def spin(self) -> None:
        """Spin the loop and the rest until shutdown; an unexpected error
        that escapes rclpy's own take or executor is a fault, and spinning
        goes on."""
        while True:
            try:
                spin_loop_and_rest(self.loop, self)
                return
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as exc:        # noqa: BLE001 (the node's net)
                if not rclpy.ok(context=self.context):
                    raise
                self.on_fault('spin', exc)

    def destroy_node(self) -> None:
        """Also destroys the loop's node."""
        self.loop.destroy_node()
        super().destroy_node()


def main(args=None):
    run_node('sim', SimNode, SimNode.spin, args=args)


if __name__ == '__main__':
    main()
