"""The simulator node: the full underactuated dynamics over ROS 2.

Publishes /joint_states (sensor_msgs/JointState: position rad, velocity
rad/s, effort = the torque applied over the publish period that ended at the
stamp, N m), /clock (sim time), /robot_description (URDF, transient-local),
/markers (links, joints, COM and the controller's task-space target) and
/sim/status (tspfl_msgs/SimulatorStatus). Takes effort commands on
/effort_command (sensor_msgs/JointState: name + effort of every actuated
joint; header.stamp = the stamp of the /joint_states they answer), and
/sim/reset (tspfl_msgs/srv/ResetSimulation).

Timing (parameter ``mode``):
- ``lockstep`` (default): after publishing the state at time t the
  simulator waits for the command stamped t, applies it (zero-order hold)
  for ``publish_period`` (``publish_period / physics_step`` RK4 steps) and
  publishes the state at t + publish_period. Deterministic, as fast as the
  CPUs allow. Commands for an earlier state are ignored (counted as stale).
  Without an answer the simulator keeps waiting, sim time standing still:
  it republishes the state every ``lockstep.resend_period`` of wall time (a
  late or restarted controller picks it up), says once that it waits, and
  keeps serving its reset service and parameters.
- ``realtime``: paced by the wall clock (times ``realtime.real_time_factor``);
  the latest accepted command is held, and replaced by zero torque when none
  arrived for ``realtime.command_timeout`` of sim time. More than
  MAX_CATCH_UP periods behind the wall clock, sim time slows down instead of
  jumping (said in a throttled warning; real_time_factor on /sim/status).

The math lives in :mod:`tspfl_core.simulator`; this file only wires it. The
effort-command subscription (and the realtime pacing timer) sit on a small
node of their own, ``sim_loop``, waited on by a lean wait set, so that the
loop's callback does not pay for the wait set of everything else
(:mod:`tspfl_ros.spinning`). With ``serialized_io`` (default) the commands
are taken serialized and /joint_states published as bytes
(:mod:`tspfl_ros.joint_state_cdr`): the same messages, no Python message
objects per cycle; a command with other names, order or sizes is
deserialized and checked in full.
"""

from __future__ import annotations

import math
import time

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PointStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from tspfl_msgs.msg import SimulatorStatus
from tspfl_msgs.srv import ResetSimulation
from visualization_msgs.msg import Marker, MarkerArray

from tspfl_core.dynamics import NonFiniteStateError
from tspfl_ros.joint_state_cdr import JointStateReader, JointStateWriter
from tspfl_core.model import Robot, to_urdf
from tspfl_ros.robot_params import declare_robot
from tspfl_ros.spinning import (loop_node, run_node, serialized_codecs,
                                spin_loop_and_rest, subscribe_loop)
from tspfl_core.simulator import (REFUSAL_KINDS, CommandChecker, CommandError,
                                 Simulator, period_steps)

MODES = ('lockstep', 'realtime')

