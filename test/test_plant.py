"""The plant that is not the model (tspfl_core.plant): its accelerations
against Pinocchio's ``aba`` with ``model.armature`` set and the friction
torque taken off, its RK4 against the model's own (``chain.rk4_steps``)
when it adds nothing, and its refusals by name. No rclpy."""

import numpy as np
import pinocchio as pin
import pytest

from math_helpers import PATTERNS, random_robot, random_state

from tspfl_core.chain import chain_params, rk4_steps
from tspfl_core.model import Robot
from tspfl_core.plant import Plant, plant_accel_into, plant_links


def plant_accel(plant: Plant, q, dq, tau) -> np.ndarray:
    """q'' of the plant through its compiled function."""
    n = plant.links.n
    c = plant.chain
    out, M = np.empty(n), np.empty((n, n))
    plant_accel_into(np.asarray(q, float), np.asarray(dq, float),
                     np.asarray(tau, float), c.inertia, c.beta, c.ggamma,
                     plant.motor, plant.viscous, plant.coulomb,
                     plant.coulomb_velocity, out, M, np.empty(n), np.empty(n),
                     np.empty(n))
    return out


def random_plant(pattern, rng) -> Plant:
    robot = random_robot(pattern, rng)
    n = robot.n
    return Plant.make(robot, viscous=rng.uniform(0.0, 0.5, n),
                      coulomb=rng.uniform(0.0, 0.3, n),
                      coulomb_velocity=float(rng.uniform(0.005, 0.5)),
                      motor_inertia=rng.uniform(0.0, 0.05, n))


def reference_accel(plant: Plant, q, dq, tau) -> np.ndarray:
    """Pinocchio's aba on the plant's links with the motor inertia as
    armature and the friction torque subtracted."""
    model = plant.links.model.copy()
    model.armature = np.diag(plant.motor).copy()
    data = model.createData()
    return pin.aba(model, data, q, dq, tau - plant.friction(dq))


