"""tspfl_core.metrics, the run figures both tools use, against closed forms
(no ROS): a chain turning at a constant rate, one settling exponentially
to the upright, a sinusoidal torque against its limit; the same figures
whether the samples come one at a time or in chunks of any size; bounded
memory; the bringup's exit code."""

import math

import numpy as np
import pytest

from tspfl_core.goals import GoalSpec
from tspfl_core.metrics import (RunMetrics, RunningRms, balance_metrics,
                                com_polar, run_metrics)
from tspfl_core.model import Robot

PI = math.pi


def turning(robot, omega=1.0, T=8.0, dt=0.002):
    """The straight chain turning about the pivot at ``omega`` rad/s from
    hanging: theta_com = q_1 = omega t, r_com the straight radius."""
    t = np.arange(0.0, T + 1e-9, dt)
    q = np.zeros((t.size, robot.n))
    q[:, 0] = omega * t
    dq = np.zeros_like(q)
    dq[:, 0] = omega
    return t, q, dq, np.zeros_like(q)


def test_a_constant_turn_against_its_closed_form():
    robot = Robot.from_pattern('PA')
    omega, T = 1.0, 8.0
    t, q, dq, eff = turning(robot, omega, T)
    goal = GoalSpec()
    m = run_metrics(robot, t, q, dq, eff, goal=goal)
    s, b = m.swing_up(), m.balance()
    # COM upright within the tolerance first where omega t > pi - tol
    first = t[np.argmax(omega * t > PI - goal.theta_tolerance)]
    assert s.time_vertical == pytest.approx(first, abs=1e-12)
    assert s.time_reached == pytest.approx(first, abs=1e-12)
    assert s.level_reached >= 1 and s.level_times[1] == s.time_reached
    assert s.theta_error_at_reached == pytest.approx(PI - omega * first, abs=1e-9)
    assert s.r_com_ratio_at_reached == pytest.approx(1.0, abs=1e-12)
    # best: the sample nearest pi / omega; at the end omega T = 8 rad
    assert s.time_best == pytest.approx(t[np.argmin(np.abs(t - PI / omega))])
    assert s.final_theta_error == pytest.approx(3 * PI - 8.0, abs=1e-9)   # wrap(8 - pi)
    # the COM turned omega T about the pivot: more than one turn
    assert b.com_angle_min == pytest.approx(0.0, abs=1e-12)
    assert b.com_angle_max == pytest.approx(omega * T, abs=1e-9)
    assert b.com_angle_range == pytest.approx(omega * T, abs=1e-9) and b.com_circled
    assert s.max_winding == pytest.approx([omega * T, 0.0])
    assert s.samples == t.size and s.duration == pytest.approx(T)
    assert not b.arrived                  # it went on past the upright


def test_a_half_turn_does_not_circle_the_pivot():
    robot = Robot.from_pattern('PAA')
    t, q, dq, eff = turning(robot, omega=0.5, T=2 * PI - 0.2)
    b = run_metrics(robot, t, q, dq, eff).balance()
    assert b.com_angle_range == pytest.approx(0.5 * t[-1], abs=1e-9)
    assert not b.com_circled


def test_an_exponential_settling_arrives_at_its_closed_form_time():
    robot = Robot.from_pattern('PA')
    A, tau, T, dt = 0.5, 0.8, 12.0, 0.002
    t = np.arange(0.0, T + 1e-9, dt)
    dev = A * np.exp(-t / tau)
    q = np.zeros((t.size, 2))
    q[:, 0] = PI + dev                    # link 2 straight: deviation = dev
    dq = np.zeros_like(q)
    dq[:, 0] = -dev / tau
    m = run_metrics(robot, t, q, dq, np.zeros_like(q), plan_end=5.0)
    b = m.balance()
    t_arrive = tau * math.log(A / 0.02)   # dev(t) = 0.02
    assert b.arrived
    assert t_arrive <= b.time_arrived < t_arrive + dt + 1e-12
    assert b.time_upright == pytest.approx(T - b.time_arrived)
    assert b.upright_after_arrival == (T - b.time_arrived >= 10.0)
    assert b.final_deviation == pytest.approx(A * math.exp(-T / tau), rel=1e-6)
    assert b.best_deviation == b.final_deviation
    assert b.deviation_at_plan_end == pytest.approx(A * math.exp(-5.0 / tau), rel=1e-6)
    assert b.final_link_rates == pytest.approx([A / tau * math.exp(-T / tau)] * 2,
                                               rel=1e-6)


