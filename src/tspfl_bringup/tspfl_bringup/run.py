"""The bringup's ROS side: wait for the nodes, request the plan (the
/plan_swing_up action: its progress shown as it plans, the goal cancelled
on a stop signal), summarise what the simulator publishes while the
controller executes it; ask /sim/push for the pushes (during balancing).
When the simulator publishes its true state (/sim/true_joint_states: an
imperfect robot), the motion is judged on it.

The summary is computed as the messages arrive
(:class:`tspfl_core.metrics.RunMetrics`, :class:`summary.TrackingError`):
the bringup keeps a bounded window of recent joint states, not the run, so
its memory does not grow with the run's length (``--record`` keeps every
sample, for its file).
"""

from __future__ import annotations

import sys
import time
from collections import deque

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from tspfl_msgs.msg import ControllerState, SimulatorStatus, SwingUpPlan
from tspfl_msgs.srv import ApplyPush

from tspfl_bringup.processes import StopSignals
from tspfl_bringup.summary import (MEASURED, TRUE, MeasurementError,
                                   PushRecovery, PushResult, RunSummary,
                                   StatePairs, TrackingError, apply_metrics)
from tspfl_core.goals import GoalSpec
from tspfl_core.metrics import RunMetrics
from tspfl_core.model import Robot
from tspfl_planner.plan_action import Goal, PlanGoal
from tspfl_planner.progress_display import ProgressDisplay
from tspfl_ros import qos
from tspfl_ros.robot_params import declare_robot
from tspfl_ros.spinning import LoopSpinner, loop_node
from tspfl_ros.stamps import ns_of, seconds_of

#: s of wall time between two looks at the executor's callbacks (the
#: action client, /plan) while waiting for the fast topics
REST_PERIOD = 0.02

#: joint states kept from before the start of tracking is known (the
#: controller reports it a few messages after that state was published)
EARLY_WINDOW = 4096


