"""Task spaces: y, J and the drift J'q' against finite differences of f."""

from __future__ import annotations

import numpy as np
import pytest

from math_helpers import random_state
from tspfl_core.dynamics import NonFiniteStateError
from tspfl_core.model import Robot
from tspfl_core.task_space import (TASK_SPACES, JointCoordinates, PointPolar,
                                   TaskSpace, TaskState, make_task_space,
                                   wrap_angle)

FD_PATTERNS = ('PA', 'AP', 'PAAAA', 'PAPAP', 'PAPAAPAAPA')


def _diff(task, a, b):
    """a - b, angle coordinates the short way round."""
    d = np.asarray(a) - np.asarray(b)
    periodic = np.array(task.periodic, dtype=bool)
    return np.where(periodic, wrap_angle(d), d) if periodic.size else d


# every task space on every pattern, but y = q1 where there is no q1
FD_CASES = [(pattern, name) for pattern in FD_PATTERNS
            for name in sorted(TASK_SPACES)
            if not (name == 'noncollocated' and 'P' not in pattern)]


@pytest.mark.parametrize('pattern,name', FD_CASES)
def test_jacobian_and_drift_match_finite_differences(pattern, name):
    """J = df/dq by central differences (h = 1e-6); the drift J'q' is y''
    along q(t) = q + q' t (zero joint acceleration), by the 4th-order
    central second difference of y(t) (h = 2.5e-4 s); y' = J q'."""
    robot = Robot.from_pattern(pattern)
    task = make_task_space(name)
    rng = np.random.default_rng(11 + FD_PATTERNS.index(pattern))
    f = lambda q: task.evaluate(robot, q, np.zeros(robot.n)).y  # noqa: E731
    for _ in range(25):
        q, dq = random_state(rng, robot.n)
        ts = task.evaluate(robot, q, dq)
        h = 1e-6
        J_fd = np.column_stack([_diff(task, f(q + h * e), f(q - h * e)) / (2 * h)
                                for e in np.eye(robot.n)])
        scale = max(1.0, np.abs(ts.J).max())
        assert np.abs(J_fd - ts.J).max() <= 1e-7 * scale
        h = 2.5e-4
        y = [f(q + k * h * dq) for k in (-2, -1, 0, 1, 2)]
        d = [_diff(task, yk, y[2]) for yk in y]          # y(t) - y(0)
        ddy = (-d[0] + 16 * d[1] + 16 * d[3] - d[4]) / (12 * h * h)
        scale = max(1.0, np.abs(ts.drift).max())
        assert np.abs(ddy - ts.drift).max() <= 1e-6 * scale, (q, dq)
        np.testing.assert_allclose(ts.dy, ts.J @ dq, rtol=1e-12, atol=1e-12)


def test_angle_conventions():
    """q = 0 hangs (theta = 0, r = straight radius); upright theta = pi; a
    rigid chain at angle a has theta_com = theta_end = a."""
    robot = Robot.from_pattern('PAAAA')
    zero = np.zeros(5)
    com = make_task_space('com_polar').evaluate(robot, zero, zero)
    np.testing.assert_allclose(com.y, [0.0, robot.straight_com_radius()],
                               atol=1e-15)
    assert robot.straight_com_radius() == pytest.approx(0.5)
    up, _ = robot.upright_state()
    assert abs(abs(make_task_space('theta_com').evaluate(
        robot, up, zero).y[0]) - np.pi) < 1e-12
    for a in (0.3, -1.2, 2.5):
        q = np.zeros(5)
        q[0] = a
        assert make_task_space('theta_com').evaluate(
            robot, q, zero).y[0] == pytest.approx(a)
        end = make_task_space('end_polar').evaluate(robot, q, zero)
        np.testing.assert_allclose(end.y, [a, 1.0])
    # theta_end of a bent Acrobot by plane geometry
    robot = Robot.from_pattern('PA', length=[1.0, 2.0])
    q = np.array([0.4, 0.9])
    s = np.sin(0.4) + 2 * np.sin(1.3)
    d = np.cos(0.4) + 2 * np.cos(1.3)
    y = make_task_space('end_polar').evaluate(robot, q, np.zeros(2)).y
    np.testing.assert_allclose(y, [np.arctan2(s, d), np.hypot(s, d)])


