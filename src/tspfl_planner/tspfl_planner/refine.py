"""Refine a swing-up to the upright straight equilibrium at rest (no rclpy).

The search's plans meet goal level 1 by passing the vertical at speed;
they are warm starts here. ``refine`` solves the multiple-shooting problem
of shooting.py from the search's plan (or, when there is none, from a
straight line from the start to the upright, or from a plan already made
near the start: :func:`plan_guess`) and returns the knots as a
``SearchResult``, so the plan is made dense, checked segment by segment and
given its feedback exactly as a search's plan is.

The upright has many branches: each absolute link angle pi + 2 pi k_i.
With ``unwound`` (goal level 2's bounds: relative joints within +-pi, the
base within +-2 pi, narrowed by ``bound_margin``) the first solve is the
bounded problem straight from the guess clipped into the bounds, ending
on the branch of the base alone (every relative joint 0), at
``coarse_substeps``. Where that fails and ``continuation`` is on, the
problem is solved unbounded to the branch the guess arrives on (k_i from
its last state), the solution clipped into the bounds and solved again.
Without ``unwound`` only the unbounded solve runs. The last solve, at
``shooting.substeps``, finds the trajectory of the fine dynamics nearest
to the coarse one (shooting.solve's ``project``): a few Newton steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, List, Optional

import numpy as np

from tspfl_core.goals import LEVEL_BALANCED, goal_levels, whirl_bounds, wrap
from tspfl_core.kernels import chain_params, point_polar_batch
from tspfl_core.model import Robot
from tspfl_planner.search import SearchOptions, SearchResult, SearchStats
from tspfl_planner.shooting import (IntervalFunctions, ShootingOptions,
                                    ShootingResult, solve)


#: the warm starts refine.guesses may list
GUESSES = ('plan', 'search', 'linear')
#: s, the shortest horizon of a 'plan' guess (a start near the plan's end
#: still gets time to come back to the upright)
PLAN_GUESS_MIN_DURATION = 1.5
#: s over which a 'plan' guess blends from the start into the plan
PLAN_GUESS_BLEND = 0.5
#: (rad/s)^-1: weight of the rates in the distance to the plan's states
PLAN_GUESS_RATE_WEIGHT = 0.1
#: rad and rad/s: a start farther than this from every state of the plan
#: (in any joint) gets no 'plan' guess
PLAN_GUESS_MAX_ANGLE = 0.5
PLAN_GUESS_MAX_RATE = 3.0
#: s added to a 'plan' guess's horizon, one attempt each
PLAN_GUESS_EXTRA = (0.0, 1.0)
#: IPOPT iterations per solve from a 'plan' guess
PLAN_GUESS_MAX_ITERATIONS = 100


@dataclass(frozen=True)
class RefineOptions:
    shooting: ShootingOptions = field(default_factory=ShootingOptions)
    unwound: bool = True             # end as goal level 2 allows (see above)
    linear_duration: float = 8.0     # s, horizon of the straight-line guess
    #: warm starts tried in this order: 'plan' (a plan already made, from
    #: its state nearest the start: a re-plan; skipped without one),
    #: 'search' (the search's plan, when it found one) and 'linear' (a
    #: straight line to the upright)
    guesses: tuple = ('plan', 'search', 'linear')
    max_joint_speed: float = 0.0     # rad/s bound on every |q_i'| (0: none)
    #: knot defects (rad, rad/s) at which the first solves stop when
    #: ``optimize`` is off: they only warm-start the next one (the last
    #: solve stops at shooting.feasible_tolerance)
    stage_tolerance: float = 1e-3
    #: the coarse solves run to IPOPT's optimality test instead of
    #: stopping at stage_tolerance: about twice the iterations, a torque
    #: cost about a quarter (PAAAA: 8 against 32 (N m)^2 s), so more of
    #: the limit is left to the feedback
    optimize: bool = True
    coarse_substeps: int = 2         # RK4 steps per interval of the first
    #                                  solves (cheaper); the last solve
    #                                  uses shooting.substeps
    #: when the bounded solve from a guess fails: solve unbounded to the
    #: branch the guess arrives on, clip into the bounds, solve again
    continuation: bool = True
    bound_margin: float = 0.1        # rad kept inside the unwound bounds,
    #                                  room for the tracking error in closed
    #                                  loop (goal level 2 tests the motion)

    def validate(self) -> 'RefineOptions':
        self.shooting.validate()
        if not (math.isfinite(self.linear_duration)
                and self.linear_duration >= 10 * self.shooting.interval):
            raise ValueError(f'refine.linear_duration: must be at least 10 '
                             f'intervals, got {self.linear_duration} s')
        if not self.guesses or set(self.guesses) - set(GUESSES):
            raise ValueError(f"refine.guesses: need one or more of "
                             f"{', '.join(map(repr, GUESSES))}, got "
                             f"{list(self.guesses)}")
        if not (math.isfinite(self.stage_tolerance)
                and self.stage_tolerance > 0):
            raise ValueError(f'refine.stage_tolerance: must be > 0, got '
                             f'{self.stage_tolerance}')
        if not (math.isfinite(self.bound_margin)
                and 0 <= self.bound_margin < 1.0):
            raise ValueError(f'refine.bound_margin: must be in [0, 1) rad, '
                             f'got {self.bound_margin}')
        if not (math.isfinite(self.max_joint_speed)
                and self.max_joint_speed >= 0):
            raise ValueError(f'refine.max_joint_speed: must be >= 0 rad/s, '
                             f'got {self.max_joint_speed}')
        return self


@dataclass
class RefineResult:
    found: bool
    message: str
    warm_start: str                  # 'search' or 'linear'
    solves: List[ShootingResult]     # in the order they ran
    result: Optional[SearchResult]   # the refined knots (None: nothing)
    time: float = 0.0

    @property
    def iterations(self) -> int:
        return sum(s.iterations for s in self.solves)

    @property
    def final(self) -> Optional[ShootingResult]:
        return self.solves[-1] if self.solves else None


def upright_branch(q_last, unwound: bool) -> np.ndarray:
    """Joint angles of the upright straight pose nearest to the absolute
    angles of ``q_last``: each theta_i = pi + 2 pi k_i. ``unwound``: the
    relative joints 0 and the base at +pi or -pi."""
    q_last = np.asarray(q_last, dtype=float)
    theta = np.cumsum(q_last)
    if unwound:
        end = np.zeros_like(q_last)
        end[0] = math.pi if theta[0] >= 0 else -math.pi
        return end
    k = np.round((theta - math.pi) / (2 * math.pi))
    return np.diff(np.concatenate([[0.0], math.pi + 2 * math.pi * k]))


def guess_from_trajectory(robot: Robot, traj, interval: float):
    """(x (N+1, 2n), u (N, l), N) sampled from a dense plan at the knots of
    ``interval``; the torque of each interval is the plan's at its middle."""
    N = max(1, int(math.ceil(traj.duration / interval - 1e-9)))
    t = interval * np.arange(N + 1)
    x = np.array([_state(traj, min(tk, traj.duration)) for tk in t])
    mid = np.minimum(t[:-1] + 0.5 * interval, traj.duration)
    u = np.array([traj.at(tm).tau[robot.actuated] for tm in mid])
    return x, u, N


