"""The planner's batch kernels agree with the Pinocchio reference."""

import numpy as np
import pinocchio as pin
import pytest

from tspfl_core import kernels
from tspfl_core.dynamics import rk4_step, split_dynamics, total_energy
from tspfl_core.model import Robot
from tspfl_core.pfl import pfl_map
from tspfl_core.task_space import make_task_space
from math_helpers import PATTERNS



def random_states(robot, rng, count=40):
    q = rng.uniform(-np.pi, np.pi, (count, robot.n))
    dq = rng.normal(0.0, 3.0, (count, robot.n))
    return q, dq


@pytest.mark.parametrize('pattern', PATTERNS)
def test_dynamics_match_pinocchio(pattern):
    rng = np.random.default_rng(1)
    robot = Robot.from_pattern(pattern, mass=rng.uniform(0.5, 3, len(pattern)),
                               length=rng.uniform(0.1, 0.5, len(pattern)))
    p = kernels.chain_params(robot)
    q, dq = random_states(robot, rng)
    tau = np.zeros_like(q)
    tau[:, robot.actuated] = rng.normal(0, 2, (len(q), robot.actuated.size))
    M, bias = kernels.dynamics_batch(p, q, dq)
    ddq = kernels.forward_dynamics_batch(p, q, dq, tau)
    energy = kernels.energy_batch(p, q, dq)
    for b in range(len(q)):
        ref = split_dynamics(robot, q[b], dq[b])
        np.testing.assert_allclose(M[b], ref.M, rtol=0, atol=1e-12)
        np.testing.assert_allclose(bias[b], ref.h + ref.phi, rtol=0,
                                   atol=1e-10)
        np.testing.assert_allclose(
            ddq[b], pin.aba(robot.model, robot.data, q[b], dq[b], tau[b]),
            rtol=1e-9, atol=1e-9)
        assert energy[b] == pytest.approx(total_energy(robot, q[b], dq[b]),
                                          abs=1e-10)


@pytest.mark.parametrize('pattern', ['PAAAA', 'PAPAA', 'AAAAA', 'PAPAP'])
@pytest.mark.parametrize('law,null_space', [('min_norm', 'none'),
                                            ('min_torque', 'min_torque')])
