"""The balance metrics and the checks of recorded joint states, on synthetic
samples (no ROS): they say what they should, and they can fail."""

import math

import numpy as np
import pytest

from tspfl_bringup.summary import RunSummary, format_summary, summarize_motion
from tspfl_core.goals import GoalSpec
from tspfl_core.metrics import (BalanceMetrics, arrival_index, balance_metrics,
                                com_polar, com_unwound, dynamics_consistency,
                                effort_checks, format_balance,
                                upright_deviation)
from tspfl_core.model import Robot
from tspfl_core.simulator import Simulator

PI = math.pi


def approach(t, t_arrive, q_end, depth=1.0):
    """(k, n) joint angles that move from hanging to q_end, reaching it
    at t_arrive (a cosine ramp) and resting there."""
    s = np.clip(np.asarray(t) / t_arrive, 0.0, 1.0)
    ramp = 0.5 - 0.5 * np.cos(PI * s)
    return ramp[:, None] * np.asarray(q_end, float)[None, :] * depth


def test_upright_deviation_uses_absolute_link_angles_and_every_branch():
    # q = (pi, 0): straight up; (3 pi, 0) and (pi, 2 pi): the same pose
    q = np.array([[PI, 0.0], [3 * PI, 0.0], [PI, 2 * PI], [-PI, 0.0],
                  [PI, 0.01], [PI + 0.03, -0.04], [0.0, 0.0], [PI / 2, PI / 2]])
    d = upright_deviation(q)
    assert d[:4] == pytest.approx([0, 0, 0, 0], abs=1e-12)
    assert d[4] == pytest.approx(0.01)          # the second link's theta
    assert d[5] == pytest.approx(0.03)          # max over links
    assert d[6] == pytest.approx(PI)            # hanging
    assert d[7] == pytest.approx(PI / 2)        # link 1 level, link 2 down: max


def test_arrival_is_the_first_time_it_stays_below_to_the_end():
    d = np.array([3.0, 0.5, 0.01, 0.03, 0.01, 0.005, 0.001])
    assert arrival_index(d) == 4                # after the excursion at 3
    assert arrival_index(d[:4]) is None         # ends above
    assert arrival_index(np.full(5, 0.001)) == 0
    assert arrival_index(np.array([0.001, np.nan, 0.001])) == 2   # NaN is not upright
    assert arrival_index(np.array([0.02])) is None   # strictly below 0.02
    assert arrival_index(np.zeros(0)) is None


def test_a_chain_that_arrives_and_stays_11_s():
    robot = Robot.from_pattern('PAAAA')
    t = np.arange(0.0, 16.0 + 1e-9, 0.002)
    q_end = [PI, 0, 0, 0, 0]
    q = approach(t, 5.0, q_end)
    dq = np.gradient(q, t, axis=0)
    theta, _ = com_polar(robot, q, dq)
    m = balance_metrics(t, q, dq, theta, plan_end=5.0)
    # the ramp is within 0.02 rad of pi from s with 0.5 + 0.5 cos(pi s) < 0.02/pi
    s_in = math.acos(1 - 2 * 0.02 / PI) / PI
    assert m.arrived and m.time_arrived == pytest.approx(5.0 * (1 - s_in), abs=0.003)
    assert m.time_upright == pytest.approx(16.0 - m.time_arrived)
    assert m.upright_after_arrival and m.time_upright >= 10.0
    assert m.final_deviation < 1e-12 and m.final_max_rate < 1e-9
    assert m.deviation_at_plan_end < 1e-12
    assert not m.com_circled and m.com_angle_range == pytest.approx(PI, abs=1e-9)
    assert m.max_joint_winding == 0.0
    text = '\n'.join(format_balance(m))
    assert 'arrived upright' in text and 'upright 10 s after arrival' in text
    assert 'did not circle the pivot' in text
    # the same run cut 6 s after arriving: upright, but not for 10 s
    keep = t <= m.time_arrived + 6.0
    m6 = balance_metrics(t[keep], q[keep], dq[keep], theta[keep])
    assert m6.arrived and not m6.upright_after_arrival
    assert m6.time_upright == pytest.approx(6.0, abs=0.003)
    assert 'less than 10 s' in '\n'.join(format_balance(m6))