class ClosedLoopRun:

    def __init__(self, config, args, children, cfg, recorder=None,
                 stop=None):
        self.args, self.children = args, children
        self.recorder = recorder
        self.stop = stop if stop is not None else StopSignals()
        self.context = rclpy.Context()
        files = [config, *getattr(args, 'overlay_files', [])]
        rclpy.init(args=['--ros-args']
                   + sum((['--params-file', str(f)] for f in files), [])
                   + sum((['-p', p] for p in args.param), []),
                   context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node('bringup', context=self.context,
                         parameter_overrides=[Parameter('use_sim_time',
                                                        value=False)])
        self.robot = Robot(declare_robot(self.node))
        goal = {k.split('.', 1)[1]: v for k, v in
                _section(cfg, 'planner').items() if k.startswith('goal.')}
        self.goal = GoalSpec(**{k: v for k, v in goal.items()
                                if k in GoalSpec.__dataclass_fields__})
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.index = None      # the robot's joints in the message's order
        self.latest_state = None
        self.early = deque(maxlen=EARLY_WINDOW)   # (t, q, dq, effort)
        self.metrics = None    # RunMetrics, from the start of tracking
        self.tracking = None   # TrackingError, from the start of tracking
        self.recorded = [] if args.record else None   # every sample
        # the true state (an imperfect robot): matched to /joint_states by
        # stamp; the motion is judged on it when it was there at the start
        # of tracking (self.judged_on, decided then)
        self.pairs = StatePairs()
        self.early_pairs = deque(maxlen=EARLY_WINDOW)
        self.true_seen = False
        self.judged_on = None
        self.measurement = MeasurementError()
        self.status = None        # the latest /sim/status
        self.estimator = ''       # ControllerState.estimator
        self.push_specs = list(getattr(args, 'pushes', []))
        self.push_results = []    # PushResult, in time order
        self.recovery = None      # PushRecovery, from the start of tracking
        self.controller_seen = False
        self.t_start = None
        self.replans = 0
        self.tracking_reports = [0, 0]    # TRACKING states, of them plan_feedback
        self.replan_times = []  # sim time (s) when each re-plan was adopted
        self.attempts = 0
        self.last_plan_duration = None    # s, of the last plan on /plan
        self.end = None        # s of sim time: the end of the run
        self.limit = None      # s of sim time: --max-sim-time from the start
        self.resp = None
        self.call_time = 0.0
        self.wall_start = None
        # (a deep queue: lockstep runs faster than real time and this node
        # takes one message per spin)
        # The two fast topics on a node of their own, waited on by a wait set
        # built once (LoopSpinner: every queued message taken in one go, no
        # executor round trip per message); the rest on the executor.
        self.loop = loop_node('bringup_loop', context=self.context)
        self.loop.create_subscription(JointState, 'joint_states',
                                      self.on_joint_states,
                                      qos.reliable(10000))
        self.loop.create_subscription(ControllerState, 'controller_state',
                                      self.on_controller_state,
                                      qos.reliable(10000))
        self.loop.create_subscription(JointState, 'sim/true_joint_states',
                                      self.on_true_joint_states,
                                      qos.reliable(10000))
        self.hot = LoopSpinner(self.loop)
        self._next_rest = 0.0
        self.node.create_subscription(SwingUpPlan, 'plan', self.on_plan,
                                      qos.LATCHED)
        self.plan_goal = PlanGoal(self.node, 'plan_swing_up')
        self.node.create_subscription(SimulatorStatus, 'sim/status',
                                      self.on_status, qos.RELIABLE)
        self.push_client = self.node.create_client(ApplyPush, 'sim/push')
        self.pattern = self.robot.pattern

    # -- the run's figures, as the messages arrive ----------------------------------
    def on_joint_states(self, msg):
        if self.finished():
            return             # past the end of the run: not part of it
        self.latest_state = msg
        if self.index is None:
            names = list(msg.name)
            self.index = [names.index(n) for n in self.robot.joint_names]
        idx = self.index
        t = seconds_of(msg.header.stamp)
        t_ns = ns_of(msg.header.stamp)
        q = np.asarray(msg.position, float)[idx]
        dq = np.asarray(msg.velocity, float)[idx]
        eff = np.asarray(msg.effort, float)[idx]
        if self.recorded is not None:
            self.recorded.append((t, q, dq, eff))
        if self.true_seen:
            self.on_pair(self.pairs.add_measured(t_ns, q, dq, eff))
        if self.metrics is None:
            self.early.append((t, t_ns, q, dq, eff))
            return
        if self.judged_on == MEASURED:
            self.add_judged(t, t_ns, q, dq, eff)

    def on_true_joint_states(self, msg):
        if self.finished() or self.index is None:
            return
        self.true_seen = True
        idx = self.index
        q = np.asarray(msg.position, float)[idx]
        dq = np.asarray(msg.velocity, float)[idx]
        self.on_pair(self.pairs.add_true(ns_of(msg.header.stamp), q, dq))

    def on_pair(self, pair) -> None:
        """A measured and a true state of one stamp: the motion judged on
        the true one (with the motors' torque, from /joint_states)."""
        if pair is None:
            return
        if self.metrics is None:
            self.early_pairs.append(pair)
            return
        if self.judged_on != TRUE:
            return
        t_ns, qm, dqm, eff, qt, dqt = pair
        if t_ns * 1e-9 >= self.t_start - 1e-12:
            self.measurement.add(qm, dqm, qt, dqt)
        self.add_judged(t_ns * 1e-9, t_ns, qt, dqt, eff)

    def add_judged(self, t, t_ns, q, dq, eff) -> None:
        self.metrics.add(t, q, dq, eff)
        self.tracking.add_state(t_ns, q, dq)
        if t >= self.t_start - 1e-12:
            self.recovery.add(t - self.t_start, q)

    def on_status(self, msg):
        self.status = msg

    def start_metrics(self, t_start: float) -> None:
        """From the start of tracking on: the figures of the run, fed the
        joint states kept so far."""
        plan = self.resp.plan
        pts = plan.joint_trajectory.points
        duration = seconds_of(pts[-1].time_from_start) if pts else 0.0
        self.metrics = RunMetrics(self.robot, self.goal, t_start=t_start,
                                  plan_end=duration if duration > 0 else None)
        self.tracking = TrackingError(
            self.robot, plan.task_space_trajectory.task_space)
        self.recovery = PushRecovery(self.metrics.tolerance)
        imperfect = bool(self.status is not None and self.status.perturbations)
        self.judged_on = TRUE if (self.true_seen or imperfect) else MEASURED
        if self.judged_on == TRUE:
            early = list(self.early_pairs)
            self.early_pairs.clear()
            for pair in early:
                self.on_pair(pair)
        else:
            for t, t_ns, q, dq, eff in self.early:
                self.add_judged(t, t_ns, q, dq, eff)
        self.early.clear()
        self.early_pairs.clear()

    def on_controller_state(self, msg):
        self.controller_seen = True
        self.estimator = getattr(msg, 'estimator', '') or self.estimator
        t = seconds_of(msg.header.stamp)
        if msg.mode == ControllerState.MODE_TRACKING and self.t_start is None \
                and self.resp is not None and self.resp.success:
            self.t_start = t - seconds_of(msg.plan_time)
            self.wall_start = time.monotonic()
            self.start_metrics(self.t_start)
        if self.t_start is None:
            return
        if msg.replan_count > self.replans:
            self.replans = msg.replan_count
            self.replan_times.append(t)
            if self.args.duration <= 0 and self.last_plan_duration and \
                    self.end is not None:
                self.end = max(self.end, t + self.last_plan_duration
                               + self.args.hold)
        if msg.mode in (ControllerState.MODE_TRACKING,
                        ControllerState.MODE_HOLDING) and msg.y_desired:
            self.tracking.add_reference(ns_of(msg.header.stamp),
                                        msg.y_desired)
            if msg.mode == ControllerState.MODE_TRACKING:
                self.tracking_reports[0] += 1
                self.tracking_reports[1] += bool(msg.plan_feedback)
        self.attempts = max(self.attempts, msg.replan_attempts)

    def on_plan(self, msg):
        if msg.joint_trajectory.points:
            self.last_plan_duration = seconds_of(
                msg.joint_trajectory.points[-1].time_from_start)

    # -- waiting ----------------------------------------------------------------
    def check_children(self):
        for c in self.children:
            if not c.running():
                from tspfl_bringup.bringup import StartupError
                raise StartupError(f'{c.name} exited (code {c.popen.poll()})')

    def spin_until(self, done, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                from tspfl_bringup.bringup import StartupError
                raise StartupError(f'timed out after {timeout:.0f} s waiting '
                                   f'for {what}')
            self.stop.check()
            self.check_children()
            self.spin_once(0.05)

    def spin_once(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for the fast topics and take what came;
        every REST_PERIOD the executor's ready callbacks too."""
        now = time.monotonic()
        if now >= self._next_rest:
            self._next_rest = now + REST_PERIOD
            self.executor.spin_once(timeout_sec=0.0)
            self.hot.poll_waitables()
        self.hot.spin_once(int(1e9 * min(timeout, REST_PERIOD)))

    def execute(self) -> RunSummary:
        a = self.args
        names = list(self.robot.joint_names)
        for spec in self.push_specs:       # a joint of this robot, or refused
            spec.joint_name(names)
        self.spin_until(lambda: self.latest_state is not None,
                        a.startup_timeout, 'the simulator (/joint_states)')
        self.spin_until(lambda: self.controller_seen, a.startup_timeout,
                        'the controller (/controller_state)')
        self.spin_until(self.plan_goal.server_is_ready, a.startup_timeout,
                        'the planner (/plan_swing_up)')
        # what the simulated robot is like (/sim/status: its perturbations)
        self.spin_until(lambda: self.status is not None, a.startup_timeout,
                        'the simulator\'s status (/sim/status)')
        self.wait_for_recorder()
        req = Goal()
        state = self.latest_state
        idx = [list(state.name).index(n) for n in self.robot.joint_names]
        req.start_position = [state.position[i] for i in idx]
        req.start_velocity = [state.velocity[i] for i in idx]
        req.seed = int(a.seed)
        req.max_planning_time = float(a.max_planning_time)
        req.goal_level = int(a.goal_level)
        print(f'tspfl_bringup: requesting a plan (seed {a.seed}) from q = '
              f'{np.round(req.start_position, 3).tolist()} ...', flush=True)
        t0 = time.monotonic()
        self.resp = self.request_plan(req, a.timeout)
        self.call_time = time.monotonic() - t0
        resp = self.resp
        print(f'tspfl_bringup: planner answered after {self.call_time:.1f} s:'
              f' {resp.message}', flush=True)
        if not resp.success:
            return self.summary()
        self.spin_until(lambda: self.t_start is not None, 60.0,
                        'the controller to start tracking')
        plan_duration = seconds_of(
            resp.plan.joint_trajectory.points[-1].time_from_start)
        self.limit = self.t_start + a.max_sim_time
        self.end = self.t_start + (a.duration if a.duration > 0
                                   else plan_duration + a.hold)
        if self.push_specs:
            self.request_pushes(self.t_start + plan_duration)
        print(f'tspfl_bringup: tracking from t = {self.t_start:.3f} s; '
              f'running to t = {self.end:.3f} s of sim time', flush=True)
        self.spin_until(self.finished, a.timeout, 'the end of the run')
        if self.push_results:
            self.wait_for_status(self.end)
        self.wall_time = time.monotonic() - self.wall_start
        return self.summary()

    def request_pushes(self, plan_end: float) -> None:
        """Ask /sim/push for each --push, AFTER s after ``plan_end`` (s of
        sim time), and run at least AFTER_LAST_PUSH s past the last one's
        end."""
        from tspfl_bringup.bringup import AFTER_LAST_PUSH, StartupError
        names = list(self.robot.joint_names)
        self.spin_until(self.push_client.service_is_ready, 30.0,
                        'the simulator\'s /sim/push')
        results = []
        for spec in self.push_specs:
            joint = spec.joint_name(names)
            r = PushResult(joint=joint, torque=spec.torque,
                           duration=spec.duration, after_plan_end=spec.after)
            req = ApplyPush.Request()
            req.joint, req.torque, req.duration = joint, spec.torque, \
                spec.duration
            req.start_time = plan_end + spec.after
            req.shape = 'rectangle'
            future = self.push_client.call_async(req)
            try:
                self.spin_until(future.done, 30.0, 'the answer of /sim/push')
            except StartupError as exc:
                r.message = str(exc)
                results.append(r)
                continue
            answer = future.result()
            r.scheduled, r.message = bool(answer.success), answer.message
            if r.scheduled:
                r.time = answer.start_time - self.t_start
                self.recovery.add_push(r.time)
            print(f'tspfl_bringup: /sim/push: {answer.message}', flush=True)
            results.append(r)
        results.sort(key=lambda r: (r.time is None, r.time or 0.0))
        self.push_results = results
        ends = [self.t_start + r.time + r.duration for r in results
                if r.scheduled]
        if ends:
            end = max(ends) + AFTER_LAST_PUSH
            if end > self.end:
                self.end = end
                print(f'tspfl_bringup: running {AFTER_LAST_PUSH:g} s past '
                      f'the last push, to t = {self.end:.3f} s', flush=True)
            self.limit = max(self.limit, self.end)

    def wait_for_status(self, t: float, timeout: float = 5.0) -> None:
        """Until a /sim/status of sim time ``t`` or later (its push count
        then covers the run), at most ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while (self.status is None
               or seconds_of(self.status.header.stamp) < t) and \
                time.monotonic() < deadline:
            self.stop.check()
            self.spin_once(0.05)

    def finished(self) -> bool:
        """Whether the newest joint state is at the end of the run."""
        if self.end is None or self.latest_state is None:
            return False
        t = seconds_of(self.latest_state.header.stamp)
        return t >= min(self.end, self.limit)

    def request_plan(self, goal, timeout: float):
        """The action's result for ``goal``, its progress on stdout
        meanwhile. On an interrupt (Ctrl-C) or a timeout the goal is
        cancelled before the exception goes on."""
        display = ProgressDisplay(sys.stdout, prefix='tspfl_bringup: ')

        def spin_once():
            self.stop.check()
            self.check_children()
            self.spin_once(0.05)
        try:
            outcome = self.plan_goal.run(goal, spin_once, timeout=timeout,
                                         on_progress=display.update)
        except BaseException as exc:
            display.finish()
            planner = [c for c in self.children if c.name == 'planner']
            if planner and planner[0].running():
                print('tspfl_bringup: cancelling the plan request ...',
                      flush=True)
                done = self.plan_goal.cancel(
                    lambda: self.executor.spin_once(timeout_sec=0.05),
                    timeout=5.0)
                if done is not None:
                    print(f'tspfl_bringup: plan request {done.status_name}',
                          flush=True)
            if isinstance(exc, TimeoutError):
                from tspfl_bringup.bringup import StartupError
                raise StartupError(f'timed out after {timeout:.0f} s '
                                   f'waiting for the plan') from None
            raise
        display.finish()
        return outcome.result

    def wait_for_recorder(self, timeout: float = 20.0) -> None:
        """Until the recorder holds a /joint_states message: the simulator
        repeats its t = 0 state until the plan arrives, so the bag then
        has the run from its start (discovery can take seconds on a loaded
        machine, longer than the planner). On timeout the run goes on,
        said once."""
        rec = self.recorder
        if rec is None:
            return
        deadline = time.monotonic() + timeout
        while not rec.has_first_message('/joint_states'):
            if not rec.running() or time.monotonic() > deadline:
                print('tspfl_bringup: the recorder has no /joint_states yet: '
                      'the bag may miss the start of the run', flush=True)
                return
            self.stop.check()
            self.check_children()
            self.spin_once(0.05)

    # -- result -------------------------------------------------------------------
    def save_record(self, path) -> None:
        n = self.robot.n
        rows = self.recorded or []
        t = np.array([r[0] for r in rows], float)
        q, dq, eff = (np.array([r[k] for r in rows], float).reshape(-1, n)
                      for k in (1, 2, 3))
        np.savez(path, t=t, q=q, dq=dq, effort=eff,
                 joint_names=np.array(self.robot.joint_names),
                 t_start=np.nan if self.t_start is None else self.t_start)

    def summary(self) -> RunSummary:
        resp = self.resp
        s = RunSummary(pattern=self.pattern,
                       planned=bool(resp is not None and resp.success))
        if resp is not None:
            st = resp.plan.statistics
            s.plan_message = resp.message
            s.planning_time = float(st.planning_time)
            s.plan_call_time = self.call_time
            s.plan_goal_level = int(resp.goal_level_reached)
            s.goal_level_requested = int(resp.plan.goal_level_requested)
            if resp.plan.joint_trajectory.points:
                s.plan_duration = seconds_of(
                    resp.plan.joint_trajectory.points[-1].time_from_start)
        elif self.stop:
            s.plan_message = f'stopped by {self.stop.received} before the ' \
                             f'planner answered'
        else:
            s.plan_message = 'no answer from the planner'
        if self.args.record:
            self.save_record(self.args.record)
        s.torque_limits = self.robot.torque_limits.tolist()
        if not s.planned or self.metrics is None:
            return s
        apply_metrics(self.metrics, s)
        s.replans = self.replans
        if s.time_reached is not None:
            s.replans_before_reached = sum(
                1 for x in self.replan_times
                if x <= self.t_start + s.time_reached + 1e-9)
        s.replan_attempts = self.attempts
        if self.tracking_reports[0]:
            s.plan_feedback_share = (self.tracking_reports[1]
                                     / self.tracking_reports[0])
        s.task_coordinates = list(
            resp.plan.task_space_trajectory.coordinate_names)
        s.rms_task_error = self.tracking.value().tolist()
        s.judged_on = self.judged_on or MEASURED
        if self.status is not None:
            s.perturbations = self.status.perturbations
        s.estimator = self.estimator
        if self.measurement.samples:
            s.measured_samples = self.measurement.samples
            s.measured_position_rms = \
                self.measurement.position.value().tolist()
            s.measured_velocity_rms = \
                self.measurement.velocity.value().tolist()
        if self.push_results:
            s.pushes = self.push_results
            for k, r in enumerate(p for p in s.pushes if p.scheduled):
                for name, value in self.recovery.result(k).items():
                    setattr(r, name, value)
            if self.status is not None:
                s.pushes_applied = int(self.status.pushes_applied)
            s.upright_before_push = self.recovery.upright_since(0)
        wall = getattr(self, 'wall_time', None)
        if wall is None and self.wall_start is not None:
            wall = time.monotonic() - self.wall_start
        s.wall_time = float(wall or 0.0)
        s.real_time_factor = s.duration / s.wall_time if s.wall_time else 0.0
        return s

    def close(self):
        try:
            self.hot.close()
            self.loop.destroy_node()
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


def _section(cfg, name):
    from tspfl_bringup.bringup import _section as section
    return section(cfg, name)
