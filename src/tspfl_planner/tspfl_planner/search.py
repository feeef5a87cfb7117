"""Pruned tree search in task space: Algorithm 1 with Algorithm 2 pruning.

Shkolnik & Tedrake, Section V; restated in docs/design.md. Each node
is a full state (q, q'); each action a task acceleration v from a grid of N
values per task coordinate; the task-space PFL law (Theorem 1 or 2) turns v
into a torque, which is checked against the limits and held for dT while the
full underactuated dynamics is integrated. A depth is evaluated in batches
(``kernels``): all its children at once, or lazily only those Algorithm 2
could keep (``_evaluate_depth``); when a depth holds more than B children,
Algorithm 2 keeps B of them by a random ranking biased by a metric (energy
to the goal plus a base-weighted distance from the straight pose, on
unwound angles).

Two families of options (see :class:`SearchOptions`):
- paper-literal: ``action_grid='fixed'``, ``law='min_norm'``, no margin;
- what makes it work (docs/planner.md): ``action_grid='least_torque'`` (the
  grid is centred per node on its action of least torque), ``law='min_torque'``
  (Theorem 2 with the null-space term minimising |tau|), a damped
  pseudo-inverse near rank loss, and a torque margin that leaves the
  controller authority for feedback;
- what makes it fast: ``evaluation='lazy'``, only the children that
  Algorithm 2 could keep are simulated (``_evaluate_depth``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import List, Optional, Tuple

import numpy as np

from tspfl_core import kernels
from tspfl_core.goals import (GoalSpec, LEVEL_NAMES, goal_levels, whirl_bounds,
                              wrap)
from tspfl_core.model import Robot
from tspfl_core.task_space import PLANNING_TASKS, TASK_COORD_NAMES
from tspfl_planner.progress import NAN, report

#: s of motion between goal tests along a step (the goal region is crossed
#: in a few tens of ms at the speeds of a swing-up)
GOAL_CHECK_PERIOD = 0.005

#: most children a depth may hold, B N^p (SearchOptions.validate): a
#: depth's draws, indices and torques are made for all of them at once
MAX_CHILDREN_PER_DEPTH = 10_000_000

#: nodes whose PFL maps are computed at once: a depth with more is done in
#: pieces of this many, the clock and ``should_stop`` checked between them
NODE_CHUNK = 4096

#: children simulated in one kernel call at least and at most: a larger
#: batch is simulated in pieces, sized to take about CHUNK_SECONDS each on
#: the rate of the piece before, the clock and ``should_stop`` checked
#: between them (each child is simulated alone: the pieces give the same
#: children as one call)
MIN_CHUNK, MAX_CHUNK = 128, 1 << 18
CHUNK_SECONDS = 0.15
#: children of the first piece of a search (later pieces: sized on the
#: rate of the piece before, across depths)
FIRST_CHUNK = 128

@dataclass(frozen=True)
class SearchOptions:
    """Settings of one search. Units in the comments; see module docstring."""
    task: str = 'com_polar'             # a key of PLANNING_TASKS
    actions_per_dim: int = 11           # N, task accelerations per coordinate
    depth_limit: int = 65               # D
    branching: float = 2.0              # K: B = K * N^p when nodes_per_depth=0
    nodes_per_depth: int = 0            # B, leaves kept per depth (0: K N^p)
    step_duration: float = 0.15         # dT, s, torque held per action
    integrator: str = 'dopri5'          # 'dopri5' (error-controlled) | 'rk4'
    tolerance: float = 3e-5             # rad, rad/s: dopri5's local error per step
    substep: float = 0.03               # s, longest integration step inside dT
    substep_angle: float = 0.25         # rad a joint may turn per step (rk4 only)
    law: str = 'min_torque'             # 'min_torque' (Thm 2) | 'min_norm' (Thm 1)
    action_grid: str = 'least_torque'   # 'least_torque' | 'feasible' | 'fixed'
    action_half_width: Tuple[float, ...] = (1.5, 1.0)   # rad/s^2, m/s^2
    damping: float = 1e-4               # damped pseudo-inverse lambda
    torque_margin: float = 0.0          # plan within (1 - margin) * limit
    pruning_alpha: float = 0.25         # alpha of Algorithm 2
    energy_weight: float = 1.0          # metric: |E - E_goal| / E_goal
    energy: str = 'total'               # E in the metric: 'total' | 'com' | 'both'
    posture_weight: float = 0.05        # metric: sum_i w_i |q_i| / pi
    goal_weight: float = 0.0            # metric: COM angle, r_com near E_goal
    internal_weight: float = 0.0        # metric: (E - E_com) / E_goal
    whirl_limit: bool = False           # hard |q_i| <= pi (i>=2) at substeps
    max_joint_speed: float = 0.0        # rad/s, hard bound at substeps; 0 = none
    max_time: float = 60.0              # s of wall time, then give up
    goal_headroom: float = 0.5          # aim inside the goal: see search()
    evaluation: str = 'lazy'            # 'lazy' | 'all' (paper's): _evaluate_depth
    goal: GoalSpec = field(default_factory=GoalSpec)

    @classmethod
    def paper_literal(cls, **kw) -> 'SearchOptions':
        """The paper's settings as printed: fixed grid, minimum-norm law."""
        base = dict(action_grid='fixed', law='min_norm', integrator='rk4',
                    substep=0.01, substep_angle=float('inf'),
                    action_half_width=(20.0, 10.0), torque_margin=0.0,
                    goal_headroom=0.0, evaluation='all')
        base.update(kw)
        return cls(**base)

    @property
    def task_dim(self) -> int:
        return len(PLANNING_TASKS[self.task][1])

    @property
    def leaves_per_depth(self) -> int:
        if self.nodes_per_depth > 0:
            return int(self.nodes_per_depth)
        return max(1, int(round(self.branching
                                * self.actions_per_dim ** self.task_dim)))

    def validate(self) -> 'SearchOptions':
        """Return self, or raise ValueError naming the bad field."""
        def bad(name, why):
            raise ValueError(f'{name}: {why}, got {getattr(self, name)!r}')
        if self.task not in PLANNING_TASKS:
            bad('task', f'must be one of {sorted(PLANNING_TASKS)}')
        if self.law not in ('min_torque', 'min_norm'):
            bad('law', "must be 'min_torque' or 'min_norm'")
        if self.integrator not in ('dopri5', 'rk4'):
            bad('integrator', "must be 'dopri5' or 'rk4'")
        if not (np.isfinite(self.tolerance) and 0 < self.tolerance <= 0.1):
            bad('tolerance', 'must be in (0, 0.1] (rad, rad/s)')
        if self.evaluation not in ('all', 'lazy'):
            bad('evaluation', "must be 'all' or 'lazy'")
        if self.energy not in ('total', 'com', 'both'):
            bad('energy', "must be 'total', 'com' or 'both'")
        if self.action_grid not in ('least_torque', 'feasible', 'fixed'):
            bad('action_grid', "must be 'least_torque', 'feasible' or 'fixed'")
        if not 1 <= self.actions_per_dim <= 101:
            bad('actions_per_dim', 'must be in 1..101')
        if not 1 <= self.depth_limit <= 100000:
            bad('depth_limit', 'must be in 1..100000')
        if not (self.nodes_per_depth == 0
                or 1 <= self.nodes_per_depth <= 1000000):
            bad('nodes_per_depth', 'must be 0 (= K N^p) or in 1..1000000')
        if not (np.isfinite(self.branching) and 0 < self.branching <= 1000):
            bad('branching', 'must be in (0, 1000]')
        if self.leaves_per_depth * self.actions_per_dim ** self.task_dim > \
                MAX_CHILDREN_PER_DEPTH:
            bad('nodes_per_depth', f'gives more than '
                f'{MAX_CHILDREN_PER_DEPTH:.0e} children per depth')
        for name, lo, hi in (('step_duration', 0.0, 5.0),
                             ('substep', 0.0, 1.0),
                             ('max_time', 0.0, 86400.0)):
            x = getattr(self, name)
            if not (np.isfinite(x) and lo < x <= hi):
                bad(name, f'must be in ({lo}, {hi}] s')
        if not self.substep_angle > 0:  # inf = no angle bound
            bad('substep_angle', 'must be > 0 rad (inf: no bound)')
        if self.substep > self.step_duration:
            bad('substep', 'must not exceed step_duration')
        if not (np.isfinite(self.pruning_alpha)
                and 0 < self.pruning_alpha <= 1):
            bad('pruning_alpha', 'must be in (0, 1]')
        if not (np.isfinite(self.torque_margin)
                and 0 <= self.torque_margin < 1):
            bad('torque_margin', 'must be in [0, 1)')
        if not (np.isfinite(self.goal_headroom)
                and 0 <= self.goal_headroom < 1):
            bad('goal_headroom', 'must be in [0, 1)')
        for name in ('damping', 'energy_weight', 'posture_weight', 'goal_weight',
                     'internal_weight', 'max_joint_speed'):
            x = getattr(self, name)
            if not (np.isfinite(x) and x >= 0):
                bad(name, 'must be finite and >= 0')
        hw = np.asarray(self.action_half_width, dtype=float)
        if hw.shape != (self.task_dim,) or not np.all(np.isfinite(hw)) \
                or np.any(hw < 0):
            bad('action_half_width',
                f'needs {self.task_dim} finite values >= 0')
        self.goal.validate()
        return self

    def with_overrides(self, **kw) -> 'SearchOptions':
        """A copy with the given fields replaced (unknown names refused)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(kw) - known)
        if unknown:
            raise ValueError(f'unknown search option(s): {unknown}')
        return replace(self, **kw)


@dataclass
class SearchStats:
    children_feasible: int = 0        # candidates that passed the torque check
    children_simulated: int = 0       # of those, simulated (all, or lazily)
    candidates: int = 0               # node-action pairs considered
    nodes_per_depth: List[int] = field(default_factory=list)  # kept
    depth_reached: int = 0
    wall_time: float = 0.0            # s

    @property
    def simulations_per_second(self) -> float:
        return self.children_simulated / max(self.wall_time, 1e-9)


@dataclass
class SearchResult:
    """The path from the root to the best leaf (or the goal).

    Knots: ``t`` (k+1,), ``q``, ``dq`` (k+1, n); ``tau`` (k, n) the torque
    held over each segment (0 on passive joints); ``v`` (k, p) the commanded
    task accelerations. Every segment lasts ``step_duration`` but the last
    one of a plan that reached the goal, which ends where the goal was met. ``level`` is the goal level of the last knot.
    """
    found: bool
    level: int
    message: str
    stop_reason: str   # goal | depth_limit | no_children | timeout | cancelled
    t: np.ndarray
    substeps: np.ndarray          # (k,) integration steps the search took per segment
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    v: np.ndarray
    stats: SearchStats
    options: SearchOptions
    winding: np.ndarray           # (n,) largest |q_i| along the path, rad
    goal_error: float             # |theta_com - pi| at the last knot, rad

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES[self.level]


def _action_offsets(opts: SearchOptions) -> np.ndarray:
    """(N^p, p) grid of task accelerations (relative, or absolute if fixed)."""
    axes = [np.linspace(-h, h, opts.actions_per_dim) if opts.actions_per_dim > 1
            else np.zeros(1) for h in opts.action_half_width]
    return np.stack([a.ravel() for a in np.meshgrid(*axes, indexing='ij')], 1)


def com_energy(p: kernels.ChainParams, com, dcom):
    """Energy of the COM's own motion (B,), J: total mass at the COM, its
    speed and height (theta_com from hanging, r_com; and their rates). The
    total energy is this plus the links' motion about the COM (Koenig), which
    lifts nothing: a whirling chain can hold the goal's total energy with
    its COM low."""
    theta, r = com[:, 0], com[:, 1]
    speed2 = dcom[:, 1] ** 2 + (r * dcom[:, 0]) ** 2
    return p.total_mass * (0.5 * speed2 - p.gravity * r * np.cos(theta))


def metric(p: kernels.ChainParams, opts: SearchOptions, q, dq, com, dcom,
           e_goal, r_straight):
    """Algorithm 2's distance (B,): lower is closer to the goal.
    ``com`` (B, 2) is (theta_com, r_com) of the states, ``dcom`` its rate.

    The paper's terms: the energy difference to the goal (E the total
    energy, or with ``energy='com'`` that of the COM's motion alone, see
    :func:`com_energy`, or with 'both' the mean of the two differences;
    ``internal_weight`` charges the energy of the links' motion about the
    COM), and a weighted sum
    of each joint's distance from the straight pose (on unwound angles),
    joints nearer the base weighted more; the base is charged only for
    winding past upright. With ``goal_weight`` > 0, near the goal energy the
    COM angle and the r_com shortfall count too (energy alone pumps, but
    does not aim: docs/planner.md).
    """
    n = p.n
    total = kernels.energy_batch(p, q, dq)
    own = com_energy(p, com, dcom)
    e_err = {'total': np.abs(total - e_goal) / e_goal,
             'com': np.abs(own - e_goal) / e_goal}
    e_err['both'] = 0.5 * (e_err['total'] + e_err['com'])
    e_err = e_err[opts.energy]
    cost = opts.energy_weight * e_err
    if opts.internal_weight > 0:
        # the links' motion about the COM: the shape motion that whirls
        cost = cost + opts.internal_weight * (total - own) / e_goal
    # joints nearer the base weigh more: n, n-1, ..., 1 (normalized)
    w = np.arange(n, 0, -1, dtype=float)
    w /= w.sum()
    bend = np.abs(q).copy()
    bend[:, 0] = np.maximum(bend[:, 0] - np.pi, 0.0)
    cost = cost + opts.posture_weight * (bend @ w) / np.pi
    if opts.goal_weight > 0:
        near = np.clip(1.0 - e_err / 0.3, 0.0, 1.0)
        aim = (np.abs(wrap(com[:, 0] - np.pi)) / np.pi
               + np.maximum(r_straight - com[:, 1], 0.0) / r_straight)
        cost = cost + opts.goal_weight * near * aim
    return cost


def pruning_keys(u, cost, alpha: float) -> np.ndarray:
    """Algorithm 2's ranking keys (alpha H / 2 + 1 - alpha) U of leaves with
    uniform draws ``u`` and metric ``cost``: H in [0, 1] is the cost
    normalized over the leaves (1 = closest). Higher keys rank first."""
    lo, hi = cost.min(), cost.max()
    H = 1.0 - (cost - lo) / (hi - lo) if hi > lo else np.ones_like(cost)
    return (alpha * H / 2.0 + (1.0 - alpha)) * u


def prune(u, cost, keep: int, alpha: float) -> np.ndarray:
    """Algorithm 2: indices of the ``keep`` leaves of highest key, given
    each leaf's uniform draw ``u`` (see :func:`pruning_keys`)."""
    key = pruning_keys(u, cost, alpha)
    return np.argpartition(-key, keep - 1)[:keep]


