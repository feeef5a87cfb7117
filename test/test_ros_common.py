"""tspfl_ros's plain pieces: the parameter schema, stamps, throttled logs,
the callback guard.

No node is started here: the schema's descriptors and checks are plain
data; that rclpy itself then refuses a read-only or out-of-range
``param set`` is tested on the running nodes (test_sim_node.py,
test_controller_node.py).
"""

import math

import pytest
from builtin_interfaces.msg import Time

from tspfl_ros import stamps
from tspfl_ros.parameters import Param, check, descriptor
from tspfl_ros.robot_params import ROBOT_PARAMETERS
from tspfl_ros.throttle import ThrottledLog


def test_a_bounded_double_gets_a_floating_point_range():
    d = descriptor(Param('period', 0.5, 's, how often', low=0.001, high=10.0))
    assert d.description == 's, how often' and d.read_only
    (r,) = d.floating_point_range
    assert (r.from_value, r.to_value, r.step) == (0.001, 10.0, 0.0)
    assert not d.integer_range


def test_an_open_end_is_the_largest_double_so_inf_is_still_refused():
    (r,) = descriptor(Param('gain', 1.0, '1/s', low=0.0)).floating_point_range
    assert r.from_value == 0.0 and math.isfinite(r.to_value) and r.to_value > 1e300


def test_a_bounded_int_gets_an_integer_range_and_a_writable_one_is_not_read_only():
    d = descriptor(Param('count', 3, 'attempts', low=1, high=100, read_only=False))
    (r,) = d.integer_range
    assert (r.from_value, r.to_value) == (1, 100) and not d.read_only
    assert not d.floating_point_range


def test_choices_and_array_bounds_are_stated_as_constraints():
    d = descriptor(Param('mode', 'lockstep', 'how', choices=('lockstep', 'realtime')))
    assert 'lockstep' in d.additional_constraints and 'realtime' in d.additional_constraints
    d = descriptor(Param('mass', [2.0], 'kg', low=0.0))
    assert not d.floating_point_range and '[0, inf]' in d.additional_constraints


@pytest.mark.parametrize('param, value, problem', [
    (Param('mode', 'lockstep', '', choices=('lockstep', 'realtime')), 'fast', 'one of'),
    (Param('period', 0.5, 's', low=0.001), 0.0, '>= 0.001'),
    (Param('period', 0.5, 's', high=1.0), 2.0, '<= 1'),
    (Param('period', 0.5, 's'), math.nan, 'finite'),
    (Param('mass', [2.0], 'kg', low=0.0), [2.0, -1.0], '>= 0'),
    (Param('mass', [2.0], 'kg', low=0.0), [2.0, math.inf], 'finite'),
])
def test_check_names_what_is_wrong(param, value, problem):
    why = check(param, value)
    assert why is not None and problem in why


@pytest.mark.parametrize('param, value', [
    (Param('mode', 'lockstep', '', choices=('lockstep', 'realtime')), 'realtime'),
    (Param('period', 0.5, 's', low=0.001, high=1.0), 0.001),
    (Param('period', 0.5, 's', low=0.001, high=1.0), 1.0),
    (Param('mass', [2.0], 'kg', low=0.0), [1.0, 2.0, 3.0]),
    (Param('flag', True, ''), False),
    (Param('name', '', ''), 'anything'),
])
def test_check_accepts_what_is_allowed(param, value):
    assert check(param, value) is None


def test_every_robot_parameter_is_read_only_with_units_or_a_meaning():
    for param in ROBOT_PARAMETERS:
        d = descriptor(param)
        assert d.read_only and d.description, param.name
        assert check(param, param.default) is None, param.name


def test_stamps_round_trip_integer_nanoseconds():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 123_456_789_012_345):
        t = stamps.stamp_of(ns)
        assert stamps.ns_of(t) == ns and 0 <= t.nanosec < stamps.NS
        refill = Time()
        stamps.set_stamp(refill, ns)
        assert (refill.sec, refill.nanosec) == (t.sec, t.nanosec)
    assert stamps.seconds_of(stamps.stamp_of(1_500_000_000)) == 1.5
    d = stamps.duration_of(2.25)
    assert (d.sec, d.nanosec) == (2, 250_000_000)


def test_a_throttled_log_says_once_per_period_how_many_it_swallowed():
    lines, now = [], [0.0]
    log = ThrottledLog(lines.append, 1.0, clock=lambda: now[0])
    assert log('bad', 'a bad command')
    for _ in range(5):
        now[0] += 0.1
        assert not log('bad', 'a bad command')
    assert log('other', 'another kind')        # each key has its own period
    now[0] = 1.0
    assert log('bad', 'a bad command')
    assert lines == ['a bad command', 'another kind',
                     'a bad command (5 more like it since the last report)']


def test_a_guarded_callback_hands_its_error_to_the_fault_handler():
    from std_srvs.srv import Trigger
    from tspfl_ros.spinning import guard
    faults = []

    def on_state(msg):
        raise RuntimeError(f'a bug with {msg}')

    def on_start(request, response):
        raise KeyError('x')

    def fine(msg):
        return msg * 2

    assert guard(on_state, lambda *f: faults.append(f))('m') is None
    (where, exc), = faults
    assert where == 'on_state' and str(exc) == 'a bug with m'
    # a service callback answers its response with the error
    resp = guard(on_start, lambda *f: faults.append(f))(
        Trigger.Request(), Trigger.Response(success=True))
    assert not resp.success and resp.message == "internal error: KeyError: 'x'"
    assert faults[-1][0] == 'on_start'
    assert guard(fine, faults.append)(21) == 42 and len(faults) == 2
    assert guard(fine, faults.append).__name__ == 'fine'


def test_the_allocator_settings_go_where_the_environment_has_none():
    from tspfl_ros.allocator import SETTINGS, environment
    assert environment({'PATH': '/bin'}) == {'PATH': '/bin', **SETTINGS}
    mine = environment({'MALLOC_ARENA_MAX': '4'})
    assert mine['MALLOC_ARENA_MAX'] == '4'
    assert mine['MALLOC_MMAP_THRESHOLD_'] == SETTINGS['MALLOC_MMAP_THRESHOLD_']
