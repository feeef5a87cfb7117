"""The closed-form chain dynamics (the simulator's physics) agree with
Pinocchio. No rclpy."""

import numpy as np
import pytest

from math_helpers import PATTERNS, random_robot

from tspfl_core.chain import chain_params, dynamics, rk4_steps
from tspfl_core.dynamics import rk4_step, split_dynamics
from tspfl_core.model import Robot



@pytest.mark.parametrize('pattern', PATTERNS)
def test_mass_matrix_and_bias_match_pinocchio(pattern):
    rng = np.random.default_rng(3)
    robot = random_robot(pattern, rng)
    p = chain_params(robot)
    for _ in range(30):
        q = rng.uniform(-np.pi, np.pi, robot.n)
        dq = rng.normal(0.0, 3.0, robot.n)
        M, bias = dynamics(p, q, dq)
        ref = split_dynamics(robot, q, dq)
        np.testing.assert_allclose(M, ref.M, rtol=0, atol=1e-12)
        np.testing.assert_allclose(bias, ref.h + ref.phi, rtol=0, atol=1e-10)


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA', 'PAPAP', 'AAAAA'])
def test_rk4_steps_follow_pinocchio_rk4(pattern):
    """200 steps of 1 ms (torques held, changed every 2 steps as the
    controller does) stay on Pinocchio's RK4 to round-off; the inputs are
    not changed, and k steps in one call are k calls of one step."""
    rng = np.random.default_rng(4)
    robot = random_robot(pattern, rng)
    p = chain_params(robot)
    q = rng.uniform(-1.0, 1.0, robot.n)
    dq = rng.normal(0.0, 1.0, robot.n)
    q_pin, dq_pin = q.copy(), dq.copy()
    q_start = q.copy()
    for k in range(100):
        tau = robot.full_torque(rng.normal(0.0, 1.0, robot.actuated.size))
        q0, dq0 = q.copy(), dq.copy()
        q2, dq2 = rk4_steps(p, q, dq, tau, 1e-3, 2)
        assert np.array_equal(q, q0) and np.array_equal(dq, dq0)
        q1, dq1 = rk4_steps(p, *rk4_steps(p, q, dq, tau, 1e-3), tau, 1e-3)
        assert np.array_equal(q1, q2) and np.array_equal(dq1, dq2)
        q, dq = q2, dq2
        for _ in range(2):
            q_pin, dq_pin = rk4_step(robot, q_pin, dq_pin, tau, 1e-3)
    np.testing.assert_allclose(q, q_pin, rtol=0, atol=1e-11)
    np.testing.assert_allclose(dq, dq_pin, rtol=0, atol=1e-10)
    assert np.abs(q - q_start).max() > 1e-2      # it did move