@dataclass
class _Children:
    """The simulated children of one depth that stayed within the
    constraints: ``idx`` into the depth's candidates, their end states (or
    goal states), goal levels, and which of them (``alive``) go on to the
    pruning, with their metric ``cost``."""
    idx: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    goal_time: np.ndarray
    counts: np.ndarray
    wind: np.ndarray
    y: np.ndarray
    levels: np.ndarray
    alive: np.ndarray
    cost: np.ndarray
    simulated: int = 0


def _assess(p, opts, aim, idx, q, dq, goal_time, counts, parent_winding,
            e_goal, r_straight) -> _Children:
    """Goal levels and metric of simulated children ``idx`` (all within the
    constraints). A child that met the goal stopped there; one whose level
    falls short of the request ends there too (it is not alive)."""
    wind = np.maximum(parent_winding, np.abs(q))
    y, dy, _, _ = kernels.point_polar_batch(p, q, dq, 'com',
                                           ('angle', 'radius'))
    hit = goal_time > 0
    levels = np.zeros(hit.size, dtype=int)
    levels[hit] = goal_levels(aim, y[hit, 0], y[hit, 1], r_straight, q[hit],
                              dq[hit], wind[hit])
    alive = np.nonzero(~hit)[0]
    cost = metric(p, opts, q[alive], dq[alive], y[alive], dy[alive], e_goal,
                  r_straight)
    return _Children(idx, q, dq, goal_time, counts, wind, y, levels, alive,
                     cost)