def test_a_chain_that_arrives_then_falls():
    robot = Robot.from_pattern('PA')
    t = np.arange(0.0, 12.0 + 1e-9, 0.002)
    q = approach(t, 4.0, [PI, 0.0])
    fall = t > 9.0                     # held 5 s, then the base tips over
    q[fall, 0] += 0.5 * (t[fall] - 9.0) ** 2      # 4.5 rad by the end
    dq = np.gradient(q, t, axis=0)
    theta, _ = com_polar(robot, q, dq)
    m = balance_metrics(t, q, dq, theta)
    assert not m.arrived and m.time_arrived is None and m.time_upright == 0.0
    assert not m.upright_after_arrival
    assert m.best_deviation < 1e-12 and m.final_deviation > 0.5
    assert 'NOT upright at the end' in '\n'.join(format_balance(m))
    # it fell by more than a turn: the COM circled the pivot on the way down
    assert m.com_circled and m.com_angle_range >= 2 * PI


def test_a_chain_that_never_arrives():
    robot = Robot.from_pattern('PAAAA')
    t = np.arange(0.0, 8.0 + 1e-9, 0.002)
    q = approach(t, 5.0, [PI, 0, 0, 0, 0], depth=0.95)   # stops 0.157 rad short
    q[:, 2] = 0.03 * np.sin(t)                          # and a bent joint
    dq = np.gradient(q, t, axis=0)
    theta, _ = com_polar(robot, q, dq)
    m = balance_metrics(t, q, dq, theta)
    assert not m.arrived and m.time_upright == 0.0
    assert m.best_deviation > 0.1 and m.final_deviation > 0.1
    assert m.max_joint_winding == pytest.approx(0.03, abs=1e-4)
    assert not m.com_circled


def test_a_whirl_circles_the_com_and_winds_the_joints():
    """The base spins 2.5 turns while the second joint winds 3 rad; it ends
    upright (the metric says so) but the COM went round the pivot."""
    robot = Robot.from_pattern('PAAAA')
    t = np.arange(0.0, 6.0 + 1e-9, 0.002)
    q = np.zeros((t.size, 5))
    q[:, 0] = -5.0 * PI * np.clip(t / 5.0, 0, 1)  # -5 pi: upright again
    q[:, 1] = 3.0 * np.sin(PI * np.clip(t / 5.0, 0, 1))
    dq = np.gradient(q, t, axis=0)
    theta, _ = com_polar(robot, q, dq)
    m = balance_metrics(t, q, dq, theta)
    assert m.arrived and m.final_deviation < 1e-9        # upright at the end
    assert m.com_circled and m.com_angle_range > 4 * PI   # two turns and more
    assert m.com_angle_min < -4 * PI
    assert m.max_joint_winding == pytest.approx(3.0, abs=1e-3)
    assert 'CIRCLED the pivot' in '\n'.join(format_balance(m))
    # unwound from hanging: a start near 2 pi counts as near 0
    assert com_unwound(np.array([2 * PI + 0.1, 2 * PI + 0.2]))[0] == pytest.approx(0.1)


def test_effort_checks_flag_passive_effort_and_limits():
    limits = np.array([0.0, 2.0, 2.0])
    e = np.zeros((10, 3))
    e[:, 1:] = np.linspace(-2.0, 2.0, 10)[:, None]
    c = effort_checks(e, [0], limits)
    assert c.passive_zero and c.within_limits and c.worst_ratio == 1.0
    bad = e.copy()
    bad[4, 0] = 1e-300                          # "nearly zero" is not zero
    c = effort_checks(bad, [0], limits)
    assert not c.passive_zero and c.passive_max == 1e-300
    assert c.within_limits         # (the limit check allows round-off: 1e-12 N m)
    bad = e.copy()
    bad[7, 2] = 2.0 + 1e-9
    c = effort_checks(bad, [0], limits)
    assert c.passive_zero and not c.within_limits and c.worst_ratio > 1.0
    bad = e.copy()
    bad[3, 1] = np.nan
    c = effort_checks(bad, [0], limits)
    assert c.nonfinite == 1 and not c.within_limits


def simulator_tape(pattern='PAAA', period_steps=2, periods=400, seed=3):
    """What the simulator would publish: its own compiled RK4 at 1 ms,
    a torque held per publish period, effort[i] = the torque applied over
    the period that ended at t[i]."""
    robot = Robot.from_pattern(pattern)
    sim = Simulator(robot, 1e-3, q0=np.full(robot.n, 0.3), dq0=np.zeros(robot.n))
    rng = np.random.default_rng(seed)
    t, q, dq, e = [sim.time], [sim.q.copy()], [sim.dq.copy()], [sim.tau.copy()]
    for _ in range(periods):
        tau = np.zeros(robot.n)
        tau[robot.actuated] = rng.uniform(-1.5, 1.5, len(robot.actuated))
        sim.advance(tau, period_steps)
        t.append(sim.time)
        q.append(sim.q.copy())
        dq.append(sim.dq.copy())
        e.append(sim.tau.copy())
    return robot, np.array(t), np.array(q), np.array(dq), np.array(e)