def _state(traj, t):
    i = int(np.searchsorted(traj.t, t, side='right') - 1)
    i = min(max(i, 0), traj.t.size - 2) if traj.t.size > 1 else 0
    if traj.t.size == 1:
        return np.concatenate([traj.q[0], traj.dq[0]])
    span = traj.t[i + 1] - traj.t[i]
    a = 0.0 if span <= 0 else (t - traj.t[i]) / span
    q = (1 - a) * traj.q[i] + a * traj.q[i + 1]
    dq = (1 - a) * traj.dq[i] + a * traj.dq[i + 1]
    return np.concatenate([q, dq])


def plan_guess(robot: Robot, x0, traj, interval: float, extra: float = 0.0):
    """(x (N+1, 2n), u (N, l), N, t_from): a plan already made
    (``traj``, a dense ReferenceTrajectory) as a warm start from ``x0``: the
    plan from its state nearest to x0 (each joint compared modulo 2 pi,
    rates weighted by PLAN_GUESS_RATE_WEIGHT) at t_from to its end, at
    least PLAN_GUESS_MIN_DURATION long, ``extra`` s longer (its end state
    held, at rest), its angles moved by the whole turns between the two,
    and the difference from x0 blended out over PLAN_GUESS_BLEND s.
    None where x0 is farther than PLAN_GUESS_MAX_ANGLE or
    PLAN_GUESS_MAX_RATE from every state of the plan."""
    n = robot.n
    x0 = np.asarray(x0, dtype=float)
    dq_w = PLAN_GUESS_RATE_WEIGHT
    d = np.sum(wrap(traj.q - x0[None, :n]) ** 2, axis=1) + \
        dq_w * np.sum((traj.dq - x0[None, n:]) ** 2, axis=1)
    near = np.all(np.abs(wrap(traj.q - x0[None, :n])) <= PLAN_GUESS_MAX_ANGLE,
                  axis=1) & np.all(np.abs(traj.dq - x0[None, n:])
                                   <= PLAN_GUESS_MAX_RATE, axis=1)
    if not np.any(near):
        return None
    i = int(np.argmin(np.where(near, d, np.inf)))
    # on the plan's own knots (a refined plan's torque changes every
    # interval): the guess is then the plan's knots, without defects
    t_from = min(round(float(traj.t[i]) / interval) * interval,
                 float(traj.duration))
    turns = 2 * math.pi * np.round(
        (x0[:n] - _state(traj, t_from)[:n]) / (2 * math.pi))
    duration = max(traj.duration - t_from, PLAN_GUESS_MIN_DURATION) + extra
    N = max(1, int(math.ceil(duration / interval - 1e-9)))
    t = t_from + interval * np.arange(N + 1)
    x = np.array([_state(traj, min(tk, traj.duration)) for tk in t])
    x[t > traj.duration, n:] = 0.0       # held at the end, at rest
    x[:, :n] += turns
    blend = np.clip(1.0 - (t - t_from) / PLAN_GUESS_BLEND, 0.0, 1.0)
    x += blend[:, None] * (x0 - x[0])[None]
    mid = t[:-1] + 0.5 * interval
    u = np.array([traj.at(min(tm, traj.duration)).tau[robot.actuated]
                  if tm <= traj.duration else
                  np.zeros(robot.actuated.size) for tm in mid])
    return x, u, N, t_from