def test_a_sinusoidal_torque_against_its_limit():
    robot = Robot.from_pattern('PA')          # 2 N m on the elbow
    t = np.linspace(0.0, 10.0, 200001)[:-1]   # ten whole periods
    q, dq = np.zeros((t.size, 2)), np.zeros((t.size, 2))
    eff = np.zeros((t.size, 2))
    eff[:, 1] = 3.0 * np.sin(2 * PI * t)
    s = run_metrics(robot, t, q, dq, eff).swing_up()
    # |3 sin x| >= 2 on a share 1 - (2 / pi) asin(2 / 3) of a period
    assert s.saturated_share == pytest.approx(1 - 2 / PI * math.asin(2 / 3), abs=1e-4)
    assert s.max_torque == pytest.approx([0.0, 3.0], abs=1e-6)
    assert not s.torque_within_limits and s.passive_torque_zero
    eff[:, 1] *= 2.0 / 3.0
    eff[17, 0] = 1e-300                       # not exactly 0 on the passive joint
    s = run_metrics(robot, t, q, dq, eff).swing_up()
    assert s.torque_within_limits and not s.passive_torque_zero


@pytest.mark.parametrize('chunk', [1, 7, 512, 100000])
def test_the_same_figures_one_sample_at_a_time_or_in_chunks(chunk):
    robot = Robot.from_pattern('PAAAA')
    rng = np.random.default_rng(3)
    k = 3001
    t = np.arange(k) * 0.002
    q = np.cumsum(rng.normal(0, 0.05, (k, 5)), axis=0)
    q[:, 0] += np.linspace(0, 3 * PI, k)
    dq = rng.normal(0, 1, (k, 5))
    eff = np.clip(rng.normal(0, 1.5, (k, 5)), -2, 2)
    eff[:, 0] = 0.0
    whole = run_metrics(robot, t, q, dq, eff, chunk=k + 1, plan_end=3.3)
    parts = RunMetrics(robot, chunk=chunk, plan_end=3.3)
    for i in range(k):
        parts.add(t[i], q[i], dq[i], eff[i])
    # (equal to the last bit but for theta_com's matrix product, whose
    # rounding may differ by one unit with the number of rows)
    _same(parts.swing_up().to_dict(), whole.swing_up().to_dict())
    _same(parts.balance().to_dict(), whole.balance().to_dict())
    # and balance_metrics on the whole arrays says the same
    theta, _ = com_polar(robot, q, dq)
    _same(balance_metrics(t, q, dq, theta, plan_end=3.3).to_dict(),
          whole.balance().to_dict())


def _same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    elif isinstance(a, float) and a is not None:
        assert a == pytest.approx(b, rel=1e-14, abs=1e-15, nan_ok=True)
    else:
        assert a == b


def test_repeated_stamps_late_samples_and_the_start():
    robot = Robot.from_pattern('PA')
    m = RunMetrics(robot, t_start=1.0)
    m.add(0.5, [3.0, 0.0], [0, 0], [0, 0.0])       # before the start: ignored
    m.add(1.0, [0.0, 0.0], [0, 0], [0, 1.0])
    m.add(1.0, [0.1, 0.0], [0, 0], [0, 0.5])       # same stamp: replaces
    m.add(1.5, [0.2, 0.0], [0, 0], [0, 0.25])
    m.add(1.2, [9.0, 0.0], [0, 0], [0, 1.9])       # earlier: ignored
    s = m.swing_up()
    assert s.samples == 2 and m.out_of_order == 1
    assert s.duration == pytest.approx(0.5)
    assert s.max_torque == [0.0, 0.5] and s.max_winding == [0.2, 0.0]


def test_memory_is_bounded_by_the_chunk():
    robot = Robot.from_pattern('PA')
    m = RunMetrics(robot, chunk=64)
    for i in range(10000):
        m.add(i * 0.002, [0.001 * i, 0.0], [0.5, 0.0], [0.0, 0.1])
        assert len(m._buf) < 64
    assert m.swing_up().samples == 10000


def test_running_rms_closed_forms():
    r = RunningRms()
    for x in np.linspace(0, 4 * PI, 4000, endpoint=False):
        r.add([0.3, 2.0 * math.sin(x)])
    assert r.value() == pytest.approx([0.3, 2.0 / math.sqrt(2)], rel=1e-9)
    assert RunningRms().value().size == 0


def test_the_tracking_error_keeps_a_window():
    from tspfl_bringup.summary import TrackingError
    robot = Robot.from_pattern('PA')
    e = TrackingError(robot, 'theta_com', window=300, lag=50)
    for k in range(5000):
        q = [0.001 * k, 0.0]
        e.add_state(k, q, [0.0, 0.0])
        e.add_reference(k, [0.001 * k + 0.25])   # y_d 0.25 rad ahead
        assert len(e.states) <= 300 and len(e.refs) <= 300
    assert e.value() == pytest.approx([0.25], abs=1e-9)
    assert e.rms.count == 5000


def test_the_bringups_exit_code():
    from tspfl_bringup.bringup import exit_code
    from tspfl_bringup.summary import RunSummary
    reached = RunSummary(pattern='PA', planned=True, level_reached=1)
    not_reached = RunSummary(pattern='PA', planned=True, level_reached=0)
    assert exit_code(reached, False) == 0
    assert exit_code(not_reached, False) == 1
    assert exit_code(None, False) == 1
    assert exit_code(not_reached, True) == 0 and exit_code(None, True) == 0