#: name -> (default, description with units); typed from the default
PARAMETERS = {
    'mode': ('lockstep', "timing: 'lockstep' (each publish period waits for "
                         "the controller's command: deterministic, as fast as "
                         "the CPUs allow) or 'realtime' (wall-clock paced)"),
    'physics_step': (0.001, 's, RK4 integration step'),
    'publish_period': (0.002, 's, period of /joint_states and /clock; in '
                              'lockstep the sim time advanced per command. A '
                              'whole multiple of physics_step'),
    'clock_period': (0.01, 's of sim time between /clock messages (0 = '
                           'every publish period). Nodes with use_sim_time '
                           'follow /clock; the control loop runs on '
                           '/joint_states, so a coarser clock spares every '
                           'subscriber a callback per period'),
    'lockstep.resend_period': (0.2, 's of wall time: in lockstep, republish '
                                    'the waiting state this often until its '
                                    'command arrives'),
    'realtime.real_time_factor': (1.0, 'sim seconds per wall second in '
                                       'realtime mode'),
    'realtime.command_timeout': (0.1, 's of sim time: in realtime mode, '
                                      'apply zero torque when no command '
                                      'arrived for this long'),
    'marker_period': (0.04, 's of sim time between /markers messages (0 = '
                            'none)'),
    'status_period': (0.5, 's of wall time between /sim/status messages'),
    'report_period': (1.0, 's of wall time: at most one warning per kind of '
                           'refused or clipped command in this time'),
    'frame_id': ('base_link', 'frame of the pivot: /markers and /sim/status '
                              'header frame (the URDF root link)'),
    'serialized_io': (True, 'take /effort_command and publish /joint_states '
                            'serialized (rclpy raw subscription, publish of '
                            'bytes: the same messages, no Python message '
                            'objects per cycle); false = plain messages'),
}
ARRAY_PARAMETERS = {
    'initial_position': 'rad, initial relative joint angles, one per joint '
                        '(unset = hanging at rest)',
    'initial_velocity': 'rad/s, initial joint velocities, one per joint '
                        '(unset = 0)',
}

STEADY = ClockType.STEADY_TIME
#: realtime: at most this many publish periods are integrated at once to
#: catch up with the wall clock; further behind, sim time slows down instead
#: (as a simulator that cannot keep up does), so that the controller still
#: sees every period
MAX_CATCH_UP = 5


