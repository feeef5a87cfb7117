"""The planner node's parameters, as one schema (no rclpy beyond the schema
type), and the options a request starts from.

:data:`PLANNER_PARAMETERS` lists every parameter the node declares besides
``robot.*``: ``seed``, ``attempts``, ``search.*`` (SearchOptions), ``goal.*``
(GoalSpec), ``verify.*`` and ``verify.gains.*`` (VerifyOptions and the
TrackingGains of its closed-loop check), ``feedback.*`` (FeedbackOptions),
``refine.*`` (ShootingOptions and RefineOptions) and ``balance.*``
(BalanceOptions). Defaults come from those dataclasses (``search.*`` from
:data:`NODE_DEFAULTS`); ranges and choices where the options have them.

None of them is read-only: the node builds a request's options from the
parameters' values when the request arrives, so a change applies from the
next request on (a search in progress keeps the options it started with).
:func:`node_options` turns the values into options and raises ValueError
naming the parameter (``search.substep: must not exceed step_duration``);
the node calls it at start-up and before it accepts a change at run time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Dict, Mapping, Optional, Tuple

from tspfl_core.goals import GoalSpec
from tspfl_core.task_space import PLANNING_TASKS
from tspfl_core.tracking import TrackingGains
from tspfl_planner.balanced import BalanceOptions
from tspfl_planner.feedback import FeedbackOptions
from tspfl_planner.planning import VerifyOptions
from tspfl_planner.refine import RefineOptions
from tspfl_planner.search import SearchOptions
from tspfl_planner.shooting import MULTIPLIER_STEPS, ShootingOptions
from tspfl_ros.parameters import Param

#: Defaults of this node (the tuned settings); config/<robot>.yaml overrides.
NODE_DEFAULTS = SearchOptions(max_time=60.0)

#: the largest seed a request or the ``seed`` parameter may give: seeds
#: ``seed .. seed + attempts - 1`` must fit the plan message's int64
MAX_SEED = 2 ** 63 - 1 - 100

SEARCH = {   # name: (description, low, high, choices)
    'task': ("task space: 'com_polar' (theta_com, r_com), 'theta_com' or "
             "'theta_end'", None, None, tuple(sorted(PLANNING_TASKS))),
    'actions_per_dim': ('N, task accelerations per task coordinate', 1, 101,
                        ()),
    'depth_limit': ('D, largest search depth (steps of step_duration)', 1,
                    100000, ()),
    'branching': ('K: leaves kept per depth B = K N^p when nodes_per_depth '
                  '= 0, in (0, 1000]', 0.0, 1000.0, ()),
    'nodes_per_depth': ('B, leaves kept per depth (0 = K N^p)', 0, 1000000,
                        ()),
    'step_duration': ('s, dT: how long each action is held, in (0, 5]', 0.0,
                      5.0, ()),
    'integrator': ("'dopri5' (Dormand-Prince 5(4), error-controlled) or "
                   "'rk4' (fixed substeps)", None, None, ('dopri5', 'rk4')),
    'tolerance': ("rad and rad/s, dopri5's largest local error per step, in "
                  "(0, 0.1]", 0.0, 0.1, ()),
    'substep': ('s, longest integration step inside dT, in (0, 1], at most '
                'step_duration', 0.0, 1.0, ()),
    'substep_angle': ('rad a joint may turn in one RK4 step (rk4 only: '
                      'shorter steps for fast joints; > 0)', 0.0, None, ()),
    'law': ("'min_torque' (Theorem 2, least-torque null space) or "
            "'min_norm' (Theorem 1, the paper's)", None, None,
            ('min_torque', 'min_norm')),
    'action_grid': ("'least_torque' (grid centred per node on its "
                    "least-torque action), 'feasible' (that grid stretched "
                    "per node to the torque-feasible extent) or 'fixed' (the "
                    "paper's)", None, None,
                    ('least_torque', 'feasible', 'fixed')),
    'action_half_width': ('rad/s^2 and m/s^2 per task coordinate: half '
                          'width of the action grid (one per task '
                          'coordinate)', 0.0, None, ()),
    'damping': ('lambda of the damped pseudo-inverse near rank loss', 0.0,
                None, ()),
    'torque_margin': ('fraction of each torque limit held back for '
                      'feedback, in [0, 1)', 0.0, 1.0, ()),
    'pruning_alpha': ('alpha of Algorithm 2, in (0, 1]', 0.0, 1.0, ()),
    'energy_weight': ('metric weight of |E - E_goal| / E_goal', 0.0, None,
                      ()),
    'energy': ("E in the metric: 'total' (the paper's), 'com' (the energy "
               "of the COM's motion alone: whirling links do not count) or "
               "'both' (their mean)", None, None, ('total', 'com', 'both')),
    'posture_weight': ('metric weight of the base-weighted |q_i| / pi, '
                       'i >= 2', 0.0, None, ()),
    'whirl_limit': ('forbid |q_i| > pi (i >= 2) along every step', None,
                    None, ()),
    'max_joint_speed': ('rad/s, forbid faster joints along every step (0 = '
                        'no limit)', 0.0, None, ()),
    'max_time': ('s, default wall-clock budget of a request (all attempts, '
                 'search and checks together), in (0, 86400]', 0.0, 86400.0,
                 ()),
    'evaluation': ("'all' (the paper's: every child simulated and "
                   "goal-tested) or 'lazy' (only the children Algorithm 2 "
                   "could keep)", None, None, ('all', 'lazy')),
    'goal_headroom': ('the search aims at theta_tolerance * (1 - this) (and '
                      'a slightly larger r_com), in [0, 1)', 0.0, 1.0, ()),
    'internal_weight': ("metric weight of (E - E_com) / E_goal, the energy "
                        "of the links' motion about the COM (0 = none)", 0.0,
                        None, ()),
    'goal_weight': ('metric weight of the COM angle and r_com shortfall '
                    'near the goal energy (0 = the paper\'s metric)', 0.0,
                    None, ()),
}
GOAL = {
    'level': ('goal level planned for by default: 1, 2, 3 or 4 (balanced: '
              'trajectory optimization to the upright at rest from the '
              'warm starts of refine.guesses)', 1, 4, ()),
    'theta_tolerance': ('rad, |theta_com - pi| accepted as upright (> 0)',
                        0.0, None, ()),
    'radius_fraction': ('of the straight chain r_com, least accepted r_com '
                        '(> 0)', 0.0, None, ()),
    'straight_tolerance': ('rad, |q_i| (i >= 2) accepted as straight (level '
                           '3; > 0)', 0.0, None, ()),
    'speed_tolerance': ("rad/s, |q_i'| accepted as slow (level 3; > 0)", 0.0,
                        None, ()),
}
VERIFY = {
    'fine_step': ('s, Pinocchio RK4 step of both plan checks', 0.0, None,
                  ()),
    'segment_tolerance': ('rad and rad/s, allowed knot mismatch of a '
                          'segment', 0.0, None, ()),
    'closed_loop': ('run the closed-loop check before answering', None, None,
                    ()),
    'control_period': ('s, tracking-law period in the closed-loop check (a '
                       'multiple of fine_step)', 0.0, None, ()),
    'hold': ('s, time after the plan kept in the closed-loop check', 0.0,
             None, ()),
}
FEEDBACK = {
    'enabled': ("design each plan's own feedback, a time-varying LQR on the "
                'whole state (used by the closed-loop check and the '
                'controller instead of PD on y along the plan)', None, None,
                ()),
    'q_weight': ('1/rad^2, LQR cost of joint-angle error', 0.0, None, ()),
    'dq_weight': ('s^2/rad^2, LQR cost of joint-rate error', 0.0, None, ()),
    'torque_weight': ('1/(N m)^2, LQR cost of the torque the feedback adds',
                      0.0, None, ()),
    'regularization': ('LQR cost of the task acceleration itself (keeps the '
                       'problem well posed where torque costs nothing)', 0.0,
                       None, ()),
}
GAINS = {
    'kp': ('1/s^2, PD on the task coordinates y (closed-loop check)', None,
           None, ()),
    'kd': ('1/s, PD on y', None, None, ()),
    'kp_joint': ('1/s^2, null-space PD toward the planned actuated joints',
                 None, None, ()),
    'kd_joint': ('1/s, null-space PD toward the planned actuated joints',
                 None, None, ()),
    'feedforward': ("add the plan's torque as feed-forward", None, None, ()),
    'damping': ('lambda of the damped pseudo-inverse of Jbar near rank loss',
                0.0, None, ()),
}
# refine.* and balance.* (goal level 4 only): descriptions only; their
# options' own validate() says what is allowed
REFINE = {
    'interval': 's, each optimized torque is held this long',
    'substeps': 'RK4 steps per interval in the final solve',
    'coarse_substeps': 'RK4 steps per interval in the first solves '
                       '(cheaper; the final solve uses substeps)',
    'torque_margin': 'fraction of each torque limit the optimized motion '
                     'leaves to feedback, in [0, 1)',
    'rate_weight': 's^2/rad^2, cost weight of the absolute link rates',
    'tolerance': "IPOPT's convergence tolerance",
    'max_iterations': 'IPOPT iterations per solve',
    'threads': "threads evaluating the intervals' derivatives",
    'multiplier_step': ("IPOPT's alpha_for_y, the step of the constraints' "
                        "multipliers ('min-dual-infeas': fewest iterations "
                        "on most robots; 'primal': IPOPT's default)",
                        None, None, MULTIPLIER_STEPS),
    'feasible_tolerance': 'rad and rad/s: a solve stops at the first '
                          'iterate whose knot defects are all below this '
                          '(0 = run IPOPT to its own optimality test)',
    'unwound': 'end as goal level 2 allows: relative joints within +-pi, '
               'the base within +-2 pi (the COM rises once)',
    'linear_duration': 's, horizon of the straight-line guess',
    'guesses': "warm starts tried in order: 'plan' (the planner's last "
               "plan, from its state nearest the start: re-plans), "
               "'search' (the search's plan) and 'linear' (a straight "
               "line to the upright)",
    'max_joint_speed': 'rad/s, bound on every |q_i\'| of the optimized '
                       'motion, checked at every step of the segment '
                       'check (0 = none)',
    'stage_tolerance': 'rad and rad/s: knot defects at which the first '
                       'solves stop (they only warm-start the next)',
    'bound_margin': 'rad kept inside the unwound bounds for the tracking '
                    'error',
}
BALANCE = {
    'hold_time': 's of balancing after the plan in the closed-loop check',
    'hold_region': 'rad and rad/s: the controller balances while every '
                   '|q_i - q_i*| and |q_i\'| stays below this',
    'q_weight': '1/rad^2, LQR cost of joint-angle error (plan and hold)',
    'dq_weight': 's^2/rad^2, LQR cost of joint-rate error',
    'torque_weight': '1/(N m)^2, LQR cost of feedback torque',
}


def _value(x):
    """A dataclass default as a parameter default."""
    if isinstance(x, tuple):
        return [v if isinstance(v, str) else float(v) for v in x]
    return x


def _group(prefix: str, obj, table) -> Tuple[Param, ...]:
    out = []
    for f in fields(obj):
        if f.name not in table:
            continue
        entry = table[f.name]
        desc, low, high, choices = (entry, None, None, ()) \
            if isinstance(entry, str) else entry
        default = _value(getattr(obj, f.name))
        if isinstance(default, float) or (isinstance(default, list)
                                          and default
                                          and isinstance(default[0], float)):
            low = None if low is None else float(low)
            high = None if high is None else float(high)
        out.append(Param(f'{prefix}.{f.name}', default, desc, low=low,
                         high=high, choices=choices, read_only=False))
    return tuple(out)


#: every planner parameter besides robot.* (tspfl_ros.robot_params)
PLANNER_PARAMETERS: Tuple[Param, ...] = (
    Param('seed', 0, 'seed used when a request leaves it at 0 (the attempts '
          'use seed, seed + 1, ...)', low=0, high=MAX_SEED, read_only=False),
    Param('attempts', 3, 'searches with seeds seed, seed+1, ... until one '
          'plan passes both checks, within the time budget', low=1, high=100,
          read_only=False),
    *_group('search', NODE_DEFAULTS, SEARCH),
    *_group('goal', GoalSpec(), GOAL),
    *_group('verify', VerifyOptions(), VERIFY),
    *_group('verify.gains', TrackingGains(), GAINS),
    *_group('feedback', FeedbackOptions(), FEEDBACK),
    *_group('refine', ShootingOptions(), REFINE),
    *_group('refine', RefineOptions(), REFINE),
    *_group('balance', BalanceOptions(), BALANCE),
    Param('library.enabled', True, 'answer a request the plan library has '
          'seen (same robot, start, settings and seed) with its kept plan '
          'at once; verified plans are kept in memory and under '
          '$TSPFL_CACHE_DIR/plans', read_only=False),
    Param('library.capacity', 32, 'plans the library keeps (the newest)',
          low=1, high=100000, read_only=False),
)


@dataclass(frozen=True)
class NodeOptions:
    """What a request starts from: the node's parameters as options."""
    search: SearchOptions
    verify: VerifyOptions
    balance: BalanceOptions
    seed: int
    attempts: int
    library: bool = True            # answer repeated requests from it
    library_capacity: int = 32


