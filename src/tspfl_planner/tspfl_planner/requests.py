"""A planning request (the PlanSwingUp service request or action goal:
the same fields) checked field by field, and turned into what
``planning.plan_swing_up`` takes (no rclpy).

Every value a field's type allows is either accepted or refused with a
ValueError whose message starts with the field's name: 0 in an optional
field means the node's parameter; the rest must lie in the range the
search supports (:data:`REQUEST_FIELDS`, the same as ``SearchOptions.
validate``'s) and, with the node's other options, give valid options (a
``step_duration`` shorter than the node's ``search.substep``, say, is
refused naming ``step_duration``). The start state must have one value per
joint (or none: at rest), each finite and at most
``planning.MAX_START_ANGLE`` rad and ``planning.MAX_START_SPEED`` rad/s in
magnitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Tuple

import numpy as np

from tspfl_core.model import Robot
from tspfl_planner.planner_parameters import MAX_SEED, NodeOptions
from tspfl_planner.planning import validate_start
from tspfl_planner.search import MAX_CHILDREN_PER_DEPTH, SearchOptions


@dataclass(frozen=True)
class Field:
    """A numeric override: 0 = the node's parameter; otherwise within
    [low, high], an end excluded where ``open_low``/``open_high``."""
    name: str              # request field
    option: str            # SearchOptions field it overrides
    integer: bool
    low: float
    high: float
    open_low: bool = False
    open_high: bool = False
    unit: str = ''

    def range_text(self) -> str:
        lo = '(' if self.open_low else '['
        hi = ')' if self.open_high else ']'
        unit = f' {self.unit}' if self.unit else ''
        return f'{lo}{self.low:g}, {self.high:g}{hi}{unit}'

    def check(self, value):
        """The override (None for 0: the node's own), or ValueError."""
        if self.integer:
            if isinstance(value, bool) or not float(value).is_integer():
                raise ValueError(f'{self.name}: must be an integer, got '
                                 f'{value!r}')
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'{self.name}: must be finite, got {value}')
        if value == 0:
            return None
        below = value <= self.low if self.open_low else value < self.low
        above = value >= self.high if self.open_high else value > self.high
        if below or above:
            raise ValueError(f'{self.name}: must be 0 (the node\'s '
                             f'search.{self.option}) or in '
                             f'{self.range_text()}, got {value!r}')
        return value


#: the request's numeric overrides, with the ranges SearchOptions allows
REQUEST_FIELDS: Tuple[Field, ...] = (
    Field('max_planning_time', 'max_time', False, 0.0, 86400.0,
          open_low=True, unit='s'),
    Field('depth_limit', 'depth_limit', True, 1, 100000),
    Field('actions_per_dim', 'actions_per_dim', True, 1, 101),
    Field('nodes_per_depth', 'nodes_per_depth', True, 1, 1000000),
    Field('step_duration', 'step_duration', False, 0.0, 5.0, open_low=True,
          unit='s'),
    Field('pruning_alpha', 'pruning_alpha', False, 0.0, 1.0, open_low=True),
    Field('torque_margin', 'torque_margin', False, 0.0, 1.0,
          open_high=True),
)

#: the request's goal levels (0 = the node's goal.level)
GOAL_LEVELS = (0, 1, 2, 3, 4)


@dataclass(frozen=True)
class Request:
    """A checked request: what ``plan_swing_up`` takes."""
    q0: np.ndarray
    dq0: np.ndarray
    search: SearchOptions
    seed: int


def _int(req, name) -> int:
    value = getattr(req, name)
    if isinstance(value, bool) or not float(value).is_integer():
        raise ValueError(f'{name}: must be an integer, got {value!r}')
    return int(value)


def options_for(req, robot: Robot, node: NodeOptions) -> Request:
    """The checked request ``req`` (any object with PlanSwingUp's request
    fields) for ``robot`` and the node's options ``node``. Raises
    ValueError whose message starts with the name of the field refused."""
    q0, dq0 = validate_start(robot, _floats(req, 'start_position'),
                             _floats(req, 'start_velocity'))
    overrides = {}
    for f in REQUEST_FIELDS:
        value = f.check(getattr(req, f.name))
        if value is not None:
            overrides[f.option] = value
    level = _int(req, 'goal_level')
    if level not in GOAL_LEVELS:
        raise ValueError(f'goal_level: must be 0 (the node\'s goal.level), '
                         f'1, 2, 3 or 4, got {level}')
    opts = node.search
    if level:
        overrides['goal'] = replace(opts.goal, level=level)
    seed = _int(req, 'seed')
    last = MAX_SEED - node.attempts + 1
    if not 0 <= seed <= last:
        raise ValueError(f'seed: must be 0 (the node\'s seed parameter) or '
                         f'in [1, {last}] (the attempts use seed, seed + 1, '
                         f'..., {node.attempts} of them), got {seed}')
    opts = _combined(opts, overrides)
    return Request(q0, dq0, opts, seed or node.seed)


def _floats(req, name):
    values = list(getattr(req, name))
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f'{name}: must hold numbers, got {v!r}')
    return values


#: SearchOptions field -> the request field that overrides it
_FIELD_OF = {f.option: f.name for f in REQUEST_FIELDS}


def _combined(opts: SearchOptions, overrides) -> SearchOptions:
    """``opts`` with the overrides, validated together; a refusal names
    the request fields that led to it."""
    out = opts.with_overrides(**overrides)
    children = out.leaves_per_depth * out.actions_per_dim ** out.task_dim
    if children > MAX_CHILDREN_PER_DEPTH:
        named = [n for n in ('nodes_per_depth', 'actions_per_dim')
                 if n in overrides] or ['nodes_per_depth']
        raise ValueError(
            f'{", ".join(named)}: B N^p = {out.leaves_per_depth} x '
            f'{out.actions_per_dim}^{out.task_dim} = {children} children per '
            f'depth, more than the {MAX_CHILDREN_PER_DEPTH:.0e} a depth may '
            f'hold')
    try:
        return out.validate()
    except ValueError as exc:
        text = str(exc)
        head = text.split(':', 1)[0]
        if head in _FIELD_OF and _FIELD_OF[head] in _requested(overrides):
            raise ValueError(f'{_FIELD_OF[head]}:{text.split(":", 1)[1]}') \
                from None
        asked = sorted(_requested(overrides)) or ['(no override)']
        raise ValueError(f'{", ".join(asked)}: with the node\'s '
                         f'search.{text}') from None


def _requested(overrides):
    return {_FIELD_OF.get(k, 'goal_level') for k in overrides}


def describe(request: Request) -> str:
    """One line for the node's log."""
    return (f'planning from q0={np.round(request.q0, 3).tolist()} to level '
            f'{request.search.goal.level} (seed {request.seed}, at most '
            f'{request.search.max_time:.1f} s)')


def field_names() -> Tuple[str, ...]:
    """Every field of a request, in the .srv's order."""
    return ('start_position', 'start_velocity', 'max_planning_time', 'seed',
            'goal_level', 'depth_limit', 'actions_per_dim', 'nodes_per_depth',
            'step_duration', 'pruning_alpha', 'torque_margin')
