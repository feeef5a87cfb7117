"""The simulator's logic without ROS: effort-command checks, stepping, time."""

import math

import numpy as np
import pytest

from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.dynamics import NonFiniteStateError, simulate
from tspfl_core.model import Robot
from tspfl_core.simulator import (REFUSAL_KINDS, CommandChecker, CommandError,
                                  Simulator, check_command, period_steps)


@pytest.fixture(scope='module')
def robot():
    return Robot.from_pattern('PAPAA', torque_limit=[1.0, 2.0, 3.0])


ACT = ['joint2', 'joint4', 'joint5']


def test_refusal_kinds_match_the_status_message():
    from tspfl_msgs.msg import SimulatorStatus
    assert REFUSAL_KINDS.index('length') == SimulatorStatus.REFUSED_LENGTH
    assert REFUSAL_KINDS.index('unknown_name') == SimulatorStatus.REFUSED_UNKNOWN_NAME
    assert REFUSAL_KINDS.index('duplicate_name') == SimulatorStatus.REFUSED_DUPLICATE_NAME
    assert REFUSAL_KINDS.index('non_finite') == SimulatorStatus.REFUSED_NON_FINITE
    assert REFUSAL_KINDS.index('passive_joint') == SimulatorStatus.REFUSED_PASSIVE_JOINT
    assert REFUSAL_KINDS.index('stamp') == SimulatorStatus.REFUSED_STAMP
    assert len(REFUSAL_KINDS) == SimulatorStatus.REFUSED_COUNT


def test_a_good_command_in_any_order(robot):
    checker = CommandChecker(robot)
    a = checker.check(ACT, [0.5, -1.0, 2.5])
    b = checker.check(['joint5', 'joint2', 'joint4'], [2.5, 0.5, -1.0])
    for cmd in (a, b):
        assert cmd.tau.tolist() == [0.0, 0.5, 0.0, -1.0, 2.5]
        assert not cmd.any_clipped
    # a passive joint may be named with exactly zero
    c = checker.check(ACT + ['joint1'], [0.5, -1.0, 2.5, 0.0])
    assert c.tau.tolist() == a.tau.tolist()


def test_clipping_is_reported_and_passive_stays_zero(robot):
    cmd = check_command(robot, ACT, [5.0, -5.0, 1.0])
    assert cmd.tau.tolist() == [0.0, 1.0, 0.0, -2.0, 1.0]
    assert cmd.requested.tolist() == [0.0, 5.0, 0.0, -5.0, 1.0]
    assert cmd.clipped.tolist() == [False, True, False, True, False]
    assert cmd.tau[robot.passive].tolist() == [0.0, 0.0]


@pytest.mark.parametrize('names, efforts, kind', [
    (ACT, [1.0, 1.0], 'length'),                              # lengths differ
    (ACT[:2], [1.0, 1.0], 'length'),                          # joint5 missing
    (ACT + ['elbow'], [1.0, 1.0, 1.0, 0.0], 'unknown_name'),
    (['joint2', 'joint2', 'joint5'], [1.0, 1.0, 1.0], 'duplicate_name'),
    (ACT, [1.0, math.nan, 1.0], 'non_finite'),
    (ACT, [1.0, 1.0, math.inf], 'non_finite'),
    (ACT, [-math.inf, 1.0, 1.0], 'non_finite'),
    (ACT + ['joint3'], [1.0, 1.0, 1.0, 0.1], 'passive_joint'),
])
def test_malformed_commands_are_refused_by_kind(robot, names, efforts, kind):
    with pytest.raises(CommandError) as err:
        CommandChecker(robot).check(names, efforts)
    assert err.value.kind == kind
    assert str(err.value)


def test_period_steps():
    assert period_steps(0.001, 0.002) == 2
    assert period_steps(0.001, 0.001) == 1
    assert period_steps(0.0005, 0.002) == 4
    for step, period in ((0.001, 0.0015), (0.001, 0.0), (0.0, 0.002),
                         (0.002, 0.001), (0.001, math.nan)):
        with pytest.raises(ValueError):
            period_steps(step, period)