_PREFIXES = ('search.', 'goal.', 'verify.', 'feedback.', 'refine.',
             'balance.')


def _sub(values: Mapping[str, Any], prefix: str, table) -> Dict[str, Any]:
    out = {}
    for name in table:
        key = f'{prefix}.{name}'
        if key in values:
            v = values[key]
            out[name] = tuple(v) if isinstance(v, (list, tuple)) or \
                hasattr(v, 'tolist') else v
    return out


def node_options(values: Mapping[str, Any]) -> NodeOptions:
    """The options of the parameter values ``values`` (name -> value, as
    declared). Raises ValueError naming the parameter that is not allowed,
    alone or with the others (``search.substep`` longer than
    ``search.step_duration``, say)."""
    def named(prefix, build):
        try:
            return build()
        except (ValueError, TypeError) as exc:
            text = str(exc)
            head = text.split(':', 1)[0]
            if head.startswith(_PREFIXES):
                raise ValueError(text) from None
            if head == 'goal_level':
                raise ValueError(f'goal.level:{text.split(":", 1)[1]}') \
                    from None
            raise ValueError(f'{prefix}.{text}') from None

    goal = named('goal', lambda: GoalSpec(**_sub(values, 'goal', GOAL)))
    named('goal', goal.validate)
    search = named('search', lambda: NODE_DEFAULTS.with_overrides(
        goal=goal, **_sub(values, 'search', SEARCH)).validate())
    gains = TrackingGains(**_sub(values, 'verify.gains', GAINS))
    for name in ('kp', 'kd', 'kp_joint', 'kd_joint', 'damping'):
        x = getattr(gains, name)
        if not math.isfinite(x) or (name == 'damping' and x < 0):
            raise ValueError(f'verify.gains.{name}: must be finite'
                             + (' and >= 0' if name == 'damping' else '')
                             + f', got {x!r}')
    feedback = FeedbackOptions(**_sub(values, 'feedback', FEEDBACK))
    verify = named('verify', lambda: VerifyOptions(
        gains=gains, feedback=feedback,
        **_sub(values, 'verify', VERIFY)).validate())
    shooting_names = {f.name for f in fields(ShootingOptions)}
    refine_values = _sub(values, 'refine', REFINE)
    shooting = {k: v for k, v in refine_values.items() if k in shooting_names}
    refine = {k: v for k, v in refine_values.items()
              if k not in shooting_names}
    balance = named('balance', lambda: BalanceOptions(
        refine=RefineOptions(shooting=ShootingOptions(**shooting), **refine),
        **_sub(values, 'balance', BALANCE)).validate())
    seed = int(values.get('seed', 0))
    attempts = int(values.get('attempts', 3))
    if not 0 <= seed <= MAX_SEED:
        raise ValueError(f'seed: must be in [0, {MAX_SEED}], got {seed}')
    if not 1 <= attempts <= 100:
        raise ValueError(f'attempts: must be in [1, 100], got {attempts}')
    capacity = int(values.get('library.capacity', 32))
    if not 1 <= capacity <= 100000:
        raise ValueError(f'library.capacity: must be in [1, 100000], got '
                         f'{capacity}')
    return NodeOptions(search, verify, balance, seed, attempts,
                       bool(values.get('library.enabled', True)), capacity)


def default_values() -> Dict[str, Any]:
    """name -> default of every parameter in the schema."""
    return {p.name: p.default for p in PLANNER_PARAMETERS}


def find(name: str) -> Optional[Param]:
    for p in PLANNER_PARAMETERS:
        if p.name == name:
            return p
    return None