@pytest.mark.parametrize('pattern', PATTERNS)
def test_accelerations_are_pinocchio_aba_with_armature_and_friction(pattern):
    rng = np.random.default_rng(11)
    for _ in range(5):
        plant = random_plant(pattern, rng)
        for _ in range(20):
            q, dq = random_state(rng, plant.links.n)
            tau = rng.normal(0.0, 2.0, plant.links.n)
            np.testing.assert_allclose(
                plant_accel(plant, q, dq, tau),
                reference_accel(plant, q, dq, tau), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('pattern', ['PA', 'PAAAA', 'PAPAP'])
def test_a_full_motor_matrix_is_added_to_the_mass_matrix(pattern):
    """The motor inertia given whole (a geared drive couples joints):
    (M + M_motor) q'' = tau - f - (h + phi), with Pinocchio's crba and
    non-linear effects."""
    rng = np.random.default_rng(12)
    robot = random_robot(pattern, rng)
    n = robot.n
    A = rng.normal(0.0, 0.1, (n, n))
    motor = A @ A.T
    plant = Plant.make(robot, viscous=0.2, coulomb=0.1, motor_matrix=motor)
    model, data = robot.model, robot.data
    for _ in range(20):
        q, dq = random_state(rng, n)
        tau = rng.normal(0.0, 2.0, n)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        b = pin.nonLinearEffects(model, data, q, dq)
        ref = np.linalg.solve(M + motor, tau - plant.friction(dq) - b)
        np.testing.assert_allclose(plant_accel(plant, q, dq, tau), ref,
                                   rtol=1e-9, atol=1e-9)


def test_the_friction_torque_is_viscous_plus_smoothed_coulomb():
    robot = Robot.from_pattern('PA')
    plant = Plant.make(robot, viscous=[0.3, 0.1], coulomb=[0.2, 0.4],
                       coulomb_velocity=0.02)
    f = plant.friction([0.02, -1e6])
    assert f[0] == pytest.approx(0.3 * 0.02 + 0.5 * 0.2)       # half at v_c
    assert f[1] == pytest.approx(0.1 * -1e6 - 0.4, rel=1e-12)   # all of c
    assert plant.friction([0.0, 0.0]).tolist() == [0.0, 0.0]
    assert not plant.nominal and Plant.make(robot).nominal


@pytest.mark.parametrize('pattern', ['PA', 'AAAAA', 'PAAAA', 'PAPAP'])
def test_steps_without_friction_or_motor_are_the_models_rk4(pattern):
    """The plant's own RK4 with nothing added follows chain.rk4_steps to
    round-off (the same physics through M and h + phi instead of the
    absolute-angle form), the inputs unchanged, k steps = k calls."""
    rng = np.random.default_rng(13)
    robot = random_robot(pattern, rng)
    plant = Plant.make(robot)
    p = chain_params(robot)
    q, dq = random_state(rng, robot.n, speed=1.0)
    qa, dqa = q.copy(), dq.copy()
    for _ in range(100):
        tau = robot.full_torque(rng.normal(0.0, 1.0, robot.actuated.size))
        q0, dq0 = q.copy(), dq.copy()
        qn, dqn = plant.steps(q, dq, tau, 1e-3, 2)
        assert np.array_equal(q, q0) and np.array_equal(dq, dq0)
        q, dq = qn, dqn
        qa, dqa = rk4_steps(p, qa, dqa, tau, 1e-3, 2)
    np.testing.assert_allclose(q, qa, rtol=0, atol=1e-11)
    np.testing.assert_allclose(dq, dqa, rtol=0, atol=1e-10)
    x, dx = plant.steps(q, dq, tau, 1e-3, 3)
    y, dy = plant.steps(*plant.steps(q, dq, tau, 1e-3, 1), tau, 1e-3, 2)
    assert np.array_equal(x, y) and np.array_equal(dx, dy)


def test_steps_follow_pinocchio_rk4_with_armature_and_friction():
    rng = np.random.default_rng(14)
    plant = random_plant('PAPAA', rng)
    model = plant.links.model.copy()
    model.armature = np.diag(plant.motor).copy()
    data = model.createData()

    def accel(q, dq, tau):
        return pin.aba(model, data, q, dq, tau - plant.friction(dq))

    q, dq = random_state(rng, 5, speed=1.0)
    qr, dqr = q.copy(), dq.copy()
    dt = 1e-3
    for _ in range(200):
        tau = plant.links.full_torque(rng.normal(0.0, 1.0, 3))
        q, dq = plant.steps(q, dq, tau, dt)
        k1v, k1a = dqr, accel(qr, dqr, tau)
        k2v = dqr + 0.5 * dt * k1a
        k2a = accel(qr + 0.5 * dt * k1v, k2v, tau)
        k3v = dqr + 0.5 * dt * k2a
        k3a = accel(qr + 0.5 * dt * k2v, k3v, tau)
        k4v = dqr + dt * k3a
        k4a = accel(qr + dt * k3v, k4v, tau)
        qr = qr + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        dqr = dqr + dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
    np.testing.assert_allclose(q, qr, rtol=0, atol=1e-10)
    np.testing.assert_allclose(dq, dqr, rtol=0, atol=1e-9)


def test_plant_links_replace_only_what_is_given():
    robot = Robot.from_pattern('PAPAA', torque_limit=[1.0, 2.0, 3.0])
    same = plant_links(robot)
    assert same.spec == robot.spec
    assert plant_links(robot, mass=[], length=None).spec == robot.spec
    heavy = plant_links(robot, mass=[2.5])
    assert heavy.spec.masses == (2.5,) * 5
    assert heavy.spec.lengths == robot.spec.lengths
    assert heavy.spec.torque_limits == robot.spec.torque_limits
    assert heavy.spec.joint_names == robot.spec.joint_names
    assert plant_links(robot, inertia=[0.01, 0.02, 0.03, 0.04, 0.05]
                       ).spec.inertias == (0.01, 0.02, 0.03, 0.04, 0.05)


@pytest.mark.parametrize('kwargs, words', [
    (dict(mass=[1.0, 2.0]), 'plant.mass'),
    (dict(length=[-0.1]), 'plant.length'),
    (dict(com_distance=[float('nan')]), 'plant.com_distance'),
    (dict(inertia=[-1.0]), 'plant.inertia'),
])
def test_bad_links_are_refused_by_name(kwargs, words):
    with pytest.raises(ValueError, match=words):
        plant_links(Robot.from_pattern('PAAAA'), **kwargs)


@pytest.mark.parametrize('kwargs, words', [
    (dict(viscous=-0.1), 'plant.viscous_friction'),
    (dict(viscous=[0.1, 0.2]), 'plant.viscous_friction'),
    (dict(coulomb=float('inf')), 'plant.coulomb_friction'),
    (dict(coulomb_velocity=0.0), 'plant.coulomb_velocity'),
    (dict(motor_inertia=[0.1, -0.1, 0.0, 0.0, 0.0]), 'plant.motor_inertia'),
    (dict(motor_matrix=-np.eye(5)), 'plant.motor_inertia'),
])
def test_bad_joint_terms_are_refused_by_name(kwargs, words):
    with pytest.raises(ValueError, match=words):
        Plant.make(Robot.from_pattern('PAAAA'), **kwargs)
