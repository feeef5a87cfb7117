"""The planner's request checks and parameter schema, without DDS: every
value a PlanSwingUp request's fields can hold is accepted (and then gives
valid options) or refused naming the field; the schema's parameters give
the node's options, and a value outside a parameter's range is refused
naming it."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tspfl_msgs.action import PlanSwingUp as PlanSwingUpAction
from tspfl_msgs.srv import PlanSwingUp

from tspfl_core.model import Robot
from tspfl_planner import planning
from tspfl_planner.planner_parameters import (MAX_SEED, NODE_DEFAULTS,
                                              PLANNER_PARAMETERS,
                                              default_values, node_options)
from tspfl_planner.planning import (MAX_START_ANGLE, MAX_START_SPEED,
                                    plan_swing_up)
from tspfl_planner.requests import REQUEST_FIELDS, field_names, options_for
from tspfl_planner.search import SearchOptions
from tspfl_ros.parameters import check

ROBOT = Robot.from_pattern('PAAAA')
NODE = node_options(default_values())
INT64 = st.integers(-2 ** 63, 2 ** 63 - 1)
INT32 = st.integers(-2 ** 31, 2 ** 31 - 1)
DOUBLE = st.floats(allow_nan=True, allow_infinity=True)
#: a field's value: any of its type, or one near the edges that matter
SMALL_INT = st.one_of(INT64, st.integers(-3, 110), st.sampled_from(
    [99999, 100000, 100001, 999999, 1000000, 1000001, MAX_SEED - 2,
     MAX_SEED - 1, MAX_SEED]))
SMALL_FLOAT = st.one_of(DOUBLE, st.floats(-2.0, 90000.0), st.sampled_from(
    [0.0, -0.0, 1.0, 1.0 - 1e-16, 5.0, 5.0000001, 86400.0, 86400.1, 1e-300,
     5e-324, 1e308, -1e308]))
START = st.one_of(
    st.just([]),
    st.lists(st.one_of(DOUBLE, st.floats(-150.0, 150.0)), min_size=0,
             max_size=7),
    st.lists(st.floats(-100.0, 100.0), min_size=5, max_size=5))


def srv_request(**fields) -> PlanSwingUp.Request:
    """A PlanSwingUp request: its own setters refuse what the type cannot
    hold (an int64 beyond range, say), so what is left is what a client
    can send."""
    req = PlanSwingUp.Request()
    for name, value in fields.items():
        setattr(req, name, value)
    return req


@st.composite
def requests(draw):
    return srv_request(
        start_position=draw(START), start_velocity=draw(START),
        max_planning_time=draw(SMALL_FLOAT), seed=draw(SMALL_INT),
        goal_level=draw(st.one_of(INT32, st.integers(-1, 6))),
        depth_limit=draw(SMALL_INT), actions_per_dim=draw(SMALL_INT),
        nodes_per_depth=draw(SMALL_INT), step_duration=draw(SMALL_FLOAT),
        pruning_alpha=draw(SMALL_FLOAT), torque_margin=draw(SMALL_FLOAT))


@settings(max_examples=3000, derandomize=True, database=None,
          deadline=None, suppress_health_check=list(HealthCheck))
@given(requests())
def test_every_request_is_accepted_valid_or_refused_naming_a_field(req):
    try:
        out = options_for(req, ROBOT, NODE)
    except ValueError as exc:
        head = str(exc).split(':', 1)[0]
        named = [n.strip() for n in head.split(',')]
        assert named and all(n in field_names() for n in named), str(exc)
        return
    # accepted: options the search takes, a seed numpy takes, and a start
    # state within the bounds
    assert out.search.validate() is out.search
    assert 0 < out.seed <= MAX_SEED - NODE.attempts + 1 or \
        (req.seed == 0 and out.seed == NODE.seed)
    np.random.default_rng(out.seed + NODE.attempts - 1)
    assert out.q0.shape == out.dq0.shape == (ROBOT.n,)
    assert np.all(np.abs(out.q0) <= MAX_START_ANGLE)
    assert np.all(np.abs(out.dq0) <= MAX_START_SPEED)
    for f in REQUEST_FIELDS:
        value = getattr(req, f.name)
        expected = getattr(NODE.search, f.option) if value == 0 else value
        assert getattr(out.search, f.option) == expected
    level = req.goal_level or NODE.search.goal.level
    assert out.search.goal.level == level


@pytest.mark.parametrize('fields, named', [
    (dict(seed=-1), 'seed'),
    (dict(seed=-2 ** 63), 'seed'),
    (dict(seed=2 ** 63 - 1), 'seed'),          # seed + 1 overflows int64
    (dict(start_position=[1e308] * 5), 'start_position'),
    (dict(start_velocity=[0, 0, -1e308, 0, 0]), 'start_velocity'),
    (dict(start_position=[0, 0, 100.5, 0, 0]), 'start_position'),
    (dict(start_position=[0.0] * 4), 'start_position'),
    (dict(max_planning_time=1e308), 'max_planning_time'),
    (dict(max_planning_time=-0.5), 'max_planning_time'),
    (dict(max_planning_time=math.nan), 'max_planning_time'),
    (dict(depth_limit=2 ** 63 - 1), 'depth_limit'),
    (dict(actions_per_dim=-3), 'actions_per_dim'),
    (dict(nodes_per_depth=1000001), 'nodes_per_depth'),
    (dict(goal_level=7), 'goal_level'),
    (dict(goal_level=-1), 'goal_level'),
    (dict(pruning_alpha=1.5), 'pruning_alpha'),
    (dict(torque_margin=1.0), 'torque_margin'),
    (dict(step_duration=math.inf), 'step_duration'),
    # shorter than the node's search.substep (0.03 s)
    (dict(step_duration=0.01), 'step_duration'),
    # 1e6 x 11^2 children per depth: more than a depth may hold
    (dict(nodes_per_depth=1000000), 'nodes_per_depth'),
])
def test_refusals_name_the_field(fields, named):
    with pytest.raises(ValueError) as err:
        options_for(srv_request(**fields), ROBOT, NODE)
    assert str(err.value).startswith(named + ':'), str(err.value)


def test_a_valid_request_gets_its_overrides_and_zeros_the_node_defaults():
    out = options_for(srv_request(seed=7, nodes_per_depth=400000,
                                  actions_per_dim=5, max_planning_time=1.0,
                                  goal_level=2,
                                  start_position=[0.1, 0, 0, 0, 0]),
                      ROBOT, NODE)
    assert out.seed == 7
    assert out.search.nodes_per_depth == 400000
    assert out.search.actions_per_dim == 5
    assert out.search.max_time == 1.0
    assert out.search.goal.level == 2
    assert out.q0[0] == 0.1 and not np.any(out.dq0)
    assert out.search.depth_limit == NODE_DEFAULTS.depth_limit
    # seed 0: the node's seed parameter
    node = node_options({**default_values(), 'seed': 5})
    assert options_for(srv_request(), ROBOT, node).seed == 5


def test_an_action_goal_is_checked_as_a_request():
    goal = PlanSwingUpAction.Goal(seed=-4)
    with pytest.raises(ValueError, match='^seed:'):
        options_for(goal, ROBOT, NODE)
    assert options_for(PlanSwingUpAction.Goal(seed=3), ROBOT, NODE).seed == 3


def test_error_codes_are_the_interfaces_constants():
    codes = {name: getattr(planning, name) for name in dir(planning)
             if name.startswith('ERROR_')}
    assert len(codes) == 8
    for cls in (PlanSwingUp.Response, PlanSwingUpAction.Result):
        for name, value in codes.items():
            assert getattr(cls, name) == value, (cls, name)
    # the action's own extra code does not clash with the shared ones
    assert PlanSwingUpAction.Result.ERROR_CANCELED not in codes.values()


def test_the_most_extreme_accepted_start_is_answered():
    """A start at the bounds (100 rad, 100 rad/s) is planned like any other:
    an outcome with a code, no exception, within its budget's phases."""
    opts = SearchOptions(actions_per_dim=3, nodes_per_depth=20,
                         depth_limit=3, max_time=5.0)
    q = np.full(ROBOT.n, MAX_START_ANGLE)
    dq = np.array([MAX_START_SPEED, -MAX_START_SPEED] * 2
                  + [MAX_START_SPEED])
    out = plan_swing_up(ROBOT, q, dq, opts, seed=1)
    assert out.code in (planning.ERROR_NO_PLAN, planning.ERROR_TIMEOUT,
                        planning.ERROR_VERIFICATION_FAILED,
                        planning.ERROR_CLOSED_LOOP_FAILED,
                        planning.ERROR_NONE), out.message


