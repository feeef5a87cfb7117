"""The controller node: tracks a swing-up plan with task-space PFL over DDS.

Subscribes /joint_states and /plan (tspfl_msgs/SwingUpPlan, transient-local);
publishes /effort_command (sensor_msgs/JointState: name + effort of the
actuated joints, header.stamp = the stamp of the /joint_states message the
command answers), /controller_state (tspfl_msgs/ControllerState) and
/task_target (geometry_msgs/PointStamped: where the plan wants the task
point, for the simulator's markers). Services: ~/start and ~/stop
(std_srvs/Trigger). Calls /plan_swing_up to re-plan.

The control step runs in the /joint_states callback (no timer on the
critical path): in lockstep the simulator waits for exactly that answer.
That subscription sits on a small node of its own, ``controller_loop``,
waited on by a lean wait set in the same thread as this node's executor
(tspfl_ros.spinning), so the loop does not pay for the wait set of the
parameters, services, timers and the planner client; with
``serialized_io`` it takes the joint states serialized and publishes the
commands as bytes (tspfl_ros.joint_state_cdr: no Python message objects
per cycle; any other message is deserialized and checked as before). The
law is
``tspfl_core.tracking.tracking_control``: task-space PFL with PD on y
(or the plan's own feedback gains), null-space PD toward the plan's
actuated joints (Theorem 2), the plan's torque as feed-forward, clipped to
the limits; run as ``tracking.TrackingLaw`` (compiled for the plans' task
spaces), the class the planner's closed-loop check runs too. A plan whose
gains act on the joint torques (FEEDBACK_JOINT_TORQUE: plans refined to the
upright, where the task Jacobian loses rank) is tracked with
``balance.TorqueFeedbackLaw`` instead: tau = tau_d - K_k (x - x_d).
Which law runs when is ``balance.PlanLaws``.

Modes (ControllerState.MODE_*):
- IDLE: no plan (or ~/stop): no commands are sent, so in lockstep sim time
  stands still until a plan arrives; in realtime the simulator's command
  timeout applies zero torque.
- TRACKING: a plan is tracked; it starts at the stamp of the latest joint
  state when it arrives (time-shifted to now) or on ~/start.
- HOLDING: the plan has ended; its last pose is held at rest with the same
  law (and feed-forward of the last planned torque).
- BALANCING: a plan that carries a hold gain (one that ends at the upright
  at rest) has ended; the upright is held with that gain indefinitely
  (``balance.HoldLaw``: tau = -K [q - hold_position; q'], clipped, passive
  torque exactly 0). If the state leaves the hold's region the controller
  says so and goes to SAFE_ZERO ('left the hold region'), after requesting
  a re-plan where re-planning is on.
- SAFE_ZERO: zero torque because the joint states are stale (none for
  ``joint_state_timeout`` s of wall time), not finite or malformed, the law
  is undefined there, or Jbar stayed rank-degenerate for longer than
  ``safety.rank_grace``; said once, left as soon as the cause is gone.

Re-planning: when the tracking error or the share of saturated cycles
passes its threshold (``replan.*``), the controller requests a plan from the
actual state with ``call_async`` (the control loop never waits on it),
keeps tracking meanwhile, and switches to the new plan when the answer
arrives. With ``replan.hold_simulation`` (lockstep only) it withholds the
answer to the state it planned from until the plan arrives, so planning
takes no sim time and the run stays deterministic.
"""

from __future__ import annotations

import math
import time
from typing import Optional

import numpy as np
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from tspfl_msgs.msg import ControllerState, SwingUpPlan
from tspfl_msgs.srv import PlanSwingUp

from tspfl_core.balance import (BALANCING as PHASE_BALANCING,
                                      LEFT_REGION, TRACKING as PHASE_TRACKING,
                                      PlanLaws)
from tspfl_ros.messages import (FEEDBACK_JOINT_TORQUE, PlanError,
                                        plan_key, reference_from_msg)
from tspfl_controller.supervision import (RankWatch, ReplanMonitor,
                                          ReplanSettings, target_point)
from tspfl_core.task_space import PointPolar, make_task_space
from tspfl_core.tracking import TrackingGains
from tspfl_ros.joint_state_cdr import JointStateReader, JointStateWriter
from tspfl_core.model import Robot
from tspfl_ros.robot_params import declare_robot
from tspfl_ros.spinning import (loop_node, run_node, serialized_codecs,
                                spin_loop_and_rest, subscribe_loop)