def stamp_of(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_of(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ThrottledWarning:
    """At most one warning per key every ``period`` s of wall time, saying
    how many were swallowed in between."""

    def __init__(self, logger, period: float):
        self.logger, self.period = logger, period
        self.last, self.swallowed = {}, {}

    def __call__(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self.last.get(key, -math.inf) >= self.period:
            more = self.swallowed.pop(key, 0)
            self.logger.warning(text + (f' ({more} more like it since the last'
                                        f' report)' if more else ''))
            self.last[key] = now
        else:
            self.swallowed[key] = self.swallowed.get(key, 0) + 1


class SimNode(Node):

    def __init__(self):
        super().__init__('sim')
        self.robot = Robot(declare_robot(self))
        p = {}
        for name, (default, description) in PARAMETERS.items():
            p[name] = self.declare_parameter(
                name, default, ParameterDescriptor(description=description)).value
        for name, description in ARRAY_PARAMETERS.items():
            p[name] = self.declare_parameter(
                name, Parameter.Type.DOUBLE_ARRAY,
                ParameterDescriptor(description=description)).value
        if p['mode'] not in MODES:
            raise ValueError(f"mode: must be one of {MODES}, got {p['mode']!r}")
        self.lockstep = p['mode'] == 'lockstep'
        self.period_steps = period_steps(p['physics_step'], p['publish_period'])
        self.sim = Simulator(self.robot, p['physics_step'])
        self.initial = self.sim.initial_state(p['initial_position'],
                                              p['initial_velocity'])
        self.sim.q, self.sim.dq = (x.copy() for x in self.initial)
        self.period_ns = self.period_steps * self.sim.step_ns
        for name in ('lockstep.resend_period', 'realtime.real_time_factor',
                     'status_period', 'report_period'):
            if not (math.isfinite(p[name]) and p[name] > 0):
                raise ValueError(f'{name}: must be > 0, got {p[name]}')
        for name in ('realtime.command_timeout', 'marker_period',
                     'clock_period'):
            if not (math.isfinite(p[name]) and p[name] >= 0):
                raise ValueError(f'{name}: must be >= 0, got {p[name]}')
        self.params = p
        self.frame_id = p['frame_id']
        self.names = list(self.robot.joint_names)
        self.checker = CommandChecker(self.robot)
        self.warn = ThrottledWarning(self.get_logger(), p['report_period'])

        # bookkeeping reported on /sim/status
        self.accepted = self.stale = self.clipped_count = self.resets = 0
        self.refused = [0] * len(REFUSAL_KINDS)
        self.last_refusal = ''
        self.last_command = None            # simulator.Command
        self.diverged = False
        self.waiting_since = time.monotonic()
        self.said_waiting = False
        self.last_publish_wall = 0.0
        self.target = None                  # (stamp ns, (3,) point)
        self.next_marker_ns = 0
        self.markers = None                 # MarkerArray, built on first use
        self.next_clock_ns = 0
        self.status_wall = (time.monotonic(), 0)
        self.timing = [0, 0.0, 0.0]         # periods, step s, cycle s
        self.last_status_push = 0.0

        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                              reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # /joint_states keeps 1000 samples (2 s at 500 Hz) for slow reliable
        # readers (the bringup's summary, a recorder, a viewer): in lockstep
        # the loop runs faster than real time, and a keep-last writer drops
        # what a reader has not acknowledged once its history is full (with
        # depth 10 a slow reader can miss the few states in the goal region)
        states_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                reliability=ReliabilityPolicy.RELIABLE)
        self.js_pub = self.create_publisher(JointState, 'joint_states',
                                            states_qos)
        self.clock_pub = self.create_publisher(ClockMsg, 'clock', reliable)
        self.description_pub = self.create_publisher(String,
                                                     'robot_description',
                                                     latched)
        self.marker_pub = self.create_publisher(MarkerArray, 'markers', reliable)
        self.status_pub = self.create_publisher(SimulatorStatus, '~/status',
                                                reliable)
        # /effort_command in and /joint_states out as serialized messages
        # (joint_state_cdr.py), unless rclpy does not read or write them so
        n, l = self.robot.n, len(self.checker.actuated_names)
        self.command_reader, self.js_writer = serialized_codecs(
            self, p['serialized_io'],
            JointStateReader(self.checker.actuated_names, effort=l),
            JointStateWriter(self.names, n, n, n))
        # the loop's callback on a small node of its own (spinning.py)
        self.loop = loop_node('sim_loop')
        subscribe_loop(self.loop, JointState, 'effort_command', reliable,
                       self.command_reader, self.on_command_raw,
                       self.on_command)
        self.create_subscription(PointStamped, 'task_target',
                                 self.on_target, reliable)
        self.create_service(ResetSimulation, '~/reset', self.on_reset)
        steady = Clock(clock_type=STEADY)
        self.create_timer(p['status_period'], self.publish_status, clock=steady)
        if self.lockstep:
            self.create_timer(min(0.05, p['lockstep.resend_period']),
                              self.on_lockstep_watchdog, clock=steady)
        else:
            self.rt_anchor = (time.monotonic(), self.sim.time_ns)
            self.rt_command_ns = None       # sim time of the last command
            self.said_timeout = False
            self.loop.create_timer(
                p['publish_period'] / p['realtime.real_time_factor'],
                self.on_realtime_tick, clock=steady)

        # messages built once and refilled (rclpy copies on publish)
        self.js = JointState()
        self.js.name = self.names
        self.js_stamp = self.js.header.stamp
        self.clock_msg = ClockMsg()
        self.clock_period_ns = int(p['clock_period'] * 1e9)
        self.marker_period_ns = int(p['marker_period'] * 1e9)
        self.description_pub.publish(String(data=to_urdf(self.robot.spec)))
        self.get_logger().info(
            f'simulating {self.robot.pattern} ({p["mode"]}, physics step '
            f'{p["physics_step"] * 1e3:g} ms, publish period '
            f'{p["publish_period"] * 1e3:g} ms) from q = '
            f'{np.round(self.sim.q, 4).tolist()}')
        self.publish_state()

    # -- publishing ---------------------------------------------------------
    def publish_state(self, t0: float = None) -> None:
        """/joint_states and /clock for the current state (the critical path
        of lockstep: kept first and short), then markers. ``t0``: when the
        period's work began (thread CPU time), for the timing on /sim/status."""
        sim = self.sim
        now_ns = sim.time_ns
        stamp = self.js_stamp               # the message's own, refilled
        stamp.sec, stamp.nanosec = divmod(now_ns, 1_000_000_000)
        w = self.js_writer
        if w is not None:
            w.position[:] = sim.q
            w.velocity[:] = sim.dq
            w.effort[:] = sim.tau
            self.js_pub.publish(w.pack(now_ns))
        else:
            js = self.js
            js.position = sim.q.tolist()
            js.velocity = sim.dq.tolist()
            js.effort = sim.tau.tolist()
            self.js_pub.publish(js)
        if now_ns >= self.next_clock_ns:
            self.next_clock_ns = now_ns + self.clock_period_ns
            self.clock_msg.clock = stamp
            self.clock_pub.publish(self.clock_msg)
        t1 = time.thread_time()
        self.last_publish_wall = time.monotonic()
        if self.marker_period_ns > 0 and now_ns >= self.next_marker_ns:
            self.next_marker_ns = now_ns + self.marker_period_ns
            self.publish_markers(stamp)
        if t0 is not None:
            self.timing[0] += 1
            self.timing[1] += t1 - t0
            self.timing[2] += time.thread_time() - t0

    def _build_markers(self) -> MarkerArray:
        """The marker array, built once; publish_markers moves its points."""
        markers = MarkerArray()

        def marker(ns, kind, scale, color):
            m = Marker()
            m.header.frame_id = self.frame_id
            m.ns, m.id, m.type, m.action = ns, 0, kind, Marker.ADD
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = scale
            m.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=1.0)
            markers.markers.append(m)
            return m
        n = self.robot.n
        self.m_links = marker('links', Marker.LINE_STRIP, 0.02, (0.8, 0.8, 0.8))
        self.m_links.points = [Point() for _ in range(n + 1)]
        self.m_joints = marker('joints', Marker.SPHERE_LIST, 0.035,
                               (1.0, 1.0, 1.0))
        self.m_joints.points = self.m_links.points[:-1]
        self.m_joints.colors = [ColorRGBA(r=1.0, g=0.3, b=0.2, a=1.0)
                                if c == 'A' else
                                ColorRGBA(r=0.2, g=0.5, b=1.0, a=1.0)
                                for c in self.robot.pattern]
        self.m_com = marker('com', Marker.SPHERE, 0.05, (1.0, 0.85, 0.0))
        self.m_target = marker('task_target', Marker.SPHERE, 0.05,
                               (0.1, 0.9, 0.3))
        return markers

    def publish_markers(self, stamp) -> None:
        """Links (line strip), joints (red actuated, blue passive), the COM
        and the controller's task target (deleted when none is recent)."""
        if self.markers is None:
            self.markers = self._build_markers()
        pts = self.sim.chain_points().tolist()
        for point, (x, y, z) in zip(self.m_links.points, pts):
            point.x, point.y, point.z = x, y, z
        x, y, z = self.sim.center_of_mass().tolist()
        pos = self.m_com.pose.position
        pos.x, pos.y, pos.z = x, y, z
        t = self.m_target
        if self.target is not None and \
                self.sim.time_ns - self.target[0] <= 1_000_000_000:
            t.action = Marker.ADD
            t.pose.position = self.target[1]
        else:
            t.action = Marker.DELETE
        for m in self.markers.markers:
            m.header.stamp = stamp
        self.marker_pub.publish(self.markers)

    def publish_status(self) -> None:
        now = time.monotonic()
        sim = self.sim
        s = SimulatorStatus()
        s.header.stamp = stamp_of(sim.time_ns)
        s.header.frame_id = self.frame_id
        s.mode = (SimulatorStatus.MODE_LOCKSTEP if self.lockstep
                  else SimulatorStatus.MODE_REALTIME)
        s.steps = sim.steps
        s.physics_step = sim.physics_step
        s.publish_period = self.period_ns * 1e-9
        waiting = self.lockstep and not self.diverged
        s.waiting_for_command = waiting
        s.waiting_time = now - self.waiting_since if waiting else 0.0
        wall0, sim0 = self.status_wall
        s.real_time_factor = ((sim.time_ns - sim0) * 1e-9 / (now - wall0)
                              if now > wall0 else 0.0)
        periods, step_s, cycle_s = self.timing
        s.step_compute_time = step_s / periods if periods else 0.0
        s.cycle_compute_time = cycle_s / periods if periods else 0.0
        self.timing = [0, 0.0, 0.0]
        self.status_wall = (now, sim.time_ns)
        s.commands_accepted = self.accepted
        s.commands_stale = self.stale
        s.commands_refused = list(self.refused)
        s.commands_clipped = self.clipped_count
        s.last_refusal = self.last_refusal
        s.joint_names = self.names
        cmd = self.last_command
        zeros = [0.0] * self.robot.n
        s.effort_requested = cmd.requested.tolist() if cmd else zeros
        s.clipped = cmd.clipped.tolist() if cmd else [False] * self.robot.n
        s.effort = sim.tau.tolist()
        s.torque_limits = self.robot.torque_limits.tolist()
        s.resets = self.resets
        self.status_pub.publish(s)
        self.last_status_push = now

    def push_status(self) -> None:
        """Status at once after a refusal or clip (at most every 50 ms)."""
        if time.monotonic() - self.last_status_push >= 0.05:
            self.publish_status()

    # -- commands -----------------------------------------------------------
    def on_command_raw(self, raw: bytes) -> None:
        """A serialized effort command: the usual one (every actuated joint
        in joint order) read here, anything else deserialized and checked
        in full."""
        t0 = time.thread_time()
        got = self.command_reader.read(raw)
        if got is None:
            self.on_command(deserialize_message(raw, JointState), t0)
        else:
            self.command(self.checker.actuated_names, got[3], got[0], t0)

    def on_command(self, msg: JointState, t0: float = None) -> None:
        self.command(msg.name, msg.effort, ns_of(msg.header.stamp),
                     time.thread_time() if t0 is None else t0)

    def command(self, names, efforts, stamp_ns: int, t0: float) -> None:
        """Check an effort command and (lockstep) step with it."""
        try:
            cmd = self.checker.check(names, efforts)
            if self.lockstep and stamp_ns > self.sim.time_ns:
                raise CommandError('stamp', f'stamped {stamp_ns * 1e-9:.6f} s, '
                                   f'later than the state at '
                                   f'{self.sim.time:.6f} s it would answer')
        except CommandError as exc:
            self.refused[REFUSAL_KINDS.index(exc.kind)] += 1
            self.last_refusal = f'{exc.kind}: {exc}'
            self.warn(exc.kind, f'refused effort command ({exc.kind}): {exc}; '
                      f'the torque stays as it was')
            self.push_status()
            return
        if self.lockstep and stamp_ns < self.sim.time_ns:
            self.stale += 1             # an answer to an older state
            return
        self.accepted += 1
        self.last_command = cmd
        if cmd.any_clipped:
            self.clipped_count += 1
            i = np.nonzero(cmd.clipped)[0]
            self.warn('clipped', 'clipped effort command to the torque '
                      'limits: ' + ', '.join(
                          f'{self.names[j]} {cmd.requested[j]:.3f} -> '
                          f'{cmd.tau[j]:.3f} N m' for j in i))
            self.push_status()
        if self.lockstep:
            self.step(cmd.tau, t0)
        else:
            self.rt_command_ns = self.sim.time_ns
            if self.said_timeout:
                self.get_logger().info('effort commands are back')
                self.said_timeout = False

    def step(self, tau, t0: float) -> None:
        """Lockstep: one publish period with ``tau`` held, then the state."""
        if self.diverged:
            return
        try:
            self.sim.advance(tau, self.period_steps)
        except NonFiniteStateError as exc:
            self.diverged = True
            self.get_logger().error(f'{exc}: holding the last finite state; '
                                    f'call ~/reset to go on')
            return
        self.publish_state(t0)
        self.waiting_since = self.last_publish_wall
        if self.said_waiting:
            self.get_logger().info('lockstep: commands are back, running')
            self.said_waiting = False

    def on_lockstep_watchdog(self) -> None:
        now = time.monotonic()
        if now - self.last_publish_wall >= self.params['lockstep.resend_period']:
            self.publish_state()        # same stamp: a late controller hears it
            if not self.said_waiting and now - self.waiting_since > 2.0:
                self.get_logger().info(
                    f'lockstep: waiting for the effort command for t = '
                    f'{self.sim.time:.3f} s (sim time stands still until a '
                    f'controller answers /joint_states)')
                self.said_waiting = True

    def on_realtime_tick(self) -> None:
        t0 = time.thread_time()
        if self.diverged:
            return
        rtf = self.params['realtime.real_time_factor']
        wall0, sim0 = self.rt_anchor
        target = sim0 + int((time.monotonic() - wall0) * rtf * 1e9)
        periods = (target - self.sim.time_ns) // self.period_ns
        if periods <= 0:
            return
        if periods > MAX_CATCH_UP:      # behind: overloaded or suspended
            self.warn('behind', f'realtime: {periods * self.period_ns * 1e-9:.3f}'
                      f' s behind the wall clock: the simulation runs slower '
                      f'than real time (see real_time_factor on /sim/status)')
            self.rt_anchor = (time.monotonic(), self.sim.time_ns)
            periods = 1
        timeout = self.params['realtime.command_timeout']
        for _ in range(periods):
            cmd = self.last_command
            fresh = (cmd is not None and self.rt_command_ns is not None
                     and self.sim.time_ns - self.rt_command_ns
                     <= timeout * 1e9)
            if cmd is not None and not fresh and not self.said_timeout:
                self.get_logger().warning(
                    f'no effort command for {timeout} s of sim time: applying '
                    f'zero torque until one arrives')
                self.said_timeout = True
            tau = cmd.tau if fresh else np.zeros(self.robot.n)
            try:
                self.sim.advance(tau, self.period_steps)
            except NonFiniteStateError as exc:
                self.diverged = True
                self.get_logger().error(f'{exc}: holding the last finite '
                                        f'state; call ~/reset to go on')
                return
        self.publish_state(t0)

    def on_target(self, msg: PointStamped) -> None:
        self.target = (ns_of(msg.header.stamp), msg.point)

    # -- reset ----------------------------------------------------------------
    def on_reset(self, req, resp):
        q = list(req.position) or self.initial[0]
        dq = list(req.velocity) or self.initial[1]
        try:
            self.sim.reset(q, dq, skip_steps=self.period_steps)
        except ValueError as exc:
            resp.success = False
            resp.message = (f'refused: {exc} ({self.robot.pattern} has '
                            f'{self.robot.n} joints; empty = initial state)')
            self.get_logger().warning(f'reset {resp.message}')
            return resp
        self.diverged = False
        self.resets += 1
        self.last_command = None
        if not self.lockstep:
            self.rt_command_ns = None
            self.rt_anchor = (time.monotonic(), self.sim.time_ns)
        resp.success = True
        resp.stamp = stamp_of(self.sim.time_ns)
        resp.message = (f'reset to q = {np.round(self.sim.q, 4).tolist()}, '
                        f'dq = {np.round(self.sim.dq, 4).tolist()} at t = '
                        f'{self.sim.time:.3f} s')
        self.get_logger().info(resp.message)
        self.publish_state()
        self.waiting_since = self.last_publish_wall
        return resp


def _close(node):
    node.loop.destroy_node()
    node.destroy_node()


def main(args=None):
    run_node('sim', SimNode, lambda node: spin_loop_and_rest(node.loop, node),
             _close, args)


if __name__ == '__main__':
    main()