def _join(parts, simulated: int) -> _Children:
    """The children of several batches as one (``alive`` renumbered)."""
    starts = np.cumsum([0] + [k.idx.size for k in parts[:-1]])
    joined = {f.name: np.concatenate([getattr(k, f.name) for k in parts])
              for f in fields(_Children) if f.name not in ('alive',
                                                           'simulated')}
    alive = np.concatenate([k.alive + s for k, s in zip(parts, starts)])
    return _Children(**joined, alive=alive, simulated=simulated)


#: children simulated at least, per depth, by evaluation='lazy'
LAZY_MIN_SAMPLE = 256


def _evaluate_depth(opts: SearchOptions, B: int, u, simulate, assess,
                    watch: Optional['_DepthWatch'] = None) -> _Children:
    """Simulate the children of one depth and assess them.

    evaluation='all' (the paper's Algorithm 1) simulates every child.
    evaluation='lazy' simulates only the children Algorithm 2 could keep:
    a key is (alpha H / 2 + 1 - alpha) U with H in [0, 1], so a child whose
    U is too low for even H = 1 to reach the B-th best key among those
    already simulated can never be kept. Children are simulated in order of
    falling U, in batches of B (doubled while fewer than B of them are
    alive), until the next one's best possible key is below the B-th best,
    or one of them reaches the requested goal level, but never before
    ``LAZY_MIN_SAMPLE`` and 2 B children are simulated: H is normalized over
    the children simulated (a handful would make the metric meaningless,
    one would give it H = 1), and the goal is tested on them alone: the two
    ways in which 'lazy' differs from 'all'. At real depths 'lazy' keeps
    238-242 of the 242 children 'all' keeps (``test_search.py``).

    ``simulate(idx)`` runs ``kernels.simulate_batch`` on candidates ``idx``;
    ``assess(idx, q, dq, goal_time, counts)`` gives the :class:`_Children`
    of those within the constraints. Each child is simulated and assessed
    once: a batch at a time, or with ``watch`` in pieces of it (see
    :class:`_DepthWatch`).
    """
    evaluate = _whole(simulate, assess) if watch is None else \
        watch.evaluator(simulate, assess)
    C = u.size
    order = (_FallingOrder(u) if opts.evaluation == 'lazy'
             else np.arange(C))
    chunk = B if opts.evaluation == 'lazy' else max(C, 1)
    pos = 0
    parts = []
    while True:
        # the first batch runs even when empty: the arrays get their shapes
        batch = order[pos:pos + chunk]
        pos += batch.size
        kids = evaluate(batch)
        parts.append(kids)
        if pos >= C or np.any(kids.levels >= opts.goal.level):
            return _join(parts, pos)
        # the metric is per child; only H's normalization spans them all
        u_alive = np.concatenate([u[k.idx[k.alive]] for k in parts])
        if u_alive.size >= B and pos >= max(2 * B, LAZY_MIN_SAMPLE):
            key = pruning_keys(u_alive,
                               np.concatenate([k.cost for k in parts]),
                               opts.pruning_alpha)
            kth = np.partition(key, key.size - B)[key.size - B]
            if (1.0 - opts.pruning_alpha / 2.0) * u[order[pos]] < kth:
                return _join(parts, pos)
        if u_alive.size < B:
            chunk *= 2   # most children fail: fewer, larger batches


