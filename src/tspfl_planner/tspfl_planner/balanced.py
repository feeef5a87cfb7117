"""Plans that end balanced at the upright (goal level 4; no rclpy).

One attempt: the refinement (refine.py) optimizes a warm start to the
upright straight equilibrium at rest. The warm starts are tried in the
order of ``refine.guesses``: the paper's search (goal level 1), which
pumps the chain up, runs when its turn comes (so not at all when a
straight line listed before it converges). Then the same checks as any
plan:

(a) segments: each 20 ms interval re-integrated at 1 ms from its knot
    reproduces the next knot (verify.verify_segments); with
    ``refine.max_joint_speed`` every joint at every step of that
    re-integration is within the bound. The refinement bounds the knots;
    between them a joint can go faster, so a plan over the bound is
    refined again from itself with the knots' bound lowered by the
    overshoot (at most ``SPEED_PASSES`` times);
(b) closed loop: the controller's laws on the simulator's physics. Along
    the plan, joint-torque feedback with the plan's own time-varying LQR
    (tspfl_core.balance.joint_tvlqr, whose terminal cost is the
    hold's cost-to-go); after it, the infinite-horizon LQR of the upright
    (upright_hold_gain) for ``BalanceOptions.hold_time`` s. The plan
    passes when the chain is still at level 4 at the end of that hold.

The feedback acts on the joint torques, not on the task acceleration:
the (theta_com, r_com) Jacobian is singular at the straight upright pose,
so task-space PFL cannot be the law that arrives there.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from tspfl_core.balance import (HoldLaw, TorqueFeedbackLaw, joint_tvlqr,
                                upright_hold_gain)
from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.goals import (LEVEL_BALANCED, LEVEL_COM_UPRIGHT,
                              upright_deviation)
from tspfl_core.model import Robot
from tspfl_core.task_space import make_task_space
from tspfl_core.tracked_plan import Hold
from tspfl_planner.densify import densify
from tspfl_planner.progress import poll, report
from tspfl_planner.refine import RefineOptions, RefineResult, refine
from tspfl_planner.search import SearchOptions, search
from tspfl_planner.verify import state_level, verify_segments


#: refinements of a plan whose joints exceed refine.max_joint_speed
#: between the knots
SPEED_PASSES = 3
#: relative excess of the bound a plan may have
SPEED_TOLERANCE = 1e-3


@dataclass(frozen=True)
class BalanceOptions:
    refine: RefineOptions = field(default_factory=RefineOptions)
    hold_time: float = 10.0       # s of balancing simulated by check (b)
    hold_region: float = 0.3      # rad and rad/s: the hold's region
    q_weight: float = 10.0        # 1/rad^2, LQR state cost (plan and hold)
    dq_weight: float = 1.0        # s^2/rad^2
    torque_weight: float = 1.0    # 1/(N m)^2

    def validate(self) -> 'BalanceOptions':
        self.refine.validate()
        for name in ('hold_time', 'hold_region', 'q_weight', 'dq_weight',
                     'torque_weight'):
            x = getattr(self, name)
            if not (math.isfinite(x) and x >= 0):
                raise ValueError(f'balance.{name}: must be finite and >= 0, '
                                 f'got {x}')
        if self.hold_region <= 0:
            raise ValueError('balance.hold_region: must be > 0')
        if self.torque_weight <= 0:
            raise ValueError('balance.torque_weight: must be > 0')
        return self


@dataclass
class BalanceReport:
    """Check (b) of a balanced plan."""
    level: int                  # goal level at the end of the hold
    hold_duration: float        # s balanced after the plan (inside region)
    final_deviation: float      # rad, largest |theta_i - pi| at the end
    max_torque: np.ndarray      # (n,) N m
    saturated_fraction: float
    t: np.ndarray = field(repr=False, default=None)
    q: np.ndarray = field(repr=False, default=None)
    dq: np.ndarray = field(repr=False, default=None)
    tau: np.ndarray = field(repr=False, default=None)


def attach_feedback(robot: Robot, plan, options: BalanceOptions, *,
                    period: float, physics_step: float) -> None:
    """The plan's joint-torque TVLQR and its hold, onto ``plan``."""
    traj = plan.trajectory
    position = traj.q[-1].copy()
    K_hold, S = upright_hold_gain(robot, position, period, physics_step,
                                  options.q_weight, options.dq_weight,
                                  options.torque_weight)
    K = joint_tvlqr(robot, traj, period, physics_step, S, options.q_weight,
                    options.dq_weight, options.torque_weight)
    traj.feedback_gains, traj.feedback_period = K, period
    plan.feedback_kind = 'joint_torque'
    plan.hold = Hold(position=position, gain=K_hold, period=period,
                     region=options.hold_region)