def test_advance_is_the_shared_rk4_with_zero_order_hold(robot):
    """Stepping by periods is chain.rk4_steps one physics step at a time (as
    the planner's closed-loop check runs it) exactly, and Pinocchio's RK4
    (dynamics.simulate, the same torques held) to round-off."""
    q0 = np.array([0.3, -0.2, 0.1, 0.4, -0.1])
    sim = Simulator(robot, 0.001, q0, np.zeros(5))
    taus = [robot.full_torque([0.5, -0.3, 0.2]), robot.full_torque([-0.4, 0.1, 0.9])]

    def torque(t, q, dq):
        return taus[int(round(t / 0.001)) // 2 % 2][robot.actuated]
    tape = simulate(robot, q0, np.zeros(5), duration=0.02, dt=0.001, torque=torque)
    chain = chain_params(robot)
    q, dq = q0, np.zeros(5)
    for k in range(10):
        sim.advance(taus[k % 2], 2)
        for _ in range(2):
            q, dq = rk4_steps(chain, q, dq, taus[k % 2], 0.001)
        assert sim.time_ns == (k + 1) * 2_000_000
        assert np.array_equal(sim.q, q) and np.array_equal(sim.dq, dq)
        assert np.allclose(sim.q, tape.q[2 * (k + 1)], rtol=0, atol=1e-13)
        assert np.allclose(sim.dq, tape.dq[2 * (k + 1)], rtol=0, atol=1e-12)
        assert np.array_equal(sim.tau, taus[k % 2])
    assert sim.steps == 20


def test_time_is_exact_and_reset_moves_it_on(robot):
    sim = Simulator(robot, 0.001)
    assert sim.q.tolist() == [0.0] * 5 and sim.time_ns == 0
    for _ in range(1000):
        sim.advance(np.zeros(5), 2)
    assert sim.time_ns == 2_000_000_000 and sim.time == 2.0
    sim.reset([0.1] * 5, [0.0] * 5, skip_steps=2)
    assert sim.time_ns == 2_002_000_000
    assert sim.q.tolist() == [0.1] * 5 and sim.tau.tolist() == [0.0] * 5
    with pytest.raises(ValueError):
        sim.reset([0.1] * 4, [0.0] * 5, skip_steps=2)
    with pytest.raises(ValueError):
        sim.reset([math.nan] * 5, [0.0] * 5, skip_steps=2)
    assert sim.q.tolist() == [0.1] * 5


def test_initial_state_checks(robot):
    sim = Simulator(robot, 0.001, [0.1, 0, 0, 0, 0], [])
    assert sim.q[0] == 0.1 and sim.dq.tolist() == [0.0] * 5
    with pytest.raises(ValueError, match='5 values'):
        Simulator(robot, 0.001, [0.1, 0.0], None)
    with pytest.raises(ValueError):
        Simulator(robot, 0.0)


def test_divergence_leaves_the_state_unchanged(robot):
    sim = Simulator(robot, 0.001, [0.1] * 5, [1e200] * 5)
    q = sim.q.copy()
    with pytest.raises(NonFiniteStateError):
        sim.advance(np.zeros(5), 2)
    assert np.array_equal(sim.q, q) and sim.time_ns == 0


def test_chain_points_and_com(robot):
    sim = Simulator(robot, 0.001)
    pts = sim.chain_points()
    assert pts.shape == (6, 3)
    # hanging straight down along -z, 0.2 m per link
    assert np.allclose(pts[:, 2], -0.2 * np.arange(6)) and np.allclose(pts[:, :2], 0)
    assert np.allclose(sim.center_of_mass(), [0, 0, -0.5])
    sim.reset([math.pi, 0, 0, 0, 0], [0] * 5, skip_steps=1)
    assert np.allclose(sim.center_of_mass(), [0, 0, 0.5], atol=1e-12)
