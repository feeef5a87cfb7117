"""Dynamics split by actuation, forward dynamics, RK4, energy, COM."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from math_helpers import random_state
from tspfl_core.dynamics import (NonFiniteStateError, center_of_mass,
                                 check_state, forward_dynamics, kinetic_energy,
                                 potential_energy, rk4_step, simulate,
                                 split_dynamics, total_energy, upright_energy)
from tspfl_core.model import Robot

G = 9.81


def test_acrobot_matches_textbook_equations():
    """PA with distinct links against the classical double-pendulum terms
    (angles from hanging down, inertias about the link COMs):
      M11 = I1 + I2 + m1 c1^2 + m2 (l1^2 + c2^2 + 2 l1 c2 cos q2)
      M12 = I2 + m2 (c2^2 + l1 c2 cos q2),  M22 = I2 + m2 c2^2
      h1 = -m2 l1 c2 sin q2 (2 q1' q2' + q2'^2),  h2 = m2 l1 c2 sin q2 q1'^2
      phi1 = g (m1 c1 + m2 l1) sin q1 + m2 g c2 sin(q1 + q2)
      phi2 = m2 g c2 sin(q1 + q2)."""
    m1, m2, l1, l2, c1, c2, I1, I2 = 1.3, 0.7, 0.9, 1.6, 0.35, 0.8, .08, .2
    robot = Robot.from_pattern('PA', mass=[m1, m2], length=[l1, l2],
                               inertia=[I1, I2], com_distance=[c1, c2])
    rng = np.random.default_rng(1)
    for _ in range(20):
        (q1, q2), (dq1, dq2) = random_state(rng, 2)
        d = split_dynamics(robot, [q1, q2], [dq1, dq2])
        M = np.array([
            [I1 + I2 + m1 * c1**2 + m2 * (l1**2 + c2**2
                                          + 2 * l1 * c2 * np.cos(q2)),
             I2 + m2 * (c2**2 + l1 * c2 * np.cos(q2))],
            [I2 + m2 * (c2**2 + l1 * c2 * np.cos(q2)), I2 + m2 * c2**2]])
        h = m2 * l1 * c2 * np.sin(q2) * np.array(
            [-(2 * dq1 * dq2 + dq2**2), dq1**2])
        phi = np.array([G * (m1 * c1 + m2 * l1) * np.sin(q1)
                        + m2 * G * c2 * np.sin(q1 + q2),
                        m2 * G * c2 * np.sin(q1 + q2)])
        np.testing.assert_allclose(d.M, M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(d.h, h, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(d.phi, phi, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('pattern', ['PAPAA', 'AP', 'PAPAP', 'AAAAA'])
def test_split_blocks_for_non_contiguous_passive_sets(pattern):
    """The P/A blocks are the right rows and columns of M, h, phi, which
    are Pinocchio's RNEA: phi = rnea(q, 0, 0), h + phi = rnea(q, q', 0),
    M e_j = rnea(q, 0, e_j) - phi."""
    robot = Robot.from_pattern(pattern, mass=np.linspace(1, 2, len(pattern)))
    P = [i for i, c in enumerate(pattern) if c == 'P']
    A = [i for i, c in enumerate(pattern) if c == 'A']
    np.testing.assert_array_equal(robot.passive, P)
    np.testing.assert_array_equal(robot.actuated, A)
    model, data = robot.model, robot.data
    rng = np.random.default_rng(2)
    z = np.zeros(robot.n)
    for _ in range(10):
        q, dq = random_state(rng, robot.n)
        d = split_dynamics(robot, q, dq)
        phi = pin.rnea(model, data, q, z, z)
        M = np.column_stack([pin.rnea(model, data, q, z, e) - phi
                             for e in np.eye(robot.n)])
        np.testing.assert_allclose(d.M, M, atol=1e-12)
        np.testing.assert_allclose(d.phi, phi, atol=1e-12)
        np.testing.assert_allclose(d.h + d.phi, pin.rnea(model, data, q, dq, z),
                                   atol=1e-12)
        np.testing.assert_array_equal(d.M11, d.M[np.ix_(P, P)])
        np.testing.assert_array_equal(d.M12, d.M[np.ix_(P, A)])
        np.testing.assert_array_equal(d.M21, d.M[np.ix_(A, P)])
        np.testing.assert_array_equal(d.M22, d.M[np.ix_(A, A)])
        np.testing.assert_array_equal(d.h1, d.h[P])
        np.testing.assert_array_equal(d.phi2, d.phi[A])
        assert np.all(np.linalg.eigvalsh(d.M) > 0)


def test_pinned_pinocchio_crba_is_symmetric_from_python():
    """pinocchio#1298: the C++ crba fills only the upper triangle of data.M;
    the Python binding symmetrizes. On the pinned version (4.1.0) both the
    returned matrix and data.M are fully symmetric after pin.crba, and so is
    computeMinverse's result; the law (pfl.py) relies on the returned M
    being symmetric, so this must be re-checked on any upgrade."""
    assert pin.__version__ == '4.1.0'
    robot = Robot.from_pattern('PAPAA')
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, _ = random_state(rng, robot.n)
        data = robot.model.createData()
        M = pin.crba(robot.model, data, q)
        assert np.array_equal(M, M.T)
        assert np.array_equal(data.M, M)
        assert np.abs(np.tril(M, -1)).min() >= 0   # lower triangle present
        assert np.abs(np.tril(M, -1)).max() > 0
        Minv = pin.computeMinverse(robot.model, data, q)
        assert np.array_equal(Minv, Minv.T)
        np.testing.assert_allclose(Minv @ M, np.eye(robot.n), atol=1e-10)


def test_forward_dynamics_solves_equations_of_motion():
    robot = Robot.from_pattern('PAPAA')
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, dq = random_state(rng, robot.n)
        tau = robot.full_torque(rng.normal(0, 2, 3))
        ddq = forward_dynamics(robot, q, dq, tau)
        d = split_dynamics(robot, q, dq)
        np.testing.assert_allclose(d.M @ ddq + d.h + d.phi, tau, atol=1e-10)
        # the passive rows (1) hold with zero torque
        np.testing.assert_allclose(
            d.M11 @ ddq[robot.passive] + d.M12 @ ddq[robot.actuated]
            + d.h1 + d.phi1, 0.0, atol=1e-10)
    with pytest.raises(ValueError, match='passive'):
        forward_dynamics(robot, q, dq, np.ones(5))


def test_rk4_is_fourth_order():
    """Global error ~ dt^4: halving dt divides the 1 s error by ~16."""
    robot = Robot.from_pattern('PAAAA')
    q0 = np.array([1.0, -0.5, 0.3, 0.8, -0.2])
    dq0 = np.array([0.5, 0.0, -1.0, 0.3, 0.2])
    tau = robot.full_torque([0.4, -0.2, 0.1, 0.3])
    ref = simulate(robot, q0, dq0, duration=1.0, dt=1e-3,
                   torque=lambda t, q, dq: tau[1:])
    errs = []
    for dt in (0.02, 0.01):
        tape = simulate(robot, q0, dq0, duration=1.0, dt=dt,
                        torque=lambda t, q, dq: tau[1:])
        errs.append(np.abs(tape.q[-1] - ref.q[-1]).max())
    assert 12 < errs[0] / errs[1] < 20, errs


def test_unactuated_five_link_energy_is_conserved():
    """PAAAA with zero torque (unactuated), from a large-swing state, 10 s
    of RK4 at dt = 1 ms. Measured on pin 4.1.0: max |E(t) - E(0)| =
    5.3e-08 J of |E| = 28.6 J (relative 1.8e-9); asserted < 1e-6 J."""
    robot = Robot.from_pattern('PAAAA')
    q0 = np.array([1.0, -0.5, 0.3, 0.8, -0.2])
    tape = simulate(robot, q0, np.zeros(5), duration=10.0, dt=1e-3)
    assert tape.q.shape == (10001, 5) and np.all(tape.tau == 0.0)
    E = np.array([total_energy(robot, q, dq)
                  for q, dq in zip(tape.q, tape.dq)])
    KE = np.array([kinetic_energy(robot, q, dq)
                   for q, dq in zip(tape.q[::100], tape.dq[::100])])
    assert KE.max() > 5.0                      # it really swings
    assert np.abs(np.diff(tape.q[:, 2])).max() > 1e-3
    drift = np.abs(E - E[0]).max()
    assert drift < 1e-6, drift


def test_energy_balance_under_torque():
    """dE/dt = tau . q' : the change of energy over a driven run equals the
    work done, so torques enter the right way. tau is held over each step,
    so the work of step k is exactly tau_k . (q_{k+1} - q_k)."""
    robot = Robot.from_pattern('PAPAA')
    q0 = np.array([0.4, -0.3, 0.2, 0.1, 0.5])
    tape = simulate(robot, q0, np.zeros(5), duration=2.0, dt=1e-3,
                    torque=lambda t, q, dq: np.array([np.sin(3 * t), 0.5,
                                                      -0.4 * np.cos(t)]))
    E = np.array([total_energy(robot, q, dq)
                  for q, dq in zip(tape.q, tape.dq)])
    work = np.cumsum(np.einsum('ij,ij->i', tape.tau[:-1],
                               np.diff(tape.q, axis=0)))
    assert np.abs(E - E[0]).max() > 0.2
    np.testing.assert_allclose(E[1:] - E[0], work, atol=1e-8)
    assert np.all(tape.tau[:, robot.passive] == 0.0)


def test_energies_and_center_of_mass():
    robot = Robot.from_pattern('PAAAA')
    # upright and straight: COM 0.5 m above the pivot, 10 kg
    assert upright_energy(robot) == pytest.approx(10 * G * 0.5)
    assert potential_energy(robot, np.zeros(5)) == pytest.approx(-10 * G * .5)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, dq = random_state(rng, 5)
        com, vcom = center_of_mass(robot, q, dq)
        # plane geometry: link i's COM at the sum of previous link vectors
        # plus half of its own; absolute angles are cumulative sums
        th = np.cumsum(q)
        ends = np.cumsum(0.2 * np.column_stack([np.sin(th), -np.cos(th)]), 0)
        starts = np.vstack([np.zeros(2), ends[:-1]])
        mid = 0.5 * (starts + ends)
        np.testing.assert_allclose(com[1:], mid.mean(0), atol=1e-14)
        assert com[0] == 0.0
        h = 1e-6
        fd = (center_of_mass(robot, q + h * dq, dq)[0]
              - center_of_mass(robot, q - h * dq, dq)[0]) / (2 * h)
        np.testing.assert_allclose(vcom, fd, atol=1e-8)
        assert potential_energy(robot, q) == pytest.approx(10 * G * com[2])
        d = split_dynamics(robot, q, dq)
        assert kinetic_energy(robot, q, dq) == pytest.approx(
            0.5 * dq @ d.M @ dq, rel=1e-12)


finite = st.floats(-10, 10)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 4), st.sampled_from([np.nan, np.inf, -np.inf]),
       st.sampled_from(['q', 'dq', 'tau']),
       st.lists(finite, min_size=5, max_size=5))
def test_non_finite_states_raise(i, bad, which, base):
    robot = Robot.from_pattern('PAAAA')
    x = {'q': np.array(base), 'dq': np.zeros(5), 'tau': np.zeros(5)}
    x[which][i] = bad
    with pytest.raises(NonFiniteStateError, match=which):
        check_state(robot, x['q'], x['dq'], x['tau'])
    if which != 'tau':
        with pytest.raises(NonFiniteStateError, match=which):
            split_dynamics(robot, x['q'], x['dq'])
        with pytest.raises(NonFiniteStateError):
            simulate(robot, x['q'], x['dq'], duration=0.01)
        with pytest.raises(NonFiniteStateError):
            total_energy(robot, x['q'], x['dq'])
    with pytest.raises(NonFiniteStateError):
        forward_dynamics(robot, x['q'], x['dq'], x['tau'])


def test_huge_finite_states_pass_the_finiteness_check():
    """check_state's fast test (a finite sum) falls back to an elementwise
    test when the sum overflows, so huge finite values pass."""
    robot = Robot.from_pattern('PA')
    q, dq = check_state(robot, [1e200, -1e200], [0.0, 1e300])
    assert q[0] == 1e200 and dq[1] == 1e300
    with np.errstate(over='ignore'):
        q, = check_state(robot, [1.7e308, 1.7e308])
    assert q[1] == 1.7e308
    with pytest.raises(ValueError, match='shape'):
        check_state(robot, [0.0, 0.0, 0.0])


def test_simulate_reports_divergence():
    robot = Robot.from_pattern('PA')
    with pytest.raises(NonFiniteStateError, match='diverged'):
        simulate(robot, [0.1, 0.2], [0.0, 0.0], duration=0.05, dt=1e-3,
                 torque=lambda t, q, dq: np.array([np.inf]))


def test_rk4_step_matches_simulate_and_tape_layout():
    robot = Robot.from_pattern('AP')
    q0, dq0 = np.array([0.3, -0.2]), np.array([0.1, 0.4])
    tape = simulate(robot, q0, dq0, duration=0.01, dt=0.005,
                    torque=lambda t, q, dq: np.array([0.2 + t]))
    q, dq = rk4_step(robot, q0, dq0, np.array([0.2, 0.0]), 0.005)
    np.testing.assert_array_equal(tape.q[1], q)
    np.testing.assert_array_equal(tape.dq[1], dq)
    np.testing.assert_allclose(tape.t, [0.0, 0.005, 0.01])
    np.testing.assert_allclose(tape.tau[:, 0], [0.2, 0.205, 0.205])
    assert np.all(tape.tau[:, 1] == 0.0)
