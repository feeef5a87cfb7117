"""The controller's state machine (no rclpy, no DDS).

:class:`ControllerCore` holds everything the controller decides: the mode
(``MODE_*``, the values of tspfl_msgs/ControllerState), the plan it tracks,
the control-period hold, the answer to a resent joint state, the finite
checks, the rank-loss grace, the end of a plan (HOLDING or BALANCING),
the watchdogs (stale joint states, an unanswered re-plan), re-plan
requests and their answers, plan adoption and refusal, and a restarted
simulator. The node feeds it what arrives (a joint state, a plan, a
service call, a timer tick, a re-plan answer) and carries out what each
call returns: an :class:`Output` with the commands to publish, the state
reports, the task target, a re-plan to request and the lines to log. Wall
time comes in as an argument (``now``, monotonic s), never read here, so
every timeout is tested by passing the time (the one clock read here is
the thread's CPU time a control step took, for its report).

Modes:

- IDLE: no plan (or ~/stop): no commands are sent, so in lockstep sim time
  stands still until a plan arrives; in realtime the simulator's command
  timeout applies zero torque.
- TRACKING: a plan is tracked; it starts at the stamp of the latest joint
  state when it is adopted (time-shifted to now) or on ~/start.
- HOLDING: the plan has ended; its last pose is held at rest with the same
  law (and feed-forward of the last planned torque).
- BALANCING: a plan that carries a hold gain has ended; the upright is held
  with that gain (``balance.HoldLaw``). Leaving the hold's region latches
  SAFE_ZERO ('left the hold region'), after a re-plan request where
  re-planning is on.
- SAFE_ZERO: zero torque because the joint states are stale (none for
  ``joint_state_timeout`` s of wall time), not finite or malformed, the law
  is undefined there, Jbar stayed rank-degenerate for longer than
  ``rank_grace``, or a callback failed (:meth:`fault`); said once, left as
  soon as the cause is gone.

A simulator that restarts (or is reset) starts its time again: a joint
state stamped before the last answered one begins a new time line. The
plan is then tracked again from its start, stamped at the new state, when
that state is within ``RESTART_TOLERANCE`` of the plan's first point;
otherwise the controller goes IDLE (no commands) and says so: ~/start then
tracks the last plan from the state at hand.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Tuple

import numpy as np

from tspfl_controller.supervision import (RankWatch, ReplanMonitor,
                                          ReplanSettings, target_point)
from tspfl_core.balance import (BALANCING as PHASE_BALANCING, LEFT_REGION,
                                TRACKING as PHASE_TRACKING, HoldBasin,
                                PlanLaws)
from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.estimation import EstimatorSettings, StateEstimator
from tspfl_core.task_space import PointPolar, make_task_space
from tspfl_core.tracked_plan import (FEEDBACK_JOINT_TORQUE, shifted_by_turns,
                                     whole_turns)
from tspfl_core.tracking import TrackingGains

#: tspfl_msgs/ControllerState.MODE_* (test_controller_core.py compares them)
IDLE, TRACKING, HOLDING, SAFE, BALANCING = 0, 1, 2, 3, 4
MODE_NAMES = {IDLE: 'idle', TRACKING: 'tracking', HOLDING: 'holding',
              SAFE: 'safe zero', BALANCING: 'balancing'}

#: how the hold's region is judged: the plan's box, or the estimated basin
HOLD_REGIONS = ('basin', 'box')

#: rad and rad/s: a restarted simulator's state within this of a plan's
#: first point (every joint) tracks the plan again from its start
RESTART_TOLERANCE = 0.05


class PlanRefused(ValueError):
    """A plan this controller cannot track (the gains do not fit it)."""


@dataclass(frozen=True)
class CoreSettings:
    control_period: float = 0.002        # s of sim time
    joint_state_timeout: float = 0.5     # s of wall time
    state_period: float = 0.01           # s of sim time (0: every cycle)
    target_period: float = 0.04          # s of sim time (0: none)
    rank_grace: float = 0.1              # s of sim time
    auto_start: bool = True
    replan_timeout: float = 120.0        # s of wall time
    hold_simulation: bool = False
    max_planning_time: float = 20.0      # s
    goal_level: int = 0
    estimator: EstimatorSettings = EstimatorSettings()
    physics_step: float = 0.001          # s, the estimator's model step
    hold_dwell: float = 0.02             # s outside before leaving the hold
    hold_region: str = 'basin'           # 'basin' or 'box' (the plan's)
    hold_while_replanning: bool = True   # the hold law on while re-planning
    #: s of sim time a re-plan is expected to take: it is asked for from
    #: the state the model predicts then (the current law on the model),
    #: and starts then (0: from the state of the request, at its arrival)
    replan_latency: float = 0.0

    def validate(self) -> 'CoreSettings':
        self.estimator.validate(self.control_period)
        if not (math.isfinite(self.replan_latency)
                and 0.0 <= self.replan_latency <= 60.0):
            raise ValueError(f'replan.latency: must be in [0, 60] s, got '
                             f'{self.replan_latency}')
        if not (math.isfinite(self.physics_step) and self.physics_step > 0):
            raise ValueError(f'estimator.physics_step: must be > 0 s, got '
                             f'{self.physics_step}')
        if not (math.isfinite(self.hold_dwell) and 0 <= self.hold_dwell
                <= 10.0):
            raise ValueError(f'hold_dwell: must be in [0, 10] s, got '
                             f'{self.hold_dwell}')
        if self.hold_region not in HOLD_REGIONS:
            raise ValueError(f'hold_region: must be one of {HOLD_REGIONS}, '
                             f'got {self.hold_region!r}')
        return self


@dataclass
class StateReport:
    """What /controller_state says at ``stamp``."""
    stamp: int
    mode: int
    status: str
    replans: int
    attempts: int
    pending: bool
    compute: float
    q: np.ndarray
    dq: np.ndarray
    effort: np.ndarray
    plan: object            # the TrackedPlan tracked, or None
    t_plan: float
    out: object             # TrackingOutput of the step, or None
    ref: object             # Reference of the step, or None
    q_est: Optional[np.ndarray] = None   # the estimate the law used
    dq_est: Optional[np.ndarray] = None


@dataclass
class ReplanRequest:
    """A re-plan to ask for: from ``q`` (the state less its whole ``turns``
    per joint, so each angle is in [-pi, pi]: the planner's arithmetic is
    on unwound angles, and it refuses starts beyond 100 rad), ``dq``."""
    token: int
    q: np.ndarray
    dq: np.ndarray
    turns: np.ndarray
    seed: int
    goal_level: int
    max_planning_time: float
    reason: str


@dataclass
class Output:
    """What one call asks the node to do, in this order: log ``logs``
    ((level, text), level 'info', 'warning' or 'error'), publish
    ``commands`` ((stamp ns, full torque n)), ``states`` and ``targets``
    ((stamp, (x, y, z))), request ``replan``."""
    commands: List[Tuple[int, np.ndarray]] = field(default_factory=list)
    states: List[StateReport] = field(default_factory=list)
    targets: List[Tuple[int, Tuple[float, float, float]]] = \
        field(default_factory=list)
    replan: Optional[ReplanRequest] = None
    logs: List[Tuple[str, str]] = field(default_factory=list)

    @property
    def command(self):
        """The last command, or None."""
        return self.commands[-1] if self.commands else None


class ActivePlan:
    """A plan ready to track: its laws built and checked against the gains
    (:meth:`ControllerCore.prepare`)."""

    def __init__(self, tracked, robot, gains: TrackingGains,
                 settings: 'CoreSettings' = None):
        self.robot, self.gains = robot, gains
        self.settings = settings = settings or CoreSettings()
        self.tracked = tracked
        self.traj = tracked.trajectory
        self.task = make_task_space(tracked.task)
        self.basin = None
        hold = tracked.hold
        self.basin_problem = None
        if hold is not None and settings.hold_region == 'basin':
            try:
                self.basin = HoldBasin(robot, hold.position, hold.gain,
                                       hold.period, settings.physics_step)
            except ValueError as exc:     # the plan's region instead
                self.basin_problem = str(exc)
        self.laws = PlanLaws(robot, tracked, gains,
                             dwell=settings.hold_dwell, basin=self.basin)
        self.start_ns: Optional[int] = None     # None: at the next state
        self.radius_task = (PointPolar(self.task.point, ('radius',))
                            if isinstance(self.task, PointPolar)
                            and 'radius' not in self.task.coords else None)
        # the trajectory's lookup tables, built here (off the control loop,
        # in the intake's worker) rather than at the first step
        self.traj.at(0.0)

    def restarted(self) -> 'ActivePlan':
        """The same plan, to be tracked again from its start."""
        return ActivePlan(self.tracked, self.robot, self.gains,
                          self.settings)


def region_text(plan: ActivePlan) -> str:
    """How the plan's hold region is judged, for the status."""
    if plan.basin is not None:
        return "region: the hold law's basin"
    return f'region {plan.tracked.hold.region:g} rad, rad/s'