_G = TrackingGains()
_R = ReplanSettings()

#: name -> (default, description with units); typed from the default
PARAMETERS = {
    'control_period': (0.002, 's of sim time: the law is recomputed when '
                              'the joint-state stamp advanced this much; '
                              'states in between are answered with the held '
                              'command'),
    'auto_start': (True, 'start tracking a plan as soon as it arrives on '
                         '/plan (else wait for ~/start)'),
    'joint_state_timeout': (0.5, 's of wall time without /joint_states '
                                 'after which the controller commands zero '
                                 'torque'),
    'state_period': (0.01, 's of sim time between /controller_state '
                           'messages (0 = every control cycle); a change of '
                           'mode is always published'),
    'target_period': (0.04, 's of sim time between /task_target messages '
                            '(0 = none)'),
    'gains.kp': ([float(_G.kp)], '1/s^2, PD on the task coordinates y: one '
                                 'value or one per coordinate'),
    'gains.kd': ([float(_G.kd)], '1/s, PD on y: one or one per coordinate'),
    'gains.kp_joint': (_G.kp_joint, '1/s^2, null-space PD toward the '
                                    "plan's actuated joints (Theorem 2)"),
    'gains.kd_joint': (_G.kd_joint, '1/s, null-space PD toward the '
                                    "plan's actuated joints"),
    'gains.feedforward': (_G.feedforward, "add the plan's torque as "
                                          'feed-forward'),
    'gains.plan_feedback': (_G.plan_feedback, "along a plan that carries "
                            'feedback gains (a time-varying LQR the planner '
                            'designed), use them for v instead of PD on y'),
    'gains.damping': (_G.damping, 'lambda of the damped pseudo-inverse of '
                                  'Jbar near rank loss (units of Jbar)'),
    'gains.rank_threshold': (_G.rank_threshold, 'units of Jbar: '
                                                'sigma_min(Jbar) below this '
                                                'counts as rank loss'),
    'safety.rank_grace': (0.1, 's of sim time (and as many control cycles) '
                               'Jbar may stay rank-degenerate (damped law) '
                               'before zero torque'),
    'replan.enabled': (_R.enabled, 're-plan from the actual state when '
                                   'tracking fails'),
    'replan.error_threshold': (list(map(float, _R.error_threshold)),
                               'per task coordinate (rad, m): re-plan when '
                               '|y_d - y| stays above it for '
                               'replan.error_duration; one value or one per '
                               'coordinate; 0 = never'),
    'replan.error_duration': (_R.error_duration, 's of sim time the error '
                                                 'must stay above its '
                                                 'threshold'),
    'replan.saturation_fraction': (_R.saturation_fraction,
                                   'share of the control cycles within '
                                   'replan.window with a clipped torque that '
                                   'triggers a re-plan, in [0, 1] (> 1: '
                                   'never)'),
    'replan.window': (_R.window, 's of sim time over which saturation is '
                                 'counted'),
    'replan.min_interval': (_R.min_interval, 's of sim time between two '
                                             're-plan requests'),
    'replan.max_attempts': (_R.max_attempts, 're-plan requests at most per '
                                             'controller run'),
    'replan.max_planning_time': (20.0, 's, max_planning_time of a re-plan '
                                       'request (0 = planner default)'),
    'replan.goal_level': (0, "goal level of a re-plan (0 = the current "
                             "plan's)"),
    'replan.hold_simulation': (False, 'lockstep only: withhold the answer '
                                      'to the state a re-plan starts from '
                                      'until the plan arrives (planning '
                                      'takes no sim time); never in '
                                      'realtime'),
    'replan.timeout': (120.0, 's of wall time to wait for a re-plan '
                              'answer'),
    'replan.service': ('/plan_swing_up', 'name of the planning service'),
    'serialized_io': (True, 'take /joint_states and publish /effort_command '
                            'serialized (rclpy raw subscription, publish of '
                            'bytes: the same messages, no Python message '
                            'objects per cycle); false = plain messages'),
}