def test_node_maps_match_reference_law(pattern, law, null_space):
    """The batched law equals tspfl_core.pfl at random states (the
    closed-form least-torque law equals Theorem 2 with the least-torque
    null-space term)."""
    rng = np.random.default_rng(2)
    robot = Robot.from_pattern(pattern)
    p = kernels.chain_params(robot)
    task = make_task_space('com_polar')
    q, dq = random_states(robot, rng)
    maps = kernels.node_maps(p, q, dq, law=law, damping=0.0)
    for b in range(len(q)):
        ref = pfl_map(robot, q[b], dq[b], task, null_space=null_space)
        if not ref.rank_ok:
            continue
        scale = max(1.0, np.abs(ref.G).max())
        np.testing.assert_allclose(maps.G[b], ref.G, rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(maps.g[b], ref.g, rtol=0,
                                   atol=1e-8 * max(1.0, np.abs(ref.g).max()))
        np.testing.assert_allclose(maps.y[b], ref.task.y, atol=1e-12)
        assert maps.sigma_min[b] == pytest.approx(ref.sigma_min, rel=1e-6)


def test_least_torque_action_is_natural_motion():
    """With the least-torque law, the action of least torque needs zero
    torque: it is the chain's own task acceleration."""
    rng = np.random.default_rng(3)
    robot = Robot.from_pattern('PAAAA')
    p = kernels.chain_params(robot)
    q, dq = random_states(robot, rng, 10)
    maps = kernels.node_maps(p, q, dq, damping=0.0)
    v = maps.least_torque_actions()
    tau = np.einsum('blp,bp->bl', maps.G, v) + maps.g
    np.testing.assert_allclose(tau, 0.0, atol=1e-9)


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA', 'PAPAP'])
def test_batch_rk4_matches_pinocchio_rk4(pattern):
    rng = np.random.default_rng(4)
    robot = Robot.from_pattern(pattern)
    p = kernels.chain_params(robot)
    q, dq = random_states(robot, rng, 6)
    tau = np.zeros_like(q)
    tau[:, robot.actuated] = rng.uniform(-2, 2, (len(q), robot.actuated.size))
    q1, dq1, ok, goal_time, counts = kernels.simulate_batch(
        p, q, dq, tau, duration=0.15, substep=0.01)
    assert np.all(counts == 15) and np.all(goal_time == 0)
    assert ok.all()
    for b in range(len(q)):
        qq, vv = q[b].copy(), dq[b].copy()
        for _ in range(15):
            qq, vv = rk4_step(robot, qq, vv, tau[b], 0.01)
        np.testing.assert_allclose(q1[b], qq, atol=1e-11)
        np.testing.assert_allclose(dq1[b], vv, atol=1e-10)
    dense_q, dense_dq = kernels.simulate_dense(p, q[0], dq[0], tau[0],
                                               duration=0.15, substeps=15)
    assert dense_q.shape == (16, robot.n)
    np.testing.assert_array_equal(dense_q[-1], q1[0])
    np.testing.assert_array_equal(dense_dq[-1], dq1[0])


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA', 'PAPAP'])
@pytest.mark.parametrize('tolerance', [1e-4, 1e-6])
def test_dopri5_matches_pinocchio_within_its_tolerance(pattern, tolerance):
    """Error-controlled Dormand-Prince against Pinocchio's RK4 at 0.05 ms
    (itself ~1e-8 off here), also for whirling joints (~50 rad/s): the error
    over a 0.15 s segment stays within a few step tolerances, and a tighter
    tolerance takes more steps."""
    rng = np.random.default_rng(5)
    robot = Robot.from_pattern(pattern)
    p = kernels.chain_params(robot)
    q, dq = random_states(robot, rng, 4)
    dq[2:] *= 10.0
    tau = np.zeros_like(q)
    tau[:, robot.actuated] = rng.uniform(-2, 2, (len(q), robot.actuated.size))
    q1, dq1, ok, goal_time, counts = kernels.simulate_batch(
        p, q, dq, tau, duration=0.15, substep=0.03, integrator='dopri5',
        tolerance=tolerance)
    assert ok.all() and np.all(goal_time == 0) and np.all(counts >= 5)
    for b in range(len(q)):
        qq, vv = q[b].copy(), dq[b].copy()
        for _ in range(3000):
            qq, vv = rk4_step(robot, qq, vv, tau[b], 0.15 / 3000)
        err = max(np.abs(q1[b] - qq).max(), np.abs(dq1[b] - vv).max())
        assert err < 20 * tolerance, (b, err)
    _, _, _, _, coarse = kernels.simulate_batch(
        p, q, dq, tau, duration=0.15, substep=0.03, integrator='dopri5',
        tolerance=100 * tolerance)
    assert np.all(coarse <= counts) and np.any(coarse < counts)


def test_unknown_integrator_is_refused():
    p = kernels.chain_params(Robot.from_pattern('PA'))
    with pytest.raises(ValueError, match='integrator'):
        kernels.simulate_batch(p, np.zeros((1, 2)), np.zeros((1, 2)),
                               np.zeros((1, 2)), duration=0.1, substep=0.01,
                               integrator='euler')


@pytest.mark.parametrize('integrator', ['rk4', 'dopri5'])
def test_constraints_checked_along_the_step(integrator):
    """A child that crosses a bound inside the step and comes back is still
    refused: bounds are checked at (sub)steps, not only at the end."""
    robot = Robot.from_pattern('PA')
    p = kernels.chain_params(robot)
    # from q1 = 0.3 rad at 1.5 rad/s the pendulum rises to about 0.39 rad
    # and swings back to about -0.14 rad within 0.8 s
    q = np.array([[0.3, 0.0]])
    dq = np.array([[1.5, 0.0]])
    tau = np.zeros((1, 2))
    kw = dict(integrator=integrator, substep=0.01)
    q_end, _, ok_free, _, _ = kernels.simulate_batch(
        p, q, dq, tau, duration=0.8, **kw)
    assert ok_free[0] and abs(q_end[0, 0]) < 0.35
    _, _, ok, _, _ = kernels.simulate_batch(
        p, q, dq, tau, duration=0.8, lower=[-0.35, -9.0], upper=[0.35, 9.0],
        **kw)
    assert not ok[0]
    _, _, ok, _, _ = kernels.simulate_batch(p, q, dq * 10, tau, duration=0.05,
                                            max_speed=5.0, **kw)
    assert not ok[0]


def _swinging_through_the_top():
    """An Acrobot straight, just before upright and fast, and a goal of
    0.05 rad around upright: (robot, params, q, dq, tau, goal)."""
    robot = Robot.from_pattern('PA')
    goal = kernels.goal_vector(0.05, 0.8 * robot.straight_com_radius())
    return (robot, kernels.chain_params(robot), np.array([[np.pi - 0.3, 0.0]]),
            np.array([[3.0, 0.0]]), np.zeros((1, 2)), goal)


def test_goal_met_between_knots_stops_the_child():
    """The goal is tested at every substep; a child stops where it is met,
    and the state returned is that state."""
    robot, p, q, dq, tau, goal = _swinging_through_the_top()
    q1, dq1, ok, goal_time, counts = kernels.simulate_batch(
        p, q, dq, tau, duration=0.3, substep=0.005, goal=goal)
    h = 0.3 / counts[0]
    steps = np.rint(goal_time / h).astype(int)
    assert ok[0] and 0 < steps[0] < 60 and counts[0] == 60
    y, _, _, _ = kernels.point_polar_batch(p, q1, dq1, 'com',
                                           ('angle', 'radius'))
    assert np.pi - abs(y[0, 0]) < 0.05
    dense_q, _ = kernels.simulate_dense(p, q[0], dq[0], tau[0],
                                        duration=steps[0] * h,
                                        substeps=steps[0])
    np.testing.assert_allclose(dense_q[-1], q1[0], atol=1e-12)
    # one substep earlier the goal was not met
    y_prev, _, _, _ = kernels.point_polar_batch(
        p, dense_q[-2:-1], dense_q[-2:-1] * 0, 'com', ('angle', 'radius'))
    assert np.pi - abs(y_prev[0, 0]) >= 0.05


def test_dopri5_stops_at_the_goal_inside_a_step():
    """dopri5 tests the goal on its dense output every goal_dt s near the
    top: it stops at the first sample in the goal, with the state there
    (Pinocchio agrees), and goal_dt earlier the goal was not met."""
    robot, p, q, dq, tau, goal = _swinging_through_the_top()
    q1, dq1, ok, goal_time, _ = kernels.simulate_batch(
        p, q, dq, tau, duration=0.3, substep=0.03, integrator='dopri5',
        tolerance=1e-7, goal=goal, goal_dt=0.002)
    assert ok[0] and 0 < goal_time[0] < 0.3

    def top_distance(qq, vv):
        y, _, _, _ = kernels.point_polar_batch(p, qq[None], vv[None], 'com',
                                               ('angle', 'radius'))
        return np.pi - abs(y[0, 0])
    assert top_distance(q1[0], dq1[0]) < 0.05
    qq, vv = q[0].copy(), dq[0].copy()
    steps = 1000
    for _ in range(steps):
        qq, vv = rk4_step(robot, qq, vv, tau[0], goal_time[0] / steps)
    np.testing.assert_allclose(q1[0], qq, atol=1e-6)
    np.testing.assert_allclose(dq1[0], vv, atol=1e-6)
    qe, ve = q[0].copy(), dq[0].copy()
    for _ in range(steps):
        qe, ve = rk4_step(robot, qe, ve, tau[0], (goal_time[0] - 0.002) / steps)
    assert top_distance(qe, ve) >= 0.05


def test_fast_children_get_shorter_substeps():
    """RK4 substeps shrink where joints turn fast, and the result then
    matches Pinocchio's RK4 at that step."""
    robot = Robot.from_pattern('PAAAA')
    p = kernels.chain_params(robot)
    q = np.zeros((2, 5))
    dq = np.array([[0.5, 0, 0, 0, 0], [0, 0, 0, 30.0, -20.0]])
    tau = np.zeros((2, 5))
    q1, dq1, ok, _, counts = kernels.simulate_batch(
        p, q, dq, tau, duration=0.15, substep=0.005, angle_step=0.1)
    assert counts[0] == 30 and counts[1] >= 45   # 0.15 s x 30 rad/s / 0.1
    qq, vv = q[1].copy(), dq[1].copy()
    for _ in range(counts[1]):
        qq, vv = rk4_step(robot, qq, vv, tau[1], 0.15 / counts[1])
    np.testing.assert_allclose(q1[1], qq, atol=1e-10)