def reason_detail(plan: ActivePlan) -> str:
    """When and how far the chain left the hold's region."""
    laws = plan.laws
    return (f'left at t = {plan.start_ns * 1e-9 + laws.left_at:.3f} s, '
            f'deviation {laws.left_deviation:.3g} rad, rad/s')


def _entry(method):
    """A call from the node: collects what it asks for into an Output and
    returns it (after the method's own result, if it has one). A call made
    from inside another adds to the outer call's Output."""
    def call(self, *args, **kwargs):
        if self._o is not None:
            return method(self, *args, **kwargs)
        self._o = Output()
        try:
            result = method(self, *args, **kwargs)
        finally:
            o, self._o = self._o, None
        return o if result is None else (*result, o)
    call.__name__, call.__doc__ = method.__name__, method.__doc__
    return call


class ControllerCore:
    """The controller's decisions; see the module docstring."""

    def __init__(self, robot, settings: CoreSettings = CoreSettings(),
                 gains: TrackingGains = TrackingGains(),
                 replan: ReplanSettings = ReplanSettings(),
                 planner_ready: Callable[[], bool] = lambda: True):
        self.robot = robot
        self.settings = settings.validate()
        self.gains = gains
        self.replan_settings = replan.validate()
        self.estimator = self._make_estimator(settings)
        self._chain = chain_params(robot)       # the model of predict()
        self.planner_ready = planner_ready
        self.monitor = ReplanMonitor(self.replan_settings)
        self.period_ns = int(round(settings.control_period * 1e9))
        self.rank = RankWatch(gains.rank_threshold, settings.rank_grace,
                              min_cycles=round(settings.rank_grace
                                               / settings.control_period))
        self.state_period_ns = int(settings.state_period * 1e9)
        self.target_period_ns = int(settings.target_period * 1e9)
        self.plan: Optional[ActivePlan] = None
        self.last_plan = None               # TrackedPlan: what ~/start tracks
        self.seen_plans = set()
        self.mode = IDLE
        self.status = 'waiting for a plan on /plan'
        self.safe_reason: Optional[str] = None
        self.stale = False
        self.rx_wall: Optional[float] = None  # wall time of the last state
        self.latest = None                  # (stamp ns, q, dq)
        self.answered_ns = -1               # stamp of the last answered state
        self.law_ns = None                  # stamp of the last law evaluation
        self.command = np.zeros(robot.n)
        self.out = None                     # last TrackingOutput
        self.ref = None
        self.replans = 0
        self.restarts = 0                   # simulator time lines seen again
        self.pending = None                 # dict: token, stamp, wall, reason
        self.queued = None                  # (ActivePlan, start ns, source)
        self._token = 0
        self.held = None                    # state withheld during a re-plan
        self.next_state_ns = 0
        self.state_mode = None              # mode of the last state report
        self.state_stamp = None             # its stamp
        self.next_target_ns = 0
        self.said_no_planner = False
        self.est_ns: Optional[int] = None   # stamp of the last estimate
        self.q_est = self.dq_est = None
        #: s: the law looks this far ahead along the plan (the actuation
        #: delay: its torque acts then)
        self.lead = settings.estimator.actuation_delay
        self.refusal: Optional[str] = None  # why the last plan was refused
        self._o: Optional[Output] = None

    # -- plumbing ---------------------------------------------------------
    def _log(self, level: str, text: str) -> None:
        self._o.logs.append((level, text))

    def _make_estimator(self, settings: CoreSettings):
        """None where the measurement is used as it is (no filter, no
        delay): the law then sees exactly the joint state received."""
        e = settings.estimator
        if e.kind == 'none' and e.measurement_delay == 0 and \
                e.actuation_delay == 0:
            return None
        return StateEstimator(self.robot, e, settings.control_period,
                              settings.physics_step)

    def reconfigure(self, settings: CoreSettings, gains: TrackingGains,
                    replan: ReplanSettings) -> None:
        """New settings (the control period stays), gains (the plan
        tracked gets its law rebuilt with them, from where it is) and
        re-plan settings (the attempts made so far still count)."""
        replan = replan.validate()
        settings.validate()
        if self.plan is not None and gains != self.gains:
            self.prepare_check(self.plan.tracked, gains)
            plan = self.plan
            laws = PlanLaws(self.robot, plan.tracked, gains,
                            dwell=plan.laws.dwell, basin=plan.laws.basin)
            laws.left_at, laws.left_deviation = (plan.laws.left_at,
                                                 plan.laws.left_deviation)
            plan.laws, plan.gains = laws, gains
        if self.plan is not None:
            self.plan.laws.dwell = settings.hold_dwell
        if settings.estimator != self.settings.estimator or \
                settings.physics_step != self.settings.physics_step:
            self.estimator = self._make_estimator(settings)
            self.est_ns = None
            self.lead = settings.estimator.actuation_delay
        self.settings = settings
        self.gains = gains
        self.rank.threshold = gains.rank_threshold
        self.rank.grace = settings.rank_grace
        self.rank.min_cycles = max(1, round(settings.rank_grace
                                            / settings.control_period))
        self.state_period_ns = int(settings.state_period * 1e9)
        self.target_period_ns = int(settings.target_period * 1e9)
        self.replan_settings = replan
        self.monitor.settings = replan

    # -- joint states -------------------------------------------------------
    @_entry
    def joint_state(self, stamp: int, q, dq, now: float) -> Output:
        """The state at ``stamp`` (ns), in the robot's joint order."""
        self.rx_wall = now
        self.stale = False
        if stamp == self.answered_ns:
            if self.mode != IDLE:
                self._command(stamp)        # a resend: the same answer
            return
        if stamp < self.answered_ns:
            self._restart(stamp, q, dq)
        self.latest = (stamp, q, dq)
        if self.held is not None:
            self.held = self.latest         # still planning: keep waiting
            return
        self._control(stamp, q, dq)

    @_entry
    def malformed_state(self, stamp: int, why: str, now: float) -> Output:
        """A joint state that could not be read (``why``)."""
        self.rx_wall = now
        self.stale = False
        self.latest = None
        self._go_safe('malformed joint state', why, stamp)

    def _restart(self, stamp: int, q, dq) -> None:
        """A joint state older than the last answer: the simulator's time
        started again (a restart or a reset)."""
        self.restarts += 1
        if self.estimator is not None:
            self.estimator.reset()
        old = self.answered_ns
        self.answered_ns = -1
        self.law_ns = None
        self.next_state_ns = self.next_target_ns = 0
        self.held = None
        self.pending = None
        self.queued = None
        self.rank.reset()
        self.monitor.restart_window()
        plan = self.plan
        where = (f'the simulator started again (t = {stamp * 1e-9:.3f} s after '
                 f'{old * 1e-9:.3f} s)')
        if plan is not None and self._at_plan_start(plan, q, dq):
            self.plan = plan.restarted()
            self.mode = TRACKING
            self.safe_reason = None
            self.status = f'{where}: tracking the plan again from its start'
            self._log('info', self.status)
            return
        had = plan is not None or self.last_plan is not None
        self.plan = None
        self.mode = IDLE
        self.safe_reason = None
        self.command = np.zeros(self.robot.n)
        self.status = (f'{where} at a state the plan does not start from: '
                       f'idle, call ~/start to track the last plan from '
                       f'here' if had else f'{where}: waiting for a plan')
        self._log('warning', self.status)

    @staticmethod
    def _at_plan_start(plan: ActivePlan, q, dq) -> bool:
        q0, dq0 = plan.traj.q[0], plan.traj.dq[0]
        return bool(np.all(np.isfinite(q)) and np.all(np.isfinite(dq))
                    and np.max(np.abs(q - q0)) <= RESTART_TOLERANCE
                    and np.max(np.abs(dq - dq0)) <= RESTART_TOLERANCE)

    # -- plans ----------------------------------------------------------------
    def prepare(self, tracked) -> ActivePlan:
        """The plan's laws, checked against the gains; raises PlanRefused
        (or ValueError) saying why not. Reads only the gains and the robot:
        safe to call off the control loop."""
        gains = self.gains
        self.prepare_check(tracked, gains)
        return ActivePlan(tracked, self.robot, gains, self.settings)

    @staticmethod
    def prepare_check(tracked, gains: TrackingGains) -> None:
        """Raises PlanRefused when ``gains`` do not fit ``tracked``."""
        p = len(tracked.coordinate_names)
        for name, g in (('gains.kp', gains.kp), ('gains.kd', gains.kd)):
            if np.atleast_1d(g).size not in (1, p):
                raise PlanRefused(f'{name}: {np.atleast_1d(g).size} values, '
                                  f'need 1 or {p} for {tracked.task}')

    def offer(self, key) -> bool:
        """A plan with ``key`` arrived on /plan: whether to read it (not
        seen before, no re-plan waiting for its own answer)."""
        if key in self.seen_plans or self.pending is not None:
            return False
        self.seen_plans.add(key)
        return True

    @_entry
    def plan_received(self, active: ActivePlan, source: str) -> Output:
        """A plan read and prepared: adopted when ``auto_start``, else kept
        for ~/start."""
        self.last_plan = active.tracked
        if self.settings.auto_start:
            self.adopt(active, source)
        else:
            self._log('info', 'plan received on /plan: call ~/start to '
                              'track it')

    @_entry
    def refuse(self, source: str, why: str) -> Output:
        """A plan that could not be read or prepared."""
        self.refusal = f'refused a plan ({source}): {why}'
        self._log('error', self.refusal)
        if self.plan is None:       # idle: say why in /controller_state
            self.status = self.refusal
            if self.latest is not None:
                self._report(*self.latest, 0.0, force=True)

    @_entry
    def adopt(self, active: ActivePlan, source: str,
              start_ns: Optional[int] = None) -> Output:
        """Track ``active`` from the latest joint state on (its t = 0 at
        ``start_ns`` where given: a re-plan made for a later start)."""
        tracked = active.tracked
        self.refusal = None
        self.queued = None
        active.start_ns = start_ns if start_ns is not None else (
            self.latest[0] if self.latest is not None else None)
        self.plan = active
        self.last_plan = tracked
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
            fb += f', then balancing with its hold gain ({region_text(active)})'
        periods = [('feedback gains', traj.feedback_period)] if with_gains \
            else []
        if tracked.hold is not None:
            periods.append(('hold gain', tracked.hold.period))
        for what, period in periods:
            if abs(period * 1e9 - self.period_ns) > 1.0:
                self._log('warning',
                          f"the plan's {what} were designed for a "
                          f'{period * 1e3:g} ms control period, this '
                          f'controller runs at {self.period_ns * 1e-6:g} ms: '
                          f'using them anyway (each held for its own period);'
                          f" set the planner's verify.control_period to match")
        if active.basin_problem is not None:
            self._log('warning', f'{active.basin_problem}: judging the hold '
                                 f"by the plan's region "
                                 f'({tracked.hold.region:g} rad, rad/s) '
                                 f'instead')
        start = active.start_ns
        self._log('info', f'{self.status}: seed {tracked.seed}, goal level '
                          f'{tracked.goal_level}, task {tracked.task}, '
                          f'feedback: {fb}, from t = {(start or 0) * 1e-9:.3f}'
                          f' s')
        # answer the state that is waiting (lockstep: the simulator stands
        # still until then)
        if self.latest is not None and self.latest[0] > self.answered_ns \
                and self.held is None:
            self._control(*self.latest)

    @_entry
    def start(self) -> Tuple[bool, str, Output]:
        """~/start: track the last plan from the latest state: (success,
        message, Output)."""
        if self.last_plan is None:     # none, or every one refused
            return False, self.refusal or 'no plan received yet'
        try:
            active = self.prepare(self.last_plan)
        except ValueError as exc:
            self.refuse('started by ~/start', str(exc))
            return False, self.refusal
        self.adopt(active, 'started by ~/start')
        if self.latest is None:
            message = (self.status + '; no joint state yet: the first one '
                       'starts it')
        else:
            message = self.status
        return True, message

    @_entry
    def stop(self) -> Output:
        """~/stop: IDLE, one zero command."""
        self.plan = None
        self.mode = IDLE
        self.status = 'stopped by ~/stop'
        self.command = np.zeros(self.robot.n)
        if self.latest is not None:
            self._command(self.latest[0])
        self._log('info', self.status)

    @_entry
    def fault(self, where: str, exc: BaseException) -> Output:
        """An unexpected error in a callback (``where``): zero torque
        (SAFE_ZERO, or IDLE's silence without a plan) until the next step
        that succeeds; the plan is kept."""
        self._log('error', f'{where} failed: {exc!r}')
        self.held = None
        self.law_ns = None
        if self.plan is None:
            self.mode = IDLE
        stamp, q, dq = (self.latest if self.latest is not None
                        else (max(self.answered_ns, 0), None, None))
        self._go_safe('internal error', f'{where}: {exc!r}', stamp, q, dq)

    # -- the control step -------------------------------------------------
    def _control(self, stamp: int, q, dq) -> None:
        if self.queued is not None and stamp >= self.queued[1]:
            active, start_ns, source = self.queued
            self.queued = None
            self.adopt(active, source, start_ns=start_ns)
            if self.answered_ns >= stamp:
                return              # adopt answered this state
        plan = self.plan
        if plan is None:                # idle: no answer
            self._report(stamp, q, dq, 0.0)
            return
        t0 = time.thread_time()
        if plan.start_ns is None:
            plan.start_ns = stamp
        if self.law_ns is not None and stamp - self.law_ns < self.period_ns \
                and stamp > self.law_ns and self.safe_reason is None:
            self._command(stamp)     # between control periods: hold
            return
        self.law_ns = stamp
        est = self.estimator
        finite = math.isfinite(q.sum()) and math.isfinite(dq.sum())
        measured = (q, dq)
        if est is not None and finite:
            q, dq = self._estimate(stamp, q, dq)
        try:
            self._law(plan, stamp, q, dq, t0, finite, measured)
        finally:
            if est is not None:
                est.commanded(self.command)

    def _estimate(self, stamp: int, q, dq):
        """The estimator's state when this period's command acts; a gap in
        the control periods (idle, safe, a restart) starts it again."""
        est = self.estimator
        if self.est_ns is None or stamp - self.est_ns != self.period_ns:
            est.reset()
        self.est_ns = stamp
        self.q_est, self.dq_est = est.update(q, dq)
        return self.q_est, self.dq_est

    def _law(self, plan, stamp: int, q, dq, t0, finite: bool,
             measured) -> None:
        """The plan's law at the state (q, dq) (the estimate, with an
        estimator; ``measured``: the joint state received, for the
        report) and what follows from it."""
        t_plan = (stamp - plan.start_ns) * 1e-9 + self.lead
        reason = None
        out = None
        if not finite:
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
                    reason = self._left_hold_region(plan, stamp, q, dq, step)
                    if self.pending is not None and out is not None and \
                            self.settings.hold_while_replanning:
                        # the hold law stays on until the new plan comes
                        reason, phase = None, PHASE_BALANCING
                        self.status = (f'outside the hold region: '
                                       f'{reason_detail(plan)}; holding '
                                       f'while re-planning')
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
            self._go_safe(*reason, stamp, *measured, t0)
            return
        if self.safe_reason is not None:
            self._log('info', f'recovered from "{self.safe_reason}": '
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
                self.status = (f"balancing at the upright with the plan's "
                               f'hold gain since t = {end:.3f} s ('
                               f'{region_text(plan)}; re-plans: '
                               f'{self.replans})')
            else:
                self.status = (f'holding the last target of the plan since '
                               f't = {end:.3f} s (re-plans: {self.replans})')
            if mode != TRACKING:
                self._log('info', self.status)
        self.command = out.tau
        self._command(stamp)         # first: the simulator waits for it
        self._report(stamp, *measured, time.thread_time() - t0, t_plan)
        self._supervise(stamp, q, dq, out, balancing=mode == BALANCING)

    def _left_hold_region(self, plan, stamp, q, dq, step):
        """The chain left the hold's region (latched until another plan):
        the reason for zero torque, after asking for a re-plan where
        re-planning is on."""
        hold = plan.tracked.hold
        left = plan.start_ns * 1e-9 + plan.laws.left_at
        if plan.basin is not None:
            detail = (f'at t = {left:.3f} s the hold law would not bring the '
                      f'chain back (deviation {plan.laws.left_deviation:.3g}'
                      f' rad, rad/s, for {plan.laws.dwell:g} s)')
        else:
            detail = (f'at t = {left:.3f} s the deviation from the held '
                      f'upright was {plan.laws.left_deviation:.3g} > the '
                      f'region {hold.region:g} (rad, rad/s)')
        if step.out is not None and self.pending is None and \
                self.replan_settings.enabled:
            why = self.monitor.request(stamp * 1e-9, LEFT_REGION)
            if why is not None:
                self._request_replan(stamp, q, dq, f'{why}: {detail}')
        if self.pending is not None:
            detail += '; re-planning'
        return LEFT_REGION, detail

    def _go_safe(self, kind: str, detail: str, stamp: int, q=None, dq=None,
                 t0=None) -> None:
        """Zero torque because of ``kind`` (said once per kind, not every
        cycle); ``detail`` goes to the status."""
        if self.safe_reason != kind:
            self._log('warning', f'zero torque: {kind}: {detail}')
        self.safe_reason = kind
        self.status = f'zero torque: {kind}: {detail}'
        if self.mode != IDLE:
            self.mode = SAFE
            self.command = np.zeros(self.robot.n)
            self._command(stamp)
        if q is None:                   # unreadable: no feedback to report
            q = dq = np.zeros(0)
            self.out = None
        self._report(stamp, q, dq, time.thread_time() - t0 if t0 else 0.0)

    def _command(self, stamp: int) -> None:
        self._o.commands.append((stamp, self.command))
        self.answered_ns = max(self.answered_ns, stamp)

    def _report(self, stamp, q, dq, compute, t_plan=0.0,
                force=False) -> None:
        """A state report every state_period of sim time, on a change of
        mode, and for a state seen again (lockstep: the simulator waits and
        resends it, e.g. while idle)."""
        if not force and stamp < self.next_state_ns and \
                self.mode == self.state_mode and stamp != self.state_stamp:
            return
        self.next_state_ns = stamp + self.state_period_ns
        self.state_mode = self.mode
        self.state_stamp = stamp
        plan = self.plan
        self._o.states.append(StateReport(
            stamp=stamp, mode=self.mode, status=self.status,
            replans=self.replans, attempts=self.monitor.attempts,
            pending=self.pending is not None, compute=float(compute),
            q=q, dq=dq, effort=self.command,
            plan=plan.tracked if plan is not None else None, t_plan=t_plan,
            out=self.out, ref=self.ref, q_est=self.q_est,
            dq_est=self.dq_est))

    # -- re-planning and the target -----------------------------------------
    def _supervise(self, stamp, q, dq, out, balancing=False) -> None:
        plan = self.plan
        if self.target_period_ns > 0 and stamp >= self.next_target_ns:
            self.next_target_ns = stamp + self.target_period_ns
            r_now = (float(plan.radius_task.compute(self.robot, q, dq).y[0])
                     if plan.radius_task is not None else 0.0)
            pt = target_point(plan.task, self.ref.y, r_now)
            if pt is not None:
                self._o.targets.append((stamp, pt))
        # (re-planning off: the monitor would only keep its history;
        # balancing: the hold's region decides instead)
        if self.pending is not None or not self.replan_settings.enabled \
                or balancing:
            return
        reason = self.monitor.update(stamp * 1e-9, out.error,
                                     bool(np.any(out.saturated)))
        if reason is not None:
            self._request_replan(stamp, q, dq, reason)

    def _request_replan(self, stamp, q, dq, reason) -> None:
        if not self.planner_ready():
            if not self.said_no_planner:
                self._log('warning', f'would re-plan ({reason}) but the '
                                     f'planning service is not available')
                self.said_no_planner = True
            return
        tracked = self.plan.tracked
        s = self.settings
        self._token += 1
        start_ns = stamp
        if s.replan_latency > 0:
            q, dq = self.predict(stamp, q, dq, s.replan_latency)
            start_ns = stamp + int(round(s.replan_latency * 1e9))
        turns = whole_turns(q)
        self._o.replan = ReplanRequest(
            token=self._token, q=q - turns, dq=dq.copy(), turns=turns,
            seed=int(tracked.seed + 1000 * self.monitor.attempts),
            goal_level=int(s.goal_level or tracked.goal_level),
            max_planning_time=float(s.max_planning_time), reason=reason)
        self.pending = dict(token=self._token, stamp=stamp, wall=None,
                            reason=reason, turns=turns, start_ns=start_ns)
        if s.hold_simulation:
            self.held = self.latest
        self._log('info', f're-planning (attempt {self.monitor.attempts} of '
                          f'{self.replan_settings.max_attempts}) at t = '
                          f'{stamp * 1e-9:.3f} s: {reason}')

    def predict(self, stamp: int, q, dq, horizon: float):
        """(q, dq) ``horizon`` s after ``stamp`` on the model (RK4 at the
        physics step), the current plan's laws (a copy: their own state
        is not touched) commanding every control period; zero torque where
        they have none."""
        plan = self.plan
        laws = copy.deepcopy(plan.laws)
        p = self._chain
        h = self.settings.control_period
        steps = max(1, int(round(h / self.settings.physics_step)))
        t = (stamp - plan.start_ns) * 1e-9 + self.lead if \
            plan.start_ns is not None else 0.0
        q, dq = np.array(q, dtype=float), np.array(dq, dtype=float)
        zero = np.zeros(self.robot.n)
        for _ in range(int(round(horizon / h))):
            try:
                out = laws.step(t, q, dq).out
            except ValueError:
                out = None
            tau = zero if out is None or not np.all(np.isfinite(out.tau)) \
                else out.tau
            q, dq = rk4_steps(p, q, dq, tau, h / steps, steps)
            t += h
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                break
        return q, dq

    def prepare_replan(self, token: int, tracked) -> ActivePlan:
        """:meth:`prepare` for the answer to re-plan ``token``: the plan,
        made from the request's start, moved back by the whole turns taken
        off it (:func:`shifted_by_turns`). Safe off the control loop."""
        p = self.pending
        turns = p['turns'] if p is not None and p['token'] == token else 0.0
        return self.prepare(shifted_by_turns(tracked, turns))

    def replan_sent(self, token: int, now: float) -> None:
        """The node sent request ``token`` at wall time ``now``."""
        if self.pending is not None and self.pending['token'] == token:
            self.pending['wall'] = now

    @_entry
    def replan_done(self, token: int, now: float, active=None,
                    failure: Optional[str] = None) -> Output:
        """The answer to re-plan ``token``: ``active`` (prepared) on
        success, else ``failure`` says why."""
        if self.pending is None or self.pending['token'] != token:
            return
        sent = self.pending['wall']
        took = now - sent if sent is not None else 0.0
        p = self.pending
        self.pending = None
        held, self.held = self.held, None
        start_ns = p.get('start_ns', p['stamp'])
        if active is not None:
            self.replans += 1
            self.seen_plans.add(active.tracked.key)
            self._log('info', f're-plan {self.replans} arrived after '
                              f'{took:.2f} s (wall)')
            if held is not None:
                self.latest = held
            source = f're-plan {self.replans}'
            if start_ns > p['stamp'] and self.latest is not None and \
                    self.latest[0] < start_ns:
                # early: the current law until the time it was made for
                self.queued = (active, start_ns, source)
            else:
                self.adopt(active, source, start_ns=start_ns
                           if start_ns > p['stamp'] else None)
        else:
            self._log('warning', f're-plan failed after {took:.2f} s: '
                                 f'{failure}; keeping the current plan')
        if held is not None and self.answered_ns < held[0]:
            self._control(*held)

    # -- the watchdog ---------------------------------------------------------
    @_entry
    def watchdog(self, now: float) -> Output:
        """The timeouts, at wall time ``now`` (monotonic s)."""
        s = self.settings
        p = self.pending
        if p is not None and p['wall'] is not None and \
                now - p['wall'] > s.replan_timeout:
            self._log('warning', 're-plan: no answer in time; keeping the '
                                 'current plan')
            self.pending = None
            held, self.held = self.held, None
            if held is not None:
                self._control(*held)
        if self.rx_wall is None or self.held is not None:
            return
        if now - self.rx_wall > s.joint_state_timeout:
            self.stale = True
            if self.mode != IDLE and self.latest is not None:
                stamp, q, dq = self.latest
                self._go_safe('stale joint states', f'none for '
                              f'{now - self.rx_wall:.2f} s (timeout '
                              f'{s.joint_state_timeout:g} s)', stamp, q, dq)