IDLE, TRACKING, HOLDING, SAFE, BALANCING = (ControllerState.MODE_IDLE,
                                            ControllerState.MODE_TRACKING,
                                            ControllerState.MODE_HOLDING,
                                            ControllerState.MODE_SAFE_ZERO,
                                            ControllerState.MODE_BALANCING)
MODE_NAMES = {IDLE: 'idle', TRACKING: 'tracking', HOLDING: 'holding',
              SAFE: 'safe zero', BALANCING: 'balancing'}


def ns_of(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ActivePlan:
    def __init__(self, tracked, start_ns: Optional[int], robot,
                 gains: TrackingGains):
        self.tracked = tracked
        self.traj = tracked.trajectory
        self.task = make_task_space(tracked.task)
        # the law along the plan (TrackingLaw, compiled if it can, or
        # joint-torque feedback) and the hold after it (balance.PlanLaws)
        self.laws = PlanLaws(robot, tracked, gains)
        self.law = self.laws.law
        self.start_ns = start_ns        # None: at the next joint state
        self.radius_task = (PointPolar(self.task.point, ('radius',))
                            if isinstance(self.task, PointPolar)
                            and 'radius' not in self.task.coords else None)


class ControllerNode(Node):

    def __init__(self):
        super().__init__('controller')
        self.robot = Robot(declare_robot(self))
        p = {name: self.declare_parameter(
            name, default, ParameterDescriptor(description=description)).value
            for name, (default, description) in PARAMETERS.items()}
        self.params = p
        for name in ('control_period', 'joint_state_timeout', 'replan.timeout'):
            if not (math.isfinite(p[name]) and p[name] > 0):
                raise ValueError(f'{name}: must be > 0, got {p[name]}')
        for name in ('target_period', 'state_period', 'safety.rank_grace',
                     'replan.max_planning_time', 'gains.damping'):
            if not (math.isfinite(p[name]) and p[name] >= 0):
                raise ValueError(f'{name}: must be >= 0, got {p[name]}')

        def gain(name):
            v = [float(x) for x in p[name]]
            if not v or not all(math.isfinite(x) and x >= 0 for x in v):
                raise ValueError(f'{name}: need finite values >= 0, got {v}')
            return v[0] if len(v) == 1 else tuple(v)
        self.gains = TrackingGains(
            kp=gain('gains.kp'), kd=gain('gains.kd'),
            kp_joint=float(p['gains.kp_joint']),
            kd_joint=float(p['gains.kd_joint']),
            feedforward=bool(p['gains.feedforward']),
            plan_feedback=bool(p['gains.plan_feedback']),
            damping=float(p['gains.damping']),
            rank_threshold=float(p['gains.rank_threshold']))
        self.replan_settings = ReplanSettings(
            enabled=p['replan.enabled'],
            error_threshold=tuple(p['replan.error_threshold']),
            saturation_fraction=p['replan.saturation_fraction'],
            error_duration=p['replan.error_duration'],
            window=p['replan.window'], min_interval=p['replan.min_interval'],
            max_attempts=p['replan.max_attempts']).validate()
        self.monitor = ReplanMonitor(self.replan_settings)
        self.period_ns = int(round(p['control_period'] * 1e9))
        self.rank = RankWatch(self.gains.rank_threshold, p['safety.rank_grace'],
                              min_cycles=round(p['safety.rank_grace']
                                               / p['control_period']))

        self.A = self.robot.actuated
        self.names = list(self.robot.joint_names)
        self.act_names = [self.names[i] for i in self.A]
        self.index = None                   # incoming joint order -> ours
        self.index_names = None
        self.identity = False               # incoming order is ours
        self.plan: Optional[ActivePlan] = None
        self.last_plan_msg = None
        self.seen_plans = set()
        self.mode = IDLE
        self.status = 'waiting for a plan on /plan'
        self.safe_reason: Optional[str] = None
        self.stale = False
        self.rx_wall = None                 # monotonic time of the last state
        self.latest = None                  # (stamp ns, q, dq)
        self.answered_ns = -1               # stamp of the last answered state
        self.law_ns = None                  # stamp of the last law evaluation
        self.command = np.zeros(self.robot.n)
        self.out = None                     # last TrackingOutput
        self.ref = None
        self.replans = 0
        self.pending = None                 # dict: future, stamp, wall
        self.held = None                    # state withheld during a re-plan
        self.next_state_ns = 0
        self.state_mode = None              # mode of the last state published
        self.state_stamp = None             # its stamp
        self.next_target_ns = 0
        self.said_no_planner = False
        self.refusal: Optional[str] = None  # why the last plan was refused

        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                              reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.cmd_pub = self.create_publisher(JointState, 'effort_command',
                                             reliable)
        self.state_pub = self.create_publisher(ControllerState,
                                               'controller_state', reliable)
        self.target_pub = self.create_publisher(PointStamped, 'task_target',
                                                reliable)
        # /joint_states in and /effort_command out as serialized messages
        # (tspfl_ros.joint_state_cdr), unless rclpy does not read or write
        # them so
        n = self.robot.n
        self.state_reader, self.cmd_writer = serialized_codecs(
            self, p['serialized_io'], JointStateReader(self.names, n, n, n),
            JointStateWriter(self.act_names, effort=len(self.A)))
        # the loop's callback on a small node of its own (tspfl_ros.spinning)
        self.loop = loop_node('controller_loop')
        subscribe_loop(self.loop, JointState, 'joint_states', reliable,
                       self.state_reader, self.on_joint_states_raw,
                       self.on_joint_states)
        self.create_subscription(SwingUpPlan, 'plan', self.on_plan, latched)
        self.planner = self.create_client(PlanSwingUp, p['replan.service'])
        self.create_service(Trigger, '~/start', self.on_start)
        self.create_service(Trigger, '~/stop', self.on_stop)
        self.create_timer(0.05, self.on_watchdog,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # messages built once and refilled per cycle (rclpy copies a message
        # into its own buffer on publish, so reusing one is safe)
        self.cmd_msg = JointState()
        self.cmd_msg.name = self.act_names
        self.cmd_stamp = self.cmd_msg.header.stamp
        self.state_msg = ControllerState()
        self.state_msg.joint_names = self.names
        self.state_msg.rank_threshold = float(self.gains.rank_threshold)
        self.state_stamp_msg = self.state_msg.header.stamp
        self.state_plan = None              # plan whose names are in state_msg
        self.state_period_ns = int(p['state_period'] * 1e9)
        self.target_period_ns = int(p['target_period'] * 1e9)
        self.target_msg = PointStamped()
        self.target_msg.header.frame_id = 'base_link'
        # the actuated joints as a slice when they are the last ones (the
        # usual P..PA..A pattern): a view instead of a gather per cycle
        m = self.robot.passive.size
        self.act_slice = (slice(m, None) if self.robot.passive_leading
                          else self.A)
        self.get_logger().info(
            f'controller for {self.robot.pattern}: waiting for a plan on '
            f'/plan (gains kp={self.gains.kp}, kd={self.gains.kd}, '
            f'kp_joint={self.gains.kp_joint}, kd_joint={self.gains.kd_joint}, '
            f'feedforward={self.gains.feedforward})')

    # -- input ----------------------------------------------------------------
    def parse_state(self, msg: JointState):
        """(q, dq) in our joint order, or raises ValueError saying why."""
        names = msg.name
        if names != self.index_names:
            missing = [n for n in self.names if n not in names]
            if missing:
                raise ValueError(f'joint_states lacks joint(s) {missing}')
            self.index = np.array([names.index(n) for n in self.names])
            self.index_names = list(names)
            self.identity = bool(np.array_equal(self.index,
                                                np.arange(len(names))))
        if len(msg.position) != len(names) or len(msg.velocity) != len(names):
            raise ValueError(f'joint_states has {len(names)} names, '
                             f'{len(msg.position)} positions and '
                             f'{len(msg.velocity)} velocities')
        if self.identity:                   # the simulator's own order
            return np.array(msg.position), np.array(msg.velocity)
        q = np.asarray(msg.position)[self.index]
        dq = np.asarray(msg.velocity)[self.index]
        return q, dq

    def on_joint_states_raw(self, raw: bytes) -> None:
        """A serialized joint state: the simulator's own (our joints, in our
        order, a position and velocity each) read here, anything else
        deserialized and parsed in full."""
        got = self.state_reader.read(raw)
        if got is None:
            self.on_joint_states(deserialize_message(raw, JointState))
        else:
            self.joint_state(got[0], None, got[1], got[2])

    def on_joint_states(self, msg: JointState) -> None:
        self.joint_state(ns_of(msg.header.stamp), msg)

    def joint_state(self, stamp: int, msg: Optional[JointState], q=None,
                    dq=None) -> None:
        """The state at ``stamp``: from ``msg``, or (q, dq) already read."""
        self.rx_wall = time.monotonic()
        self.stale = False
        if stamp == self.answered_ns:
            if self.mode != IDLE:
                self.publish_command(stamp)     # a resend: same answer
            return
        if stamp < self.answered_ns:
            return
        if msg is not None:
            try:
                q, dq = self.parse_state(msg)
            except ValueError as exc:
                self.latest = None
                self.go_safe('malformed joint state', str(exc), stamp)
                return
        self.latest = (stamp, q, dq)
        if self.held is not None:
            self.held = self.latest             # still planning: keep waiting
            return
        self.control(stamp, q, dq)

    def on_plan(self, msg: SwingUpPlan) -> None:
        key = plan_key(msg)
        if key in self.seen_plans:
            return
        if self.pending is not None:
            return      # the re-plan's own answer comes with the response
        self.seen_plans.add(key)
        self.last_plan_msg = msg
        if self.params['auto_start']:
            self.adopt(msg, 'received on /plan')
        else:
            self.get_logger().info('plan received on /plan: call ~/start to '
                                   'track it')

    # -- plans ----------------------------------------------------------------
    def adopt(self, msg, source: str) -> bool:
        try:
            tracked = reference_from_msg(self.robot, msg)
            kp = np.atleast_1d(self.gains.kp)
            if kp.size not in (1, len(tracked.coordinate_names)) or \
                    np.atleast_1d(self.gains.kd).size not in (
                        1, len(tracked.coordinate_names)):
                raise PlanError(f'gains.kp/kd: need 1 or '
                                f'{len(tracked.coordinate_names)} values for '
                                f'{tracked.task}')
            start = self.latest[0] if self.latest is not None else None
            active = ActivePlan(tracked, start, self.robot, self.gains)
        except (PlanError, ValueError) as exc:
            self.refusal = f'refused a plan ({source}): {exc}'
            self.get_logger().error(self.refusal)
            if self.plan is None:       # idle: say why in /controller_state
                self.status = self.refusal
                if self.latest is not None:
                    self.publish_state(self.latest[0], self.latest[1],
                                       self.latest[2], 0.0)
            return False
        self.refusal = None
        self.plan = active
        self.law_ns = None
        self.monitor.restart_window()
        self.rank.reset()
        self.mode = TRACKING
        self.status = f'tracking a {tracked.duration:.2f} s plan ({source})'
        traj = tracked.trajectory
        joint_torque = tracked.feedback_kind == FEEDBACK_JOINT_TORQUE
        with_gains = (traj.feedback_gains is not None
                      and (self.gains.plan_feedback or joint_torque))
        fb = ("the plan's joint-torque feedback gains (time-varying LQR)"
              if joint_torque else
              "the plan's feedback gains (time-varying LQR)" if with_gains
              else 'PD on y')
        if tracked.hold is not None:
            fb += (', then balancing with its hold gain (region '
                   f'{tracked.hold.region:g})')
        periods = [('feedback gains', traj.feedback_period)] if with_gains \
            else []
        if tracked.hold is not None:
            periods.append(('hold gain', tracked.hold.period))
        for what, period in periods:
            if abs(period * 1e9 - self.period_ns) > 1.0:
                self.get_logger().warning(
                    f"the plan's {what} were designed for a "
                    f'{period * 1e3:g} ms control period, this '
                    f'controller runs at {self.period_ns * 1e-6:g} ms: using '
                    f'them anyway (each held for its own period); set the '
                    f"planner's verify.control_period to match")
        self.get_logger().info(
            f'{self.status}: seed {tracked.seed}, goal level '
            f'{tracked.goal_level}, task {tracked.task}, feedback: {fb}, '
            f'from t = {(start or 0) * 1e-9:.3f} s')
        # answer the state that is waiting (lockstep: the simulator stands
        # still until then)
        if self.latest is not None and self.latest[0] > self.answered_ns \
                and self.held is None:
            self.control(*self.latest)
        return True

    def on_start(self, req, resp):
        if self.last_plan_msg is None and self.plan is None:
            resp.success, resp.message = False, 'no plan received yet'
            return resp
        msg = self.last_plan_msg
        resp.success = self.adopt(msg, 'started by ~/start')
        resp.message = self.status if resp.success else self.refusal
        return resp

    def on_stop(self, req, resp):
        self.plan = None
        self.mode = IDLE
        self.status = 'stopped by ~/stop'
        self.command = np.zeros(self.robot.n)
        if self.latest is not None:
            self.publish_command(self.latest[0])    # one zero command
        resp.success, resp.message = True, self.status
        self.get_logger().info(self.status)
        return resp

    # -- the control step -------------------------------------------------------
    def control(self, stamp: int, q, dq) -> None:
        plan = self.plan
        if plan is None:                # idle: no answer
            self.publish_state(stamp, q, dq, 0.0)
            return
        t0 = time.thread_time()
        if plan.start_ns is None:
            plan.start_ns = stamp
        if self.law_ns is not None and stamp - self.law_ns < self.period_ns \
                and stamp > self.law_ns and self.safe_reason is None:
            self.publish_command(stamp)     # between control periods: hold
            return
        self.law_ns = stamp
        t_plan = (stamp - plan.start_ns) * 1e-9
        reason = None
        out = None
        if not (math.isfinite(q.sum()) and math.isfinite(dq.sum())):
            reason = ('non-finite joint state', f'q = {q.tolist()}, '
                      f'dq = {dq.tolist()}')
        else:
            try:
                step = plan.laws.step(t_plan, q, dq)
            except ValueError as exc:
                reason = ('the law is undefined here', str(exc))
            else:
                out, phase = step.out, step.phase
                if step.ref is not None:
                    self.ref = step.ref
                if phase == LEFT_REGION:
                    reason = self.left_hold_region(plan, stamp, q, dq, step)
                # (a finite sum proves every entry finite: the cheap test)
                elif not math.isfinite(sum(out.tau.tolist())) and \
                        not np.isfinite(out.tau).all():
                    reason = ('non-finite torque', f'{out.tau.tolist()}')
                elif self.rank.degenerate(stamp * 1e-9, out.sigma_min):
                    reason = ('rank-degenerate Jbar',
                              f'sigma_min {out.sigma_min:.2e} < '
                              f'{self.rank.threshold:.0e} for more than '
                              f'{self.rank.grace:g} s')
        self.out = out
        if reason is not None:
            self.go_safe(*reason, stamp, q, dq, t0)
            return
        if self.safe_reason is not None:
            self.get_logger().info(f'recovered from "{self.safe_reason}": '
                                   f'torque on again')
            self.safe_reason = None
        mode = (TRACKING if phase == PHASE_TRACKING else
                BALANCING if phase == PHASE_BALANCING else HOLDING)
        if mode != self.mode:
            self.mode = mode
            end = plan.start_ns * 1e-9 + plan.traj.duration
            if mode == TRACKING:
                self.status = f'tracking the plan (re-plans: {self.replans})'
            elif mode == BALANCING:
                hold = plan.tracked.hold
                self.status = (f'balancing at the upright with the plan\'s '
                               f'hold gain since t = {end:.3f} s (region '
                               f'{hold.region:g} rad, rad/s; re-plans: '
                               f'{self.replans})')
            else:
                self.status = (f'holding the last target of the plan since '
                               f't = {end:.3f} s (re-plans: {self.replans})')
            if mode != TRACKING:
                self.get_logger().info(self.status)
        self.command = out.tau
        self.publish_command(stamp)         # first: the simulator waits for it
        compute = time.thread_time() - t0
        self.publish_state(stamp, q, dq, compute, t_plan)
        self.supervise(stamp, q, dq, out, balancing=mode == BALANCING)

    def left_hold_region(self, plan, stamp, q, dq, step):
        """The chain left the hold's region (latched until another plan):
        the reason for zero torque, after asking for a re-plan where
        re-planning is on."""
        hold = plan.tracked.hold
        left = plan.start_ns * 1e-9 + plan.laws.left_at
        detail = (f'at t = {left:.3f} s the deviation from the held upright '
                  f'was {plan.laws.left_deviation:.3g} > the region '
                  f'{hold.region:g} (rad, rad/s)')
        if step.out is not None and self.pending is None and \
                self.replan_settings.enabled:
            why = self.monitor.request(stamp * 1e-9, LEFT_REGION)
            if why is not None:
                self.request_replan(stamp, q, dq, f'{why}: {detail}')
        if self.pending is not None:
            detail += '; re-planning'
        return LEFT_REGION, detail

    def go_safe(self, kind: str, detail: str, stamp: int, q=None, dq=None,
                t0=None) -> None:
        """Zero torque because of ``kind`` (said once per kind, not every
        cycle); ``detail`` goes to the status."""
        if self.safe_reason != kind:
            self.get_logger().warning(f'zero torque: {kind}: {detail}')
        self.safe_reason = kind
        self.status = f'zero torque: {kind}: {detail}'
        if self.mode != IDLE:
            self.mode = SAFE
            self.command = np.zeros(self.robot.n)
            self.publish_command(stamp)
        if q is None:                   # unreadable: no feedback to report
            q = dq = np.zeros(0)
            self.out = None
        self.publish_state(stamp, q, dq,
                           time.thread_time() - t0 if t0 else 0.0)

    def publish_command(self, stamp: int) -> None:
        w = self.cmd_writer
        if w is not None:
            w.effort[:] = self.command[self.act_slice]
            self.cmd_pub.publish(w.pack(stamp))
        else:
            m = self.cmd_msg
            st = self.cmd_stamp
            st.sec, st.nanosec = divmod(stamp, 1_000_000_000)
            m.effort = self.command[self.act_slice].tolist()
            self.cmd_pub.publish(m)
        self.answered_ns = max(self.answered_ns, stamp)

    def publish_state(self, stamp, q, dq, compute, t_plan=0.0) -> None:
        """/controller_state every state_period of sim time, on a change of
        mode, and for a state seen again (lockstep: the simulator waits and
        resends it, e.g. while idle)."""
        if stamp < self.next_state_ns and self.mode == self.state_mode \
                and stamp != self.state_stamp:
            return
        self.next_state_ns = stamp + self.state_period_ns
        self.state_mode = self.mode
        self.state_stamp = stamp
        s = self.state_msg                  # built once: every field set here
        st = self.state_stamp_msg
        st.sec, st.nanosec = divmod(stamp, 1_000_000_000)
        s.mode = self.mode
        s.status = self.status
        s.replan_count = self.replans
        s.replan_attempts = self.monitor.attempts
        s.replan_pending = self.pending is not None
        s.compute_time = float(compute)
        s.position = q.tolist()
        s.velocity = dq.tolist()
        n = self.robot.n
        s.effort = self.command.tolist()
        plan, out, ref = self.plan, self.out, self.ref
        if plan is not self.state_plan:
            self.state_plan = plan
            s.task_coordinate_names = (list(plan.tracked.coordinate_names)
                                       if plan is not None else [])
            s.task_coordinate_units = (list(plan.tracked.coordinate_units)
                                       if plan is not None else [])
        t_ns = max(int(round(t_plan * 1e9)), 0) if plan is not None else 0
        s.plan_time.sec, s.plan_time.nanosec = divmod(t_ns, 1_000_000_000)
        if out is not None and ref is not None:
            s.y_desired = ref.y.tolist()
            s.y_desired_dot = ref.dy.tolist()
            s.y_desired_ddot = ref.ddy.tolist()
            s.y = out.y.tolist()
            s.y_dot = out.dy.tolist()
            s.y_error = out.error.tolist()
            s.y_dot_error = (ref.dy - out.dy).tolist()
            s.v = out.v.tolist()
            s.plan_feedback = out.plan_feedback
            s.effort_requested = out.tau_unclipped.tolist()
            s.saturated = out.saturated.tolist()
            s.rank_margin = float(out.sigma_min)
        else:
            s.y_desired = s.y_desired_dot = s.y_desired_ddot = []
            s.y = s.y_dot = s.y_error = s.y_dot_error = s.v = []
            s.plan_feedback = False
            s.effort_requested = [0.0] * n
            s.saturated = [False] * n
            s.rank_margin = 0.0
        self.state_pub.publish(s)

    # -- re-planning and the target -------------------------------------------
    def supervise(self, stamp, q, dq, out, balancing=False) -> None:
        plan = self.plan
        if self.target_period_ns > 0 and stamp >= self.next_target_ns:
            self.next_target_ns = stamp + self.target_period_ns
            r_now = (float(plan.radius_task.compute(self.robot, q, dq).y[0])
                     if plan.radius_task is not None else 0.0)
            pt = target_point(plan.task, self.ref.y, r_now)
            if pt is not None:
                m = self.target_msg
                m.header.stamp.sec, m.header.stamp.nanosec = divmod(
                    stamp, 1_000_000_000)
                m.point.x, m.point.y, m.point.z = pt
                self.target_pub.publish(m)
        # (re-planning off: the monitor would only keep its history;
        # balancing: the hold's region decides instead)
        if self.pending is not None or not self.replan_settings.enabled \
                or balancing:
            return
        reason = self.monitor.update(stamp * 1e-9, out.error,
                                     bool(np.any(out.saturated)))
        if reason is not None:
            self.request_replan(stamp, q, dq, reason)

    def request_replan(self, stamp, q, dq, reason) -> None:
        if not self.planner.service_is_ready():
            if not self.said_no_planner:
                self.get_logger().warning(
                    f'would re-plan ({reason}) but '
                    f'{self.params["replan.service"]} is not available')
                self.said_no_planner = True
            return
        tracked = self.plan.tracked
        req = PlanSwingUp.Request()
        req.start_position = q.tolist()
        req.start_velocity = dq.tolist()
        req.max_planning_time = float(self.params['replan.max_planning_time'])
        req.seed = int(tracked.seed + 1000 * self.monitor.attempts)
        req.goal_level = int(self.params['replan.goal_level']
                             or tracked.goal_level)
        future = self.planner.call_async(req)
        self.pending = dict(future=future, stamp=stamp, wall=time.monotonic(),
                            reason=reason)
        if self.params['replan.hold_simulation']:
            self.held = self.latest
        self.get_logger().info(
            f're-planning (attempt {self.monitor.attempts} of '
            f'{self.replan_settings.max_attempts}) at t = {stamp * 1e-9:.3f} s:'
            f' {reason}')
        future.add_done_callback(self.on_replan_done)

    def on_replan_done(self, future) -> None:
        if self.pending is None or future is not self.pending['future']:
            return
        took = time.monotonic() - self.pending['wall']
        self.pending = None
        try:
            resp = future.result()
        except Exception as exc:  # a failed call: say so, keep going
            resp = None
            self.get_logger().warning(f're-plan call failed: {exc!r}')
        held, self.held = self.held, None
        if resp is not None and resp.success:
            self.replans += 1
            self.seen_plans.add(plan_key(resp.plan))
            self.last_plan_msg = resp.plan
            self.get_logger().info(f're-plan {self.replans} arrived after '
                                   f'{took:.2f} s (wall)')
            if held is not None:
                self.latest = held
            self.adopt(resp.plan, f're-plan {self.replans}')
        elif resp is not None:
            self.get_logger().warning(
                f're-plan failed after {took:.2f} s: {resp.message}; keeping '
                f'the current plan')
        if held is not None and self.answered_ns < held[0]:
            self.control(*held)

    def on_watchdog(self) -> None:
        now = time.monotonic()
        if self.pending is not None and \
                now - self.pending['wall'] > self.params['replan.timeout']:
            self.get_logger().warning('re-plan: no answer in time; keeping '
                                      'the current plan')
            self.pending = None
            held, self.held = self.held, None
            if held is not None:
                self.control(*held)
        if self.rx_wall is None or self.held is not None:
            return
        if now - self.rx_wall > self.params['joint_state_timeout']:
            self.stale = True
            if self.mode != IDLE and self.latest is not None:
                stamp, q, dq = self.latest
                self.go_safe('stale joint states', f'none for '
                             f'{now - self.rx_wall:.2f} s (timeout '
                             f'{self.params["joint_state_timeout"]:g} s)',
                             stamp, q, dq)


def _close(node):
    node.loop.destroy_node()
    node.destroy_node()


def main(args=None):
    run_node('controller', ControllerNode, lambda node: spin_loop_and_rest(node.loop, node),
             _close, args)


if __name__ == '__main__':
    main()