def test_joint_coordinates_select_joints():
    robot = Robot.from_pattern('PAPAA')
    q = np.arange(5) * 0.1
    dq = -np.arange(5) * 1.0
    col = JointCoordinates('actuated').evaluate(robot, q, dq)
    np.testing.assert_array_equal(col.y, q[[1, 3, 4]])
    np.testing.assert_array_equal(col.dy, dq[[1, 3, 4]])
    np.testing.assert_array_equal(col.J, np.eye(5)[[1, 3, 4]])
    np.testing.assert_array_equal(col.drift, 0.0)
    non = JointCoordinates('passive')
    np.testing.assert_array_equal(non.evaluate(robot, q, dq).y, q[[0, 2]])
    assert non.names == ('joint1', 'joint3')
    with pytest.raises(ValueError, match='no passive'):
        non.evaluate(Robot.from_pattern('AAA'), np.zeros(3), np.zeros(3))


def test_registry_names_and_errors():
    assert set(TASK_SPACES) >= {'com_polar', 'theta_com', 'theta_end',
                                'collocated', 'noncollocated'}
    assert make_task_space('com_polar').names == ('theta_com', 'r_com')
    assert make_task_space('com_polar').periodic == (True, False)
    assert make_task_space('theta_end').names == ('theta_end',)
    with pytest.raises(ValueError, match='task_space'):
        make_task_space('theta_knee')
    with pytest.raises(ValueError, match='point'):
        PointPolar('elbow')
    with pytest.raises(ValueError, match='coords'):
        PointPolar('com', ('angle', 'height'))


def test_new_task_space_is_one_small_class():
    """A user task space: implement compute(); evaluate() validates."""
    class FirstJointSine(TaskSpace):
        names = ('sin_q1',)
        periodic = (False,)

        def compute(self, robot, q, dq):
            J = np.zeros((1, robot.n))
            J[0, 0] = np.cos(q[0])
            return TaskState(np.array([np.sin(q[0])]),
                             J @ dq, J, np.array([-np.sin(q[0]) * dq[0] ** 2]))

    robot = Robot.from_pattern('PA')
    ts = FirstJointSine().evaluate(robot, [0.5, 0.0], [2.0, 0.0])
    assert ts.drift[0] == pytest.approx(-np.sin(0.5) * 4.0)
    with pytest.raises(NonFiniteStateError):
        FirstJointSine().evaluate(robot, [np.nan, 0.0], [0.0, 0.0])


@pytest.mark.parametrize('name', sorted(TASK_SPACES))
def test_non_finite_state_raises(name):
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space(name)
    for bad in (np.nan, np.inf):
        q = np.zeros(5)
        q[3] = bad
        with pytest.raises(NonFiniteStateError, match='q'):
            task.evaluate(robot, q, np.zeros(5))
        with pytest.raises(NonFiniteStateError, match='dq'):
            task.evaluate(robot, np.zeros(5), q)


def test_polar_coordinates_refuse_point_at_pivot():
    """r = 0: the angle and J ~ 1/r are undefined; a clear error, not NaN."""
    robot = Robot.from_pattern('PA', length=[0.5, 0.5])
    with pytest.raises(ValueError, match='pivot'):
        make_task_space('theta_end').evaluate(robot, [np.pi / 2, np.pi],
                                              [0.0, 0.0])


def test_wrap_angle():
    x = np.array([0.0, np.pi, -np.pi, 3 * np.pi, 7.0, -7.0, 1e-3])
    w = wrap_angle(x)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(x), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(x), atol=1e-12)
    assert w[1] == pytest.approx(np.pi) and w[2] == pytest.approx(np.pi)