def check_balanced(robot: Robot, plan, *, physics_step: float,
                   control_period: float, hold_time: float,
                   goal, record: bool = False, plant: Optional[Robot] = None,
                   start_offset=None, should_stop=None) -> BalanceReport:
    """Check (b): the plan tracked with its own gains, then held.

    ``plant`` (default ``robot``): the robot simulated, e.g. with other
    masses, while the laws keep ``robot``'s plan and gains (the controller
    not told); ``start_offset`` (n) rad added to the plan's start.
    ``should_stop()`` (optional) is polled every 50 control periods:
    raises progress.Cancelled."""
    traj, hold = plan.trajectory, plan.hold
    law = TorqueFeedbackLaw(robot)
    holder = HoldLaw(robot, hold.position, hold.gain, hold.region)
    chain = chain_params(plant if plant is not None else robot)
    com = make_task_space('com_polar')
    r_straight = robot.straight_com_radius()
    q, dq = traj.q[0].copy(), traj.dq[0].copy()
    if start_offset is not None:
        q = q + np.asarray(start_offset, dtype=float)
    per = max(1, int(round(control_period / physics_step)))
    total = int(round((plan.duration + hold_time) / physics_step))
    winding = np.abs(q)
    tau = np.zeros(robot.n)
    max_tau = np.zeros(robot.n)
    sat = ctrl = 0
    inside_since = None
    logs = ([], [], [], []) if record else None
    t = 0.0
    for k in range(total):
        t = k * physics_step
        if k % per == 0:
            if k % (50 * per) == 0:
                poll(should_stop, 'during the closed-loop check')
            if t <= plan.duration:
                out = law(q, dq, traj.at(t))
            else:
                out, inside, _ = holder(q, dq)
                if inside and inside_since is None:
                    inside_since = t
                elif not inside:
                    inside_since = None
            tau = out.tau
            ctrl += 1
            sat += bool(np.any(out.saturated))
        max_tau = np.maximum(max_tau, np.abs(tau))
        if record:
            for log, x in zip(logs, (t, q.copy(), dq.copy(), tau.copy())):
                log.append(x)
        q, dq = rk4_steps(chain, q, dq, tau, physics_step)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            break
        winding = np.maximum(winding, np.abs(q))
    finite = np.all(np.isfinite(q)) and np.all(np.isfinite(dq))
    level = (state_level(goal, com, robot, r_straight, q, dq, winding)
             if finite else 0)
    end = plan.duration + hold_time
    held = 0.0 if inside_since is None else max(0.0, end - max(
        inside_since, plan.duration))
    return BalanceReport(
        level=level, hold_duration=held,
        final_deviation=upright_deviation(q) if np.all(np.isfinite(q))
        else math.inf,
        max_torque=max_tau, saturated_fraction=sat / max(ctrl, 1),
        t=np.array(logs[0]) if record else None,
        q=np.array(logs[1]) if record else None,
        dq=np.array(logs[2]) if record else None,
        tau=np.array(logs[3]) if record else None)


@dataclass
class BalancedAttempt:
    """What one level-4 attempt produced, for planning.py to report."""
    code: str                   # 'ok' | 'no_warm_plan' | 'refine_failed' |
    #                             'segments' | 'feedback' | 'closed_loop'
    message: str
    plan: object                # Plan or None
    level: int
    refinement: Optional[RefineResult] = None
    segments: object = None
    closed_loop: Optional[BalanceReport] = None