#: draws sorted at once by :class:`_FallingOrder` (more: as they are read)
SORT_AT_ONCE = 1 << 17


class _FallingOrder:
    """``np.argsort(-u, kind='stable')``, index by index the same, but for
    more than SORT_AT_ONCE draws built as it is read: the draws at or above
    a threshold (chosen so that about 1.5 times the children asked for lie
    above it; the draws are uniform) sorted alone, then the next ones. A
    lazy depth reads a few batches of B of its children, not all: sorting
    ten million draws would take seconds, with no clock check inside."""

    def __init__(self, u):
        self.u = u
        if u.size <= SORT_AT_ONCE:
            self.done = np.argsort(-u, kind='stable')
            self.rest = np.empty(0, dtype=self.done.dtype)
        else:
            self.done = np.empty(0, dtype=np.intp)
            self.rest = np.arange(u.size)   # ascending: ties keep index order
        self.threshold = 1.0                # every draw in rest is below it

    def _extend(self, upto: int) -> None:
        while self.done.size < upto and self.rest.size:
            need = upto - self.done.size
            t = self.threshold * max(0.0, 1.0 - 1.5 * need / self.rest.size)
            take = self.u[self.rest] >= t
            seg = self.rest[take]
            seg = seg[np.argsort(-self.u[seg], kind='stable')]
            self.done = np.concatenate([self.done, seg])
            self.rest = self.rest[~take]
            self.threshold = t

    def __getitem__(self, key):
        if isinstance(key, slice):
            self._extend(self.u.size if key.stop is None else key.stop)
        else:
            self._extend(int(key) + 1)
        return self.done[key]