# -- the parameter schema ------------------------------------------------------

def test_schema_defaults_give_the_node_defaults():
    names = [p.name for p in PLANNER_PARAMETERS]
    assert len(names) == len(set(names))
    for p in PLANNER_PARAMETERS:
        assert check(p, p.default) is None, p.name
        assert not p.read_only, p.name     # applied from the next request
    assert NODE.search == NODE_DEFAULTS
    assert NODE.seed == 0 and NODE.attempts == 3


def _outside(p):
    """Values just outside a parameter's declared range."""
    out = []
    if p.choices:
        out.append('no such choice')
    if p.low is not None:
        out.append(type(p.low)(p.low - 1) if isinstance(p.low, int)
                   else p.low - 1e-3)
    if p.high is not None:
        out.append(type(p.high)(p.high + 1) if isinstance(p.high, int)
                   else p.high + 1e-3)
    if isinstance(p.default, list):
        out = [[v] * len(p.default) for v in out]
    return out


@pytest.mark.parametrize('param', [p for p in PLANNER_PARAMETERS
                                   if _outside(p)], ids=lambda p: p.name)
def test_out_of_range_values_are_refused_by_schema_and_options(param):
    """What the descriptor refuses, the options refuse too, naming the
    parameter: the ranges say what the options allow."""
    for value in _outside(param):
        assert check(param, value) is not None
        with pytest.raises(ValueError) as err:
            node_options({**default_values(), param.name: value})
        assert str(err.value).startswith(param.name), str(err.value)


@pytest.mark.parametrize('name, value', [
    ('search.substep', 0.2),              # longer than step_duration
    ('search.step_duration', 0.0),        # the open end of (0, 5]
    ('search.action_half_width', [1.0]),  # one per task coordinate
    ('goal.theta_tolerance', 0.0),
    ('refine.interval', 0.0),
    ('verify.control_period', 0.0015),    # not a multiple of fine_step
])
def test_values_within_the_range_that_the_options_refuse(name, value):
    with pytest.raises(ValueError, match=f'^{name}'):
        node_options({**default_values(), name: value})


def test_plain_request_objects_work_too():
    req = SimpleNamespace(start_position=[], start_velocity=[],
                          max_planning_time=0.0, seed=0, goal_level=0,
                          depth_limit=0, actions_per_dim=0,
                          nodes_per_depth=0, step_duration=0.0,
                          pruning_alpha=0.0, torque_margin=True)
    with pytest.raises(ValueError, match='^torque_margin'):
        options_for(req, ROBOT, NODE)