def attempt_balanced(robot: Robot, q0, dq0, opts: SearchOptions, seed: int,
                     verify, balance: BalanceOptions, params=None,
                     should_stop=None, log=None,
                     progress=None, reference=None) -> BalancedAttempt:
    """One level-4 attempt (module docstring); ``opts.max_time`` bounds
    search and refinement together. ``progress`` (optional) gets a
    ``progress.PlanProgress`` from the search, every refinement iteration
    and as each check begins."""
    t0 = time.perf_counter()
    balance.validate()
    level1 = replace(opts.goal, level=LEVEL_COM_UPRIGHT)
    searched = {}

    def search_warm_start():
        """The search to level 1 and its dense plan (None: not found), run
        when the refinement first needs it: the straight-line guess needs
        no search, so a request that converges from it skips the search."""
        if 'result' not in searched:
            result = search(robot, q0, dq0, opts.with_overrides(
                goal=level1, max_time=max(
                    opts.max_time - (time.perf_counter() - t0), 1e-3)),
                seed=seed, params=params, should_stop=should_stop,
                progress=progress)
            searched['result'] = result
            searched['plan'] = (densify(robot, result, params)
                                if result.found else None)
        plan = searched['plan']
        return None if plan is None else plan.trajectory

    if balance.refine.guesses[0] == 'search':
        search_warm_start()

    def done():
        result = searched.get('result')
        if result is None:
            return dict(depth=0, depth_limit=opts.depth_limit,
                        children_simulated=0)
        return dict(depth=result.stats.depth_reached,
                    depth_limit=opts.depth_limit,
                    children_simulated=result.stats.children_simulated)

    def refining(iteration, violation, cost):
        # (iterations are counted over all of the refinement's solves: no
        # single cap applies)
        report(progress, phase='refinement', iteration=iteration,
               constraint_violation=violation, cost=cost, **done())
    report(progress, phase='refinement', **done())
    ref = refine(robot, q0, dq0, search_warm_start, reference=reference,
                 options=balance.refine, search_options=opts,
                 should_stop=should_stop, progress=refining,
                 max_time=opts.max_time - (time.perf_counter() - t0),
                 log=log)
    result = searched.get('result')
    warm = searched.get('plan')
    if result is None:
        found_by = 'search not needed'
    elif result.found:
        found_by = f'search: {result.message}'
    else:
        found_by = f'search found no warm start ({result.message})'
    if ref.result is not None and result is not None:
        ref.result.stats = result.stats
    if not ref.found:
        if warm is not None:
            warm.refinement = ref       # what the refinement tried
        return BalancedAttempt('refine_failed', f'{found_by}; {ref.message}',
                               warm, result.level if warm else 0,
                               refinement=ref)
    plan = densify(robot, ref.result, params)
    plan.refinement = ref
    bound = balance.refine.max_joint_speed
    report(progress, phase='checks', **done())

    def segments(plan):
        return verify_segments(robot, plan, fine_step=verify.fine_step,
                               tolerance=verify.segment_tolerance,
                               max_joint_speed=bound,
                               speed_tolerance=SPEED_TOLERANCE,
                               should_stop=should_stop)
    seg = segments(plan)
    first = ref.message
    head = f'{found_by}; {first}'
    knot_bound = bound
    for passes in range(1, SPEED_PASSES + 1 if bound > 0 else 1):
        if seg.speed_ok:
            break
        # between the knots a joint went faster than the bound: lower the
        # knots' bound by the overshoot and refine the plan from itself
        knot_bound *= bound / seg.max_speed
        again = refine(robot, q0, dq0, plan.trajectory, options=replace(
            balance.refine, guesses=('search',), max_joint_speed=knot_bound),
            search_options=opts, should_stop=should_stop,
            progress=refining,
            max_time=opts.max_time - (time.perf_counter() - t0), log=log)
        if not again.found:
            break
        ref = again
        plan = densify(robot, ref.result, params)
        plan.refinement = ref
        seg = segments(plan)
        head = (f'{found_by}; {first}; refined from itself {passes} more '
                f'time(s) for the joint-speed bound (knots within '
                f'{knot_bound:.2f} rad/s)')
    if not seg.ok:
        return BalancedAttempt('segments', f'{head}, but the segment check '
                               f'failed: {seg.message}', plan,
                               ref.result.level, ref, seg)
    report(progress, phase='feedback_design', **done())
    poll(should_stop, 'before the feedback design')
    try:
        attach_feedback(robot, plan, balance, period=verify.control_period,
                        physics_step=verify.fine_step)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return BalancedAttempt('feedback', f'{head}; no feedback: {exc}',
                               plan, ref.result.level, ref, seg)
    if not verify.closed_loop:
        return BalancedAttempt('ok', f'{head}; {seg.message}; closed-loop '
                               f'check not run', plan, ref.result.level, ref,
                               seg)
    goal = plan.result.options.goal
    report(progress, phase='checks', **done())
    cl = check_balanced(robot, plan, physics_step=verify.fine_step,
                        control_period=verify.control_period,
                        hold_time=balance.hold_time, goal=goal,
                        should_stop=should_stop)
    if cl.level < LEVEL_BALANCED:
        return BalancedAttempt(
            'closed_loop', f'{head}; segments verified, but in closed loop '
            f'the chain ended at level {cl.level} ({cl.final_deviation:.3f} '
            f'rad from upright after {balance.hold_time:g} s of holding)',
            plan, ref.result.level, ref, seg, cl)
    return BalancedAttempt(
        'ok', f'{head}; segments verified; closed loop balanced '
        f'{cl.hold_duration:.1f} s after the plan ({cl.final_deviation:.1e} '
        f'rad from upright, peak torque {np.max(cl.max_torque):.2f} N m)',
        plan, LEVEL_BALANCED, ref, seg, cl)