def test_dynamics_consistency_holds_on_the_simulators_own_tape():
    robot, t, q, dq, e = simulator_tape()
    c = dynamics_consistency(robot, t, q, dq, e)
    assert c.intervals == 400 and c.period == pytest.approx(0.002)
    assert c.other_periods == 0 and c.consistent and c.failing_intervals == 0
    # compiled closed form vs Pinocchio: round-off, far below the tolerance
    assert c.max_position_error < 1e-9 and c.max_velocity_error < 1e-9
    # published every physics step: the same
    robot, t, q, dq, e = simulator_tape('PA', period_steps=1, periods=300)
    c = dynamics_consistency(robot, t, q, dq, e)
    assert c.consistent and c.period == pytest.approx(0.001)


def test_dynamics_consistency_catches_a_corrupted_sample():
    robot, t, q, dq, e = simulator_tape()
    for what, k, amount in (('q', 1, 1e-5), ('dq', 3, 1e-5), ('effort', 2, 1e-3)):
        arrays = {'q': q.copy(), 'dq': dq.copy(), 'effort': e.copy()}
        arrays[what][200, k] += amount
        c = dynamics_consistency(robot, t, arrays['q'], arrays['dq'],
                                 arrays['effort'])
        assert not c.consistent, what
        # a state error shows on the interval into it and out of it; an
        # effort error on the interval it was applied over
        assert c.failing_intervals == (1 if what == 'effort' else 2), what
        assert c.worst_time in (pytest.approx(t[199]), pytest.approx(t[200])), what
        assert max(c.max_position_error, c.max_velocity_error) > 1e-7, what
    # the effort taken one period early (the wrong convention) fails too
    c = dynamics_consistency(robot, t[:-1], q[:-1], dq[:-1], e[1:])
    assert not c.consistent
    # a lost sample: two periods with different torques in one interval
    keep = np.ones(t.size, bool)
    keep[150] = False
    c = dynamics_consistency(robot, t[keep], q[keep], dq[keep], e[keep])
    assert not c.consistent and c.other_periods == 1 and c.failing_intervals == 1


def test_the_run_summary_carries_the_balance():
    robot = Robot.from_pattern('PAAAA')
    t = np.arange(0.0, 12.0 + 1e-9, 0.002)
    q = approach(t, 1.5, [PI, 0, 0, 0, 0])
    dq = np.gradient(q, t, axis=0)
    eff = np.zeros_like(q)
    s = RunSummary(pattern='PAAAA', planned=True, plan_duration=1.5)
    summarize_motion(robot, GoalSpec(), t + 2.0, q, dq, eff, t_start=2.0, summary=s)
    b = s.balance
    assert isinstance(b, BalanceMetrics) and b.plan_end == 1.5
    assert b.arrived and b.time_arrived < 1.5 and b.upright_after_arrival
    assert s.to_dict()['balance']['time_upright'] == pytest.approx(b.time_upright)
    text = format_summary(s)
    assert 'balance:        arrived upright' in text
    assert "the plan ends at t = 1.500 s" in text and 'unwound:' in text


def test_the_reviews_check_lines_say_pass_and_fail():
    from tspfl_recording.review import format_checks
    robot, t, q, dq, e = simulator_tape('PA', periods=50)
    good = {'effort': effort_checks(e, robot.passive, robot.torque_limits).to_dict(),
            'dynamics': dynamics_consistency(robot, t, q, dq, e).to_dict()}
    text = '\n'.join(format_checks(good))
    assert 'passive effort exactly 0 on every sample' in text
    assert 'within the limits' in text and 'check dynamics: consistent' in text
    e[10, 0] = 1e-9
    dq[20, 1] += 1e-3
    bad = {'effort': effort_checks(e, robot.passive, robot.torque_limits).to_dict(),
           'dynamics': dynamics_consistency(robot, t, q, dq, e).to_dict()}
    text = '\n'.join(format_checks(bad))
    assert 'passive effort NOT ZERO' in text and 'NOT CONSISTENT' in text
    assert '2 intervals beyond it' in text
    none = '\n'.join(format_checks({'effort': None, 'dynamics': None,
                                    'dynamics_skipped': 'no robot model'}))
    assert 'check dynamics: n/a (no robot model)' in none
