"""Plan a swing-up: search, densify, verify. The one entry point the planner
node, the benchmark and the tests share (no rclpy)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from tspfl_core import kernels
from tspfl_core.goals import LEVEL_BALANCED
from tspfl_core.model import Robot
from tspfl_core.simulator import period_steps
from tspfl_core.tracking import TrackingGains
from tspfl_planner.balanced import BalanceOptions, attempt_balanced
from tspfl_planner.densify import Plan, densify
from tspfl_planner.feedback import FeedbackOptions, design_feedback
from tspfl_planner.progress import Cancelled, poll, report
from tspfl_planner.search import SearchOptions, search
from tspfl_planner.verify import (ClosedLoopReport, SegmentReport,
                                  track_in_closed_loop, verify_segments)

# Outcome codes; the same values as tspfl_msgs/srv/PlanSwingUp ERROR_*
# (test/test_planner_requests.py compares them with the generated classes).
ERROR_NONE = 0
ERROR_INVALID_REQUEST = 1
ERROR_BUSY = 2
ERROR_TIMEOUT = 3
ERROR_NO_PLAN = 4
ERROR_VERIFICATION_FAILED = 5
ERROR_CLOSED_LOOP_FAILED = 6
ERROR_INTERNAL = 7


@dataclass(frozen=True)
class VerifyOptions:
    fine_step: float = 1e-3           # s, Pinocchio RK4 step of both checks
    segment_tolerance: float = 5e-3   # rad and rad/s at each knot (RK4 at
    # the 5 ms search step vs 1 ms drifts up to a few 1e-3 in the fastest
    # segments; tracking errors in closed loop are ten times larger)
    closed_loop: bool = True          # run check (b)
    control_period: float = 2e-3      # s, tracking law rate in check (b)
    hold: float = 0.5                 # s after the plan, holding its target
    gains: TrackingGains = field(default_factory=TrackingGains)
    # the plan's own feedback (feedback.py), designed once (a) has passed:
    # check (b) and the controller use it
    feedback: FeedbackOptions = field(default_factory=FeedbackOptions)

    def validate(self) -> 'VerifyOptions':
        """Return self, or raise ValueError naming the bad field."""
        period_steps(self.fine_step, self.control_period,
                     names=('verify.fine_step', 'verify.control_period'))
        for name in ('segment_tolerance', 'hold'):
            x = getattr(self, name)
            if not (math.isfinite(x) and x >= 0.0):
                raise ValueError(f'verify.{name}: must be finite and >= 0, '
                                 f'got {x!r}')
        self.feedback.validate()
        return self


@dataclass
class PlanOutcome:
    success: bool
    code: int
    message: str
    plan: Optional[Plan]
    level: int                         # goal level the plan reached
    segments: Optional[SegmentReport] = None
    closed_loop: Optional[object] = None   # ClosedLoopReport, or a
    #                      balanced.BalanceReport for goal level 4
    planning_time: float = 0.0         # s, search plus verification
    seed: int = 0                      # the seed of the returned plan


#: rad, the largest |q_i| of a start state (16 turns: a chain that has
#: wound its joints a few turns re-plans from where it is; beyond this the
#: search's arithmetic on unwound angles means nothing)
MAX_START_ANGLE = 100.0
#: rad/s, the largest |q_i'| of a start state (four times the fastest joint
#: of a level-1 plan; the integrator's steps shrink with the speed)
MAX_START_SPEED = 100.0


def validate_start(robot: Robot, q0, dq0):
    """Start state from a request: empty = rest; wrong size, NaN or inf, or
    a value beyond MAX_START_ANGLE / MAX_START_SPEED refused (ValueError
    naming start_position or start_velocity)."""
    out = []
    for name, x, bound, unit in (
            ('start_position', q0, MAX_START_ANGLE, 'rad'),
            ('start_velocity', dq0, MAX_START_SPEED, 'rad/s')):
        x = np.zeros(robot.n) if x is None or len(x) == 0 else \
            np.asarray(x, dtype=float)
        if x.shape != (robot.n,):
            raise ValueError(f'{name}: expected {robot.n} values for '
                             f'{robot.pattern} (or none), got {x.size}')
        if not np.all(np.isfinite(x)):
            raise ValueError(f'{name}: holds NaN or inf')
        if np.any(np.abs(x) > bound):
            i = int(np.argmax(np.abs(x)))
            raise ValueError(f'{name}: every |value| must be at most '
                             f'{bound:g} {unit}, got {x[i]:g} (joint {i})')
        out.append(x)
    return out


def plan_swing_up(robot: Robot, q0, dq0, opts: SearchOptions, *, seed: int,
                  verify: VerifyOptions = VerifyOptions(),
                  params: Optional[kernels.ChainParams] = None,
                  should_stop=None, attempts: int = 1,
                  balance: BalanceOptions = BalanceOptions(),
                  log=None, progress=None, reference=None) -> PlanOutcome:
    """Search from (q0, dq0), then check the plan (a) and (b).

    success only for a plan that reached ``opts.goal.level`` and passed both
    checks. A plan failing (a) is returned with ERROR_VERIFICATION_FAILED;
    one failing (b) with ERROR_CLOSED_LOOP_FAILED; both with the plan.
    With ``attempts`` > 1, a failed attempt is followed by another with the
    next seed while ``opts.max_time`` (the budget of all attempts together)
    lasts; each attempt is a function of its seed (how many attempts fit
    in the budget depends on the machine).

    Goal level 4 (balanced) runs balanced.attempt_balanced instead: the
    refinement to the upright at rest (``balance``) from the warm starts
    of ``balance.refine.guesses`` (the search to level 1 runs when its
    turn comes), the segment check and check (b) with the hold.
    ``reference`` (a dense ReferenceTrajectory, optional) is the plan the
    'plan' warm start begins from: a re-plan from near a plan already
    made (refine.plan_guess).
    ``log`` gets one-line notes (e.g. a first compile of the refinement's
    functions).

    ``opts.max_time`` bounds the whole request, the checks included: the
    search stops within a piece of a depth once it is up (``search``), and
    the phases after it are stopped where they poll ``should_stop`` (the
    segment check per segment, the closed-loop check every 50 control
    periods, the feedback design, the refinement per iteration). A request
    whose time ran out is answered ERROR_TIMEOUT, its message saying
    'timed out' and where (without a plan when the time ran out after the
    search).

    ``should_stop()`` (optional) cancels: polled within the search's depths,
    between the phases and within the checks and the feedback design. A
    cancelled request is answered ERROR_NO_PLAN, its message saying
    'cancelled' and where; without a plan once the search had ended.
    ``progress`` (optional) is called with a ``progress.PlanProgress`` from
    the search (after every piece of a depth), the refinement (every
    iteration), and as each later phase begins; its ``elapsed`` counts
    from this call and its ``attempt`` from 1.
    """
    t0 = time.perf_counter()
    q0, dq0 = validate_start(robot, q0, dq0)
    opts.validate()
    verify.validate()
    if opts.goal.level >= LEVEL_BALANCED:
        balance.validate()
    if attempts < 1:
        raise ValueError(f'attempts: must be >= 1, got {attempts}')
    outcome, used = None, seed
    budget = _Budget(should_stop, t0 + opts.max_time)
    for k in range(attempts):
        left = opts.max_time - (time.perf_counter() - t0)
        if k > 0 and (left <= 0.0 or (should_stop and should_stop())):
            break
        used = seed + k
        hook = None if progress is None else (
            lambda p, k=k: progress(replace(
                p, attempt=k + 1, elapsed=time.perf_counter() - t0)))
        sub = opts.with_overrides(max_time=max(left, 1e-3))
        try:
            if opts.goal.level >= LEVEL_BALANCED:
                outcome = _attempt_balanced(robot, q0, dq0, sub, used,
                                            verify, balance, params,
                                            budget, log, hook, reference)
            else:
                outcome = _attempt(robot, q0, dq0, sub, used, verify,
                                   params, budget, hook)
        except Cancelled as exc:
            if budget.expired and not budget.cancelled:
                outcome = PlanOutcome(
                    False, ERROR_TIMEOUT, f'timed out after '
                    f'{time.perf_counter() - t0:.2f} s (budget '
                    f'{opts.max_time:g} s) {exc}', None, 0)
            else:
                outcome = PlanOutcome(False, ERROR_NO_PLAN,
                                      f'cancelled {exc}', None, 0)
            break
        if budget.expired and not budget.cancelled and not outcome.success:
            # a phase that stops on should_stop without raising (the
            # search, the refinement): out of time, not cancelled
            outcome.code = ERROR_TIMEOUT
            if outcome.message.startswith('cancelled'):
                outcome.message = (
                    f'timed out after {time.perf_counter() - t0:.2f} s '
                    f'(budget {opts.max_time:g} s)'
                    + outcome.message[len('cancelled'):])
        if outcome.success or budget.expired or budget.cancelled:
            break
    outcome.planning_time = time.perf_counter() - t0
    if used != seed:
        outcome.message = f'attempt {used - seed + 1} (seed {used}): ' \
            f'{outcome.message}'
    outcome.seed = used
    return outcome


class _Budget:
    """``should_stop`` for the phases of a request: true once the caller's
    ``should_stop()`` is (``cancelled``) or the clock has passed
    ``deadline`` (``expired``)."""

    def __init__(self, should_stop, deadline: float):
        self.should_stop, self.deadline = should_stop, deadline
        self.cancelled = self.expired = False

    def __call__(self) -> bool:
        if self.should_stop is not None and self.should_stop():
            self.cancelled = True
            return True
        if time.perf_counter() > self.deadline:
            self.expired = True
            return True
        return False


def _attempt(robot, q0, dq0, opts, seed, verify, params, should_stop,
             progress=None):
    t0 = time.perf_counter()
    result = search(robot, q0, dq0, opts, seed=seed, params=params,
                    should_stop=should_stop, progress=progress)
    if not result.found and (result.stop_reason == 'timeout' or (
            result.stop_reason == 'cancelled' and should_stop is not None
            and getattr(should_stop, 'expired', False))):
        # out of time: answered now, without densifying the best leaf's
        # path (as long as the search got: it could take longer again)
        return PlanOutcome(False, ERROR_TIMEOUT, result.message, None,
                           result.level,
                           planning_time=time.perf_counter() - t0)
    plan = densify(robot, result, params)
    stats = result.stats

    def phase(name, what):
        """Report the phase beginning; raise Cancelled when asked to stop."""
        report(progress, phase=name, depth=stats.depth_reached,
               depth_limit=opts.depth_limit,
               children_simulated=stats.children_simulated)
        poll(should_stop, f'before {what}')

    def done(success, code, message, **kw):
        return PlanOutcome(success, code, message, plan, result.level,
                           planning_time=time.perf_counter() - t0, **kw)

    if not result.found:
        return done(False, ERROR_NO_PLAN, result.message)
    phase('checks', 'the segment check')
    seg = verify_segments(robot, plan, fine_step=verify.fine_step,
                          tolerance=verify.segment_tolerance,
                          should_stop=should_stop)
    if not seg.ok:
        return done(False, ERROR_VERIFICATION_FAILED,
                    f'{result.message}, but segment check failed: '
                    f'{seg.message}', segments=seg)
    if verify.feedback.enabled:
        phase('feedback_design', 'the feedback design')
    note = add_feedback(robot, plan, verify, params, should_stop) \
        if verify.feedback.enabled else ''
    found = f'{result.message} ({note})' if note else result.message
    if not verify.closed_loop:
        return done(True, ERROR_NONE, f'{found}; {seg.message}; '
                    f'closed-loop check not run', segments=seg)
    phase('checks', 'the closed-loop check')
    cl = track_in_closed_loop(robot, plan, gains=verify.gains,
                              physics_step=verify.fine_step,
                              control_period=verify.control_period,
                              hold=verify.hold, goal=opts.goal,
                              should_stop=should_stop)
    if cl.level < opts.goal.level:
        return done(False, ERROR_CLOSED_LOOP_FAILED,
                    f'{found}, segments verified, but tracking it in '
                    f'closed loop reached level {cl.level} < '
                    f'{opts.goal.level} (torque saturated '
                    f'{100 * cl.saturated_fraction:.0f}% of the time)',
                    segments=seg, closed_loop=cl)
    return done(True, ERROR_NONE,
                f'{found}; segments verified; closed loop reached '
                f'level {cl.level} at t = {cl.time_reached:.2f} s',
                segments=seg, closed_loop=cl)


_BALANCED_CODES = {'ok': ERROR_NONE, 'refine_failed': ERROR_NO_PLAN,
                   'segments': ERROR_VERIFICATION_FAILED,
                   'feedback': ERROR_CLOSED_LOOP_FAILED,
                   'closed_loop': ERROR_CLOSED_LOOP_FAILED}


def _attempt_balanced(robot, q0, dq0, opts, seed, verify, balance, params,
                      should_stop, log, progress=None, reference=None):
    t0 = time.perf_counter()
    a = attempt_balanced(robot, q0, dq0, opts, seed, verify, balance,
                         params=params, should_stop=should_stop, log=log,
                         progress=progress, reference=reference)
    code = _BALANCED_CODES[a.code]
    if a.code == 'refine_failed' and \
            time.perf_counter() - t0 >= opts.max_time:
        code = ERROR_TIMEOUT
    return PlanOutcome(a.code == 'ok', code, a.message, a.plan, a.level,
                       segments=a.segments, closed_loop=a.closed_loop,
                       planning_time=time.perf_counter() - t0)


def warm_up(robot: Robot, opts: SearchOptions, balance: BalanceOptions,
            params: Optional[kernels.ChainParams] = None, log=None) -> None:
    """Compile what a request runs now (or load it from numba's cache,
    filled by ``make setup``), not on the first request: the batch kernels
    and, when ``opts.goal.level`` is 4, the refinement's compiled interval
    functions (built once per robot; ``log`` gets their notes)."""
    kernels.warm_up(params or kernels.chain_params(robot))
    if opts.goal.level >= LEVEL_BALANCED:
        from tspfl_planner.shooting import IntervalFunctions
        refine = balance.refine
        for substeps in sorted({refine.shooting.substeps,
                                refine.coarse_substeps}):
            IntervalFunctions(robot, refine.shooting.interval, substeps,
                              log=log)


def add_feedback(robot: Robot, plan: Plan, verify: VerifyOptions,
                 params=None, should_stop=None) -> str:
    """Design the plan's feedback gains (one per ``verify.control_period``)
    and attach them to its trajectory. Returns '' or, where the design
    failed (the plan then goes on without gains: PD on y), why."""
    traj = plan.trajectory
    try:
        K = design_feedback(robot, traj, plan.task, verify.gains,
                            period=verify.control_period,
                            physics_step=verify.fine_step,
                            options=verify.feedback, params=params,
                            should_stop=should_stop)
    except np.linalg.LinAlgError as exc:
        return f'no feedback gains: the LQR design failed ({exc}); PD on y'
    if not np.all(np.isfinite(K)):
        return 'no feedback gains: the LQR design gave NaN or inf; PD on y'
    traj.feedback_gains, traj.feedback_period = K, verify.control_period
    return ''