def linear_guess(robot: Robot, x0, q_end, duration: float, interval: float):
    """A straight line in q from the start to ``q_end`` at constant rate,
    zero torque: the warm start when there is no plan."""
    N = int(round(duration / interval))
    n = robot.n
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    q = (1 - s) * x0[:n] + s * q_end
    dq = np.repeat(((q_end - x0[:n]) / (N * interval))[None], N + 1, 0)
    return np.hstack([q, dq]), np.zeros((N, robot.actuated.size)), N


def refine(robot: Robot, q0, dq0, warm=None, *, reference=None,
           options: RefineOptions = RefineOptions(),
           search_options: SearchOptions = SearchOptions(),
           stats: Optional[SearchStats] = None,
           should_stop: Optional[Callable[[], bool]] = None,
           progress: Optional[Callable[[int, float, float], None]] = None,
           max_time: float = math.inf,
           log: Optional[Callable[[str], None]] = None) -> RefineResult:
    """Optimize a swing-up from (q0, dq0) to the upright at rest.

    ``warm``: a dense plan (``Plan.trajectory``) to start from, None, or
    a callable returning one or None, called only when the 'search' guess
    comes up (so a search that is not needed does not run).
    ``reference``: a dense plan already made (a ReferenceTrajectory) for
    the 'plan' guess (:func:`plan_guess`), or None.
    Returns the refined knots as a SearchResult whose options carry goal
    level 4 (``found`` only where every solve converged and the end is
    balanced)."""
    t0 = time.perf_counter()
    options.validate()
    so = options.shooting
    n = robot.n
    x0 = np.concatenate([np.asarray(q0, float), np.asarray(dq0, float)])
    fine = IntervalFunctions(robot, so.interval, so.substeps, log=log)
    coarse = (IntervalFunctions(robot, so.interval, options.coarse_substeps,
                                log=log)
              if 0 < options.coarse_substeps < so.substeps else fine)
    limits = robot.torque_limits[robot.actuated]
    speed = options.max_joint_speed
    lo_v = np.full(n, -speed if speed > 0 else -np.inf)
    attempts = []
    for g in options.guesses:
        if g == 'plan' and reference is not None:
            # the plan's own rest of it, then a longer horizon
            attempts += [('plan', extra) for extra in PLAN_GUESS_EXTRA]
        elif g == 'linear' or (g == 'search' and warm is not None):
            attempts.append((g, 0.0))
    tried = []
    solves: List[ShootingResult] = []
    iteration = [0]

    def counted(i, violation, cost):
        iteration[0] += 1
        if progress is not None:
            progress(iteration[0], violation, cost)

    def left():
        return max_time - (time.perf_counter() - t0)

    def run(fns, x_end, gx, gu, lower, upper, final=False):
        stage = so if final else replace(
            so, feasible_tolerance=0.0 if options.optimize else max(
                so.feasible_tolerance, options.stage_tolerance))
        if source == 'plan':
            # a guess near a solution converges in tens of iterations or
            # not at all: give up early, for the next guess
            stage = replace(stage, max_iterations=min(
                stage.max_iterations, PLAN_GUESS_MAX_ITERATIONS))
        sol = solve(fns, x0, x_end, gx, gu, limits=limits, options=stage,
                    lower=lower, upper=upper, should_stop=should_stop,
                    progress=counted, max_time=left(), project=final)
        solves.append(sol)
        return sol

    free = np.concatenate([np.full(n, -np.inf), lo_v])
    lo_q, hi_q = unwound_bounds(n, options.bound_margin)
    bounded = (np.concatenate([lo_q, lo_v]), np.concatenate([hi_q, -lo_v]))
    last_msg = 'no solve ran'
    for source, extra in attempts:
        if left() <= 0 or (should_stop and should_stop()):
            break
        if source == 'search':
            traj = warm() if callable(warm) else warm
            if traj is None:
                last_msg = 'the search gave no warm start'
                continue
            if left() <= 0:
                break
            gx, gu, _ = guess_from_trajectory(robot, traj, so.interval)
            q_end = upright_branch(gx[-1, :n], unwound=False)
        elif source == 'plan':
            guess = plan_guess(robot, x0, reference, so.interval, extra)
            if guess is None:
                last_msg = 'the start is far from the plan (no plan guess)'
                continue
            gx, gu, _, t_from = guess
            q_end = upright_branch(gx[-1, :n], unwound=False)
        else:
            q_end = robot.upright_state()[0]
            gx, gu, _ = linear_guess(robot, x0, q_end, options.linear_duration,
                                     so.interval)
        label = source if source != 'plan' else (
            f'plan (its t = {t_from:.2f} s on'
            + (f', {extra:g} s longer)' if extra else ')'))
        tried.append(source)
        sol = None
        if options.unwound:
            # the bounded problem straight from the guess (clipped into
            # the bounds), ending on the base's branch
            x_end = np.concatenate(
                [upright_branch(gx[-1, :n], unwound=True), np.zeros(n)])
            cx = gx.copy()
            cx[:, :n] = np.clip(cx[:, :n], lo_q, hi_q)
            lower, upper = bounded
            sol = run(coarse, x_end, cx, gu, lower, upper)
            stage = 'the unwound solve'
        if sol is None or (not sol.converged and options.continuation
                           and left() > 0):
            # unbounded, to the upright branch the guess arrives on
            x_end = np.concatenate([q_end, np.zeros(n)])
            lower, upper = free, -free
            sol = run(coarse, x_end, gx, gu, lower, upper)
            stage = 'the unbounded solve'
            if sol.converged and options.unwound and not (
                    np.all(sol.x[:, :n] >= lo_q)
                    and np.all(sol.x[:, :n] <= hi_q)):
                # clipped into the unwound bounds, solved again
                x_end = np.concatenate(
                    [upright_branch(sol.x[-1, :n], unwound=True),
                     np.zeros(n)])
                cx = sol.x.copy()
                cx[:, :n] = np.clip(cx[:, :n], lo_q, hi_q)
                lower, upper = bounded
                sol = run(coarse, x_end, cx, sol.u, lower, upper)
                stage = 'the unwound solve after the unbounded one'
        if sol.converged and (coarse is not fine
                              or sol.max_defect > so.feasible_tolerance):
            # at the fine substeps: the trajectory nearest to that one
            sol = run(fine, x_end, sol.x, sol.u, lower, upper, final=True)
            stage = 'the final solve at the fine substeps'
        if not sol.converged:
            last_msg = (f'from the {label} guess: {stage} ended with IPOPT '
                        f'{sol.status} after {sol.iterations} iterations')
            if log:
                log(f'refinement {last_msg}')
            continue
        result = as_search_result(robot, sol, search_options, stats)
        return RefineResult(
            found=result.level >= LEVEL_BALANCED,
            message=(f'refined from the {label} guess to the upright at '
                     f'rest in {sum(s.iterations for s in solves)} IPOPT '
                     f'iterations, {time.perf_counter() - t0:.1f} s (cost '
                     f'{so.interval * float(np.sum(sol.u ** 2)):.2f} N^2 m^2 '
                     f's, knot defects '
                     f'{sol.max_defect:.0e})'),
            warm_start=source, solves=solves, result=result,
            time=time.perf_counter() - t0)
    if left() <= 0:
        last_msg = f'budget spent ({last_msg})'
    if should_stop and should_stop():
        last_msg = f'cancelled ({last_msg})'
    return RefineResult(found=False, message=f'refinement failed: {last_msg}',
                        warm_start=tried[-1] if tried else 'none',
                        solves=solves, result=None,
                        time=time.perf_counter() - t0)