def _whole(simulate, assess):
    def run(batch):
        q, dq, ok, goal_time, counts = simulate(batch)
        return assess(batch[ok], q[ok], dq[ok], goal_time[ok], counts[ok])
    return run


class _Stopped(Exception):
    """The search stops within a depth: ``reason`` 'timeout' (max_time ran
    out) or 'cancelled' (``should_stop()`` answered true)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def search(robot: Robot, q0, dq0, opts: SearchOptions, *, seed: int = 0,
           params: Optional[kernels.ChainParams] = None,
           should_stop=None, progress=None) -> SearchResult:
    """Run Algorithm 1 from (q0, dq0); same seed, same result.

    ``opts.max_time`` (s of wall time from this call) and ``should_stop()``
    (optional, to cancel) are checked before each depth, between the
    pieces of NODE_CHUNK nodes whose PFL maps a depth computes, and between
    the pieces (about CHUNK_SECONDS each) in which its children are
    simulated: the search ends within a piece of either once the time is
    up, with stop_reason 'timeout' and the path to the best leaf of the
    last whole depth. ``progress`` (optional) is called with a
    ``progress.PlanProgress`` (phase 'search') after each piece.
    """
    opts.validate()
    t_start = time.perf_counter()
    p = params or kernels.chain_params(robot)
    point, coords = PLANNING_TASKS[opts.task]
    if len(coords) > robot.actuated.size:
        raise ValueError(f'task: {opts.task} has {len(coords)} coordinates but '
                         f'{robot.pattern} only {robot.actuated.size} '
                         f'actuator(s): the rank condition (5) cannot hold')
    rng = np.random.default_rng(seed)
    n = robot.n
    limits = (1.0 - opts.torque_margin) * p.torque_limits
    lower, upper = -p.position_limits.copy(), p.position_limits.copy()
    if opts.whirl_limit or opts.goal.level >= 2:
        wl, wu = whirl_bounds(n)
        lower, upper = np.maximum(lower, wl), np.minimum(upper, wu)
    offsets = _action_offsets(opts)
    B = opts.leaves_per_depth
    e_goal = kernels.upright_energy(p)
    r_straight = robot.straight_com_radius()
    stats = SearchStats()
    # Aim inside the goal, so that a controller tracking the plan with a small
    # error still reaches the goal itself.
    g = opts.goal
    aim = replace(g, theta_tolerance=g.theta_tolerance * (1 - opts.goal_headroom),
                  radius_fraction=g.radius_fraction + (1 - g.radius_fraction)
                  * opts.goal_headroom / 2)
    # the goal is tested along each step in the kernel (a chain passes
    # through the goal region between knots far more often than at one)
    goal_test = kernels.goal_vector(
        aim.theta_tolerance, aim.radius_fraction * r_straight,
        aim.straight_tolerance if g.level >= 3 else np.inf,
        aim.speed_tolerance if g.level >= 3 else np.inf)

    q = np.asarray(q0, dtype=float)[None, :].copy()
    dq = np.asarray(dq0, dtype=float)[None, :].copy()
    winding = np.abs(q)
    # tree[d] = (parent index, tau (n,), v (p,), q, dq, winding, duration,
    # RK4 substeps of the segment) of the nodes kept at depth d
    tree = []
    best = None
    message, reason = '', ''
    deadline = t_start + opts.max_time
    chunk = FIRST_CHUNK
    for depth in range(1, opts.depth_limit + 1):
        if time.perf_counter() > deadline:
            message = (f'timed out after {opts.max_time:.1f} s at depth '
                       f'{depth - 1}')
            reason = 'timeout'
            break
        if should_stop is not None and should_stop():
            message, reason = 'cancelled', 'cancelled'
            break
        watch = _DepthWatch(stats, depth, opts.depth_limit, t_start,
                            deadline, should_stop, progress, chunk)
        try:
            v, tau_a, feasible = _candidates(p, opts, q, dq, point, coords,
                                             offsets, limits, watch)
            stats.candidates += feasible.size
            parent, action = np.nonzero(feasible)
            stats.children_feasible += parent.size
            # Algorithm 2's uniform draws, one per child, before any
            # simulation
            u = rng.uniform(size=parent.size)
            # (the arrays are bound now: the names change at the next depth)
            simulate = (
                lambda idx, q=q, dq=dq, parent=parent, action=action,
                tau_a=tau_a: kernels.simulate_batch(
                    p, q[parent[idx]], dq[parent[idx]],
                    _torques(n, p.actuated, tau_a, parent[idx],
                             action[idx]),
                    duration=opts.step_duration, substep=opts.substep,
                    integrator=opts.integrator, tolerance=opts.tolerance,
                    angle_step=opts.substep_angle, lower=lower, upper=upper,
                    max_speed=opts.max_joint_speed or np.inf,
                    goal=goal_test, goal_dt=GOAL_CHECK_PERIOD))
            assess = (
                lambda idx, q_new, dq_new, goal_time, counts,
                wind=winding[parent]:
                _assess(p, opts, aim, idx, q_new, dq_new, goal_time, counts,
                        wind[idx], e_goal, r_straight))
            kids = _evaluate_depth(opts, B, u, simulate, assess, watch)
        except _Stopped as stop:
            stats.children_simulated += watch.children
            reason = stop.reason
            message = 'cancelled' if reason == 'cancelled' else (
                f'timed out after {opts.max_time:.1f} s at depth '
                f'{depth - 1} (within depth {depth})')
            break
        stats.children_simulated += kids.simulated
        chunk = watch.chunk
        if kids.idx.size == 0:
            message = f'no feasible child at depth {depth}: NO PATH'
            reason = 'no_children'
            break
        parent, action = parent[kids.idx], action[kids.idx]
        tau = _torques(n, p.actuated, tau_a, parent, action)
        u = u[kids.idx]
        q_new, dq_new, wind_new = kids.q, kids.dq, kids.wind
        goal_time, counts, levels = kids.goal_time, kids.counts, kids.levels
        v_new = v[parent, action]
        reached = np.nonzero(levels >= opts.goal.level)[0]
        stats.depth_reached = depth
        if reached.size:
            err = np.abs(wrap(kids.y[reached, 0] - np.pi))
            order = np.lexsort((err, -levels[reached]))
            pick = reached[order[0]]
            tree.append((parent[[pick]], tau[[pick]], v_new[[pick]],
                         q_new[[pick]], dq_new[[pick]], wind_new[[pick]],
                         goal_time[[pick]], counts[[pick]]))
            stats.nodes_per_depth.append(1)
            best = 0
            message = (f'reached goal level {int(levels[pick])} '
                       f'({LEVEL_NAMES[int(levels[pick])]}) at depth {depth}')
            reason = 'goal'
            break
        # children stopped at a goal they do not fully meet end here
        alive = kids.alive
        if alive.size == 0:
            message = f'no child left at depth {depth}: NO PATH'
            reason = 'no_children'
            break
        parent, tau, v_new = parent[alive], tau[alive], v_new[alive]
        q_new, dq_new, wind_new = q_new[alive], dq_new[alive], wind_new[alive]
        counts = counts[alive]
        cost = kids.cost
        if alive.size > B:
            sel = prune(u[alive], cost, B, opts.pruning_alpha)
        else:
            sel = np.arange(alive.size)
        tree.append((parent[sel], tau[sel], v_new[sel], q_new[sel],
                     dq_new[sel], wind_new[sel],
                     np.full(sel.size, opts.step_duration), counts[sel]))
        stats.nodes_per_depth.append(sel.size)
        best = int(np.argmin(cost[sel]))
        q, dq, winding = q_new[sel], dq_new[sel], wind_new[sel]
    else:
        message = f'depth limit {opts.depth_limit} reached without the goal'
        reason = 'depth_limit'
    stats.wall_time = time.perf_counter() - t_start
    return _path(robot, p, opts, tree, best, np.asarray(q0, float),
                 np.asarray(dq0, float), stats, message, reason, r_straight)


def _candidates(p, opts, q, dq, point, coords, offsets, limits, watch):
    """The actions of every node of a depth (nodes, N^p, p), their actuated
    torques (nodes, N^p, l) and which are within the limits: in pieces of
    NODE_CHUNK nodes, ``watch.check()`` between them."""
    parts = []
    for start in range(0, max(q.shape[0], 1), NODE_CHUNK):
        if start:
            watch.check()
        qc, dqc = q[start:start + NODE_CHUNK], dq[start:start + NODE_CHUNK]
        maps = kernels.node_maps(p, qc, dqc, point=point, coords=coords,
                                 law=opts.law, damping=opts.damping)
        if opts.action_grid == 'least_torque':
            v = maps.least_torque_actions()[:, None, :] + offsets[None]
        elif opts.action_grid == 'feasible':
            # centred on the least-torque action and stretched, per node and
            # task axis, to the extent the torque limits allow along it
            # (action_half_width is then a fraction of that extent)
            centre = maps.least_torque_actions()
            rest = np.abs(np.einsum('blp,bp->bl', maps.G, centre) + maps.g)
            room = np.maximum(limits - rest, 0.0)[:, :, None]
            extent = np.min(room / np.maximum(np.abs(maps.G), 1e-12), axis=1)
            v = centre[:, None, :] + offsets[None] * extent[:, None, :]
        else:
            v = np.broadcast_to(offsets, (qc.shape[0],) + offsets.shape)
        tau_a = np.einsum('blp,bap->bal', maps.G, v) + maps.g[:, None, :]
        parts.append((v, tau_a))
    if len(parts) == 1:
        v, tau_a = parts[0]
    else:
        v = np.concatenate([a for a, _ in parts])
        tau_a = np.concatenate([b for _, b in parts])
    return v, tau_a, np.all(np.abs(tau_a) <= limits, axis=2)


def _torques(n, actuated, tau_a, parent, action):
    """(C, n) torques of candidates (parent, action): 0 on passive joints."""
    tau = np.zeros((parent.size, n))
    tau[:, actuated] = tau_a[parent, action]
    return tau


class _DepthWatch:
    """One depth's clock, cancel and progress (see :func:`_evaluate_depth`):
    :meth:`evaluator` simulates and assesses a batch of children in pieces
    (MIN_CHUNK to MAX_CHUNK children, about CHUNK_SECONDS each), reports
    progress after each, and before each raises :class:`_Stopped` when the
    deadline has passed or ``should_stop()`` says so (a depth's last piece
    is followed by the check before the next depth)."""

    def __init__(self, stats, depth, depth_limit, t_start, deadline,
                 should_stop, progress, chunk=FIRST_CHUNK):
        self.stats, self.depth, self.depth_limit = stats, depth, depth_limit
        self.t_start, self.deadline = t_start, deadline
        self.should_stop = should_stop
        self.progress = progress
        self.children = 0             # simulated at this depth so far
        self.best_metric = NAN
        self.goal_distance = NAN
        self.chunk = chunk            # children in the next piece

    def check(self):
        """Raise :class:`_Stopped` past the deadline or when cancelled."""
        if time.perf_counter() > self.deadline:
            raise _Stopped('timeout')
        if self.should_stop is not None and self.should_stop():
            raise _Stopped('cancelled')

    def evaluator(self, simulate, assess):
        def run(idx):
            parts = []
            pos = 0
            while True:
                self.check()
                piece = idx[pos:pos + self.chunk]
                t0 = time.perf_counter()
                q, dq, ok, goal_time, counts = simulate(piece)
                took = time.perf_counter() - t0
                pos += piece.size
                self.children += piece.size
                kids = assess(piece[ok], q[ok], dq[ok], goal_time[ok],
                              counts[ok])
                parts.append(kids)
                self._report(kids)
                if piece.size >= MIN_CHUNK:   # (a rate worth the name)
                    rate = piece.size / max(took, 1e-6)
                    self.chunk = int(min(MAX_CHUNK, max(
                        MIN_CHUNK, rate * CHUNK_SECONDS)))
                if pos >= idx.size:
                    break
            return parts[0] if len(parts) == 1 else _join(parts, 0)
        return run

    def _report(self, kids):
        if self.progress is None:
            return
        if kids.cost.size:
            self.best_metric = _least(self.best_metric, np.min(kids.cost))
        if kids.y.shape[0]:
            self.goal_distance = _least(
                self.goal_distance,
                np.min(np.abs(wrap(kids.y[:, 0] - np.pi))))
        report(self.progress, phase='search', depth=self.depth,
               depth_limit=self.depth_limit, best_metric=self.best_metric,
               goal_distance=self.goal_distance,
               children_simulated=(self.stats.children_simulated
                                   + self.children),
               elapsed=time.perf_counter() - self.t_start)


def _least(a: float, b) -> float:
    """min(a, b), a NaN (none yet) never the answer unless both are."""
    b = float(b)
    if b != b:
        return a
    return b if not a <= b else a


def _path(robot, p, opts, tree, leaf, q0, dq0, stats, message, reason,
          r_straight):
    """Walk parents back from ``leaf`` at the last depth to the root."""
    n, pdim = robot.n, opts.task_dim
    qs, dqs, taus, vs, durations, subs = [], [], [], [], [], []
    idx = leaf
    for parent, tau, v, q, dq, _, duration, count in reversed(tree):
        qs.append(q[idx])
        dqs.append(dq[idx])
        taus.append(tau[idx])
        vs.append(v[idx])
        durations.append(duration[idx])
        subs.append(count[idx])
        idx = parent[idx]
    qs.append(q0)
    dqs.append(dq0)
    Q = np.array(qs[::-1]).reshape(-1, n)
    V = np.array(dqs[::-1]).reshape(-1, n)
    T = np.array(taus[::-1]).reshape(-1, n)
    A = np.array(vs[::-1]).reshape(-1, pdim)
    winding = np.max(np.abs(Q), axis=0)
    y, _, _, _ = kernels.point_polar_batch(p, Q[-1:], V[-1:], 'com',
                                           ('angle', 'radius'))
    level = int(goal_levels(opts.goal, y[:, 0], y[:, 1], r_straight,
                            Q[-1:], V[-1:], winding[None])[0])
    found = level >= opts.goal.level
    t = np.concatenate([[0.0], np.cumsum(durations[::-1])])
    return SearchResult(found=found, level=level, message=message,
                        stop_reason=reason, t=t,
                        substeps=np.array(subs[::-1], dtype=int), q=Q,
                        dq=V, tau=T, v=A, stats=stats, options=opts,
                        winding=winding,
                        goal_error=float(abs(wrap(y[0, 0] - np.pi))))
