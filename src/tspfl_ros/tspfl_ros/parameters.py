"""Node parameters declared from one schema: type, default, units, range,
read-only.

Each node lists its parameters as :class:`Param` entries (a plain module
per node: ``sim_parameters.py`` and so on) and declares them with
:func:`declare`. Every parameter gets a ``ParameterDescriptor`` with its
description (units included), a ``floating_point_range`` or
``integer_range`` where it has one, and ``read_only`` where a change after
start-up is not supported: rclpy itself then refuses a ``param set`` of it,
and of a value outside its range, with a reason that names it. What a range
cannot say (a choice among strings, the elements of an array, a finite
value) :func:`check` says, at start-up and in the on-set callback that
:func:`watch` installs for the parameters a node applies at run time.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, Optional, Sequence, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange,
                                ParameterDescriptor, SetParametersResult)
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

#: the largest finite double: an open upper end that still refuses inf
_MAX = sys.float_info.max
_INT_MAX = 2 ** 63 - 1

#: array parameters declared by type, without a default
ARRAY_TYPES = {'double_array': Parameter.Type.DOUBLE_ARRAY,
               'integer_array': Parameter.Type.INTEGER_ARRAY,
               'string_array': Parameter.Type.STRING_ARRAY}


@dataclass(frozen=True)
class Param:
    """One parameter: ``default`` gives its type (bool, int, float, str or a
    list of one of them); ``None`` with ``array`` (a key of ARRAY_TYPES)
    declares an array that has no default. ``low`` and ``high`` bound a
    number, or every element of a numeric array (inclusive)."""
    name: str
    default: Any
    description: str                 # what it is, with its units
    low: Optional[float] = None
    high: Optional[float] = None
    choices: Tuple[str, ...] = ()    # allowed values of a string
    read_only: bool = True           # False: applied when set at run time
    array: str = ''                  # with default None: its array type

    @property
    def is_array(self) -> bool:
        return self.default is None or isinstance(self.default, (list, tuple))

    def range_text(self) -> str:
        """The range as the docs print it ('' if none)."""
        if self.choices:
            return ' | '.join(self.choices)
        if self.low is None and self.high is None:
            return ''
        lo = '-inf' if self.low is None else f'{self.low:g}'
        hi = 'inf' if self.high is None else f'{self.high:g}'
        return f'[{lo}, {hi}]' + (' each' if self.is_array else '')


def check(param: Param, value) -> Optional[str]:
    """Why ``value`` is not allowed for ``param`` (None if it is)."""
    if param.choices and value not in param.choices:
        return f'must be one of {list(param.choices)}, got {value!r}'
    numbers = []
    if isinstance(value, bool) or isinstance(value, str) or value is None:
        pass
    elif isinstance(value, (int, float)):
        numbers = [value]
    elif isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        numbers = [v for v in list(value)
                   if isinstance(v, (int, float)) and not isinstance(v, bool)]
    for v in numbers:
        if isinstance(v, float) and not math.isfinite(v):
            return f'must be finite, got {value!r}'
        if param.low is not None and v < param.low:
            return f'must be >= {param.low:g}, got {value!r}'
        if param.high is not None and v > param.high:
            return f'must be <= {param.high:g}, got {value!r}'
    return None


def descriptor(param: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(description=param.description,
                            read_only=param.read_only)
    constraints = []
    if param.choices:
        constraints.append('one of ' + ', '.join(param.choices))
    scalar = not param.is_array and not isinstance(param.default, bool)
    bounded = param.low is not None or param.high is not None
    if scalar and bounded and isinstance(param.default, (int, float)):
        real = isinstance(param.default, float)
        kind, top, cast = ((FloatingPointRange, _MAX, float) if real
                           else (IntegerRange, _INT_MAX, int))
        span = [kind(from_value=-top if param.low is None else cast(param.low),
                     to_value=top if param.high is None else cast(param.high),
                     step=cast(0))]
        if real:
            d.floating_point_range = span
        else:
            d.integer_range = span
    elif param.is_array and param.range_text():
        constraints.append(f'every element in {param.range_text()[:-5]}')
    d.additional_constraints = '; '.join(constraints)
    return d


def _declared_default(param: Param):
    if param.default is None:
        return ARRAY_TYPES[param.array]
    if isinstance(param.default, tuple):
        return list(param.default)
    return param.default


def declare(node, params: Iterable[Param]) -> Dict[str, Any]:
    """Declare ``params`` on ``node``; returns name -> value. A value rclpy
    refuses (wrong type, out of range) or :func:`check` refuses raises
    ValueError naming the parameter."""
    values = {}
    for param in params:
        try:
            value = node.declare_parameter(
                param.name, _declared_default(param),
                descriptor(param)).value
        except (ParameterException, TypeError) as exc:
            raise ValueError(f'{param.name}: {exc}') from None
        why = check(param, value)
        if why:
            raise ValueError(f'{param.name}: {why}')
        values[param.name] = value
    return values


def watch(node, params: Sequence[Param],
          apply: Callable[[str, Any], Optional[str]]) -> None:
    """Apply changes of the schema's writable parameters at run time:
    ``apply(name, value)`` returns None when it took the value, or why it
    did not (the set is then refused with that reason). Values that
    :func:`check` refuses never reach it. Read-only ones rclpy refuses
    before this callback runs."""
    writable = {p.name: p for p in params if not p.read_only}

    def on_set(changes) -> SetParametersResult:
        mine = [(writable[c.name], c.value) for c in changes
                if c.name in writable]
        for param, value in mine:        # all checked before any applies
            why = check(param, value)
            if why:
                return SetParametersResult(successful=False,
                                           reason=f'{param.name}: {why}')
        for param, value in mine:
            why = apply(param.name, value)
            if why:
                return SetParametersResult(successful=False,
                                           reason=f'{param.name}: {why}')
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