def unwound_bounds(n: int, margin: float):
    """(lower, upper) joint bounds of the unwound solve: goal level 2's
    (goals.whirl_bounds) narrowed by ``margin`` rad."""
    lo, hi = whirl_bounds(n)
    return lo + margin, hi - margin


def as_search_result(robot: Robot, sol: ShootingResult,
                     search_options: SearchOptions,
                     stats: Optional[SearchStats] = None) -> SearchResult:
    """The optimized knots in the form of a search's result (one segment
    per interval, torque held), with goal level 4 as their goal."""
    n = robot.n
    q, dq = sol.x[:, :n], sol.x[:, n:]
    tau = np.zeros((sol.u.shape[0], n))
    tau[:, robot.actuated] = sol.u
    goal = replace(search_options.goal, level=LEVEL_BALANCED)
    opts = search_options.with_overrides(goal=goal)
    p = chain_params(robot)
    y, _, _, _ = point_polar_batch(p, q[-1:], dq[-1:], 'com',
                                   ('angle', 'radius'))
    winding = np.max(np.abs(q), axis=0)
    level = int(goal_levels(goal, y[:, 0], y[:, 1],
                            robot.straight_com_radius(), q[-1:], dq[-1:],
                            winding[None])[0])
    dim = len(opts.action_half_width)
    substeps = np.full(sol.u.shape[0], sol.substeps, dtype=int)
    return SearchResult(
        found=level >= LEVEL_BALANCED, level=level,
        message=f'optimized to the upright at rest (level {level})',
        stop_reason='goal' if level >= LEVEL_BALANCED else 'depth_limit',
        t=sol.t.copy(), substeps=substeps, q=q.copy(), dq=dq.copy(),
        tau=tau, v=np.zeros((tau.shape[0], dim)),
        stats=stats if stats is not None else SearchStats(), options=opts,
        winding=winding, goal_error=float(abs(wrap(y[0, 0] - math.pi))))

