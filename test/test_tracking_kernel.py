"""The compiled tracking law (tracking.TrackingLaw) is tracking_control:
to round-off where it runs compiled, exactly where it defers. No rclpy."""

import dataclasses
import itertools
import math
import zlib

import numpy as np
import pytest

from tspfl_core.dynamics import NonFiniteStateError
from tspfl_core.model import Robot
from tspfl_core.task_space import make_task_space
from tspfl_core.tracking import (Reference, TrackingGains, TrackingLaw,
                                 tracking_control)

FIELDS = ('tau', 'tau_unclipped', 'v', 'y', 'dy', 'error')


def _reference(robot, p, rng, q, dq, with_K):
    n = robot.n
    tau = robot.full_torque(rng.normal(0.0, 2.0, robot.actuated.size))
    return Reference(rng.normal(0, 2, p), rng.normal(0, 2, p),
                     rng.normal(0, 2, p), q + rng.normal(0, 0.2, n),
                     dq + rng.normal(0, 0.2, n), rng.normal(0, 2, n), tau,
                     rng.normal(0, 5, (p, 2 * n)) if with_K else None)


def _same(robot, a, b, tol):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape, f
        np.testing.assert_allclose(y, x, rtol=tol, atol=tol, err_msg=f)
    assert a.sigma_min == pytest.approx(b.sigma_min, rel=1e-9, abs=1e-12)
    assert (a.rank_ok, a.plan_feedback) == (b.rank_ok, b.plan_feedback)
    # saturation agrees wherever the torque is not at the limit itself
    off = ~np.isclose(np.abs(a.tau_unclipped), robot.torque_limits, rtol=1e-9)
    assert np.array_equal(a.saturated[off], b.saturated[off])


@pytest.mark.parametrize('pattern', ['PA', 'PAA', 'AAAAA', 'PAAAA', 'PAPAA',
                                     'PAPAP', 'APAAA'])
@pytest.mark.parametrize('task_name', ['com_polar', 'theta_com', 'theta_end',
                                       'end_polar'])
def test_compiled_law_equals_the_reference(pattern, task_name):
    """Random states and references, with and without the plan's feedback
    gains, feed-forward on and off, clipping on and off."""
    rng = np.random.default_rng(zlib.crc32(f'{pattern} {task_name}'.encode()))
    n = len(pattern)
    lengths = rng.uniform(0.1, 0.4, n)        # unequal links throughout
    robot = Robot.from_pattern(
        pattern, mass=rng.uniform(0.5, 3.0, n), length=lengths,
        inertia=rng.uniform(0.01, 0.08, n),
        com_distance=lengths * rng.uniform(0.2, 0.8, n),
        torque_limit=rng.uniform(1.0, 4.0, pattern.count('A')))
    task = make_task_space(task_name)
    p = task.dim
    calls = deferred = 0
    for feedforward, clip, plan_feedback in itertools.product(
            (True, False), (True, False), (True, False)):
        gains = TrackingGains(kp=[100.0, 60.0][:p], kd=[20.0, 15.0][:p],
                              feedforward=feedforward,
                              plan_feedback=plan_feedback)
        law = TrackingLaw(robot, task, gains, clip=clip)
        assert law.compiled
        for k in range(25):
            q = rng.uniform(-np.pi, np.pi, robot.n)
            dq = rng.normal(0.0, 2.0, robot.n)
            ref = _reference(robot, p, rng, q, dq, with_K=k % 2 == 1)
            want = tracking_control(robot, task, q, dq, ref, gains,
                                    clip=clip)
            got = law(q, dq, ref)
            _same(robot, want, got, 1e-8)
        calls += 25
        deferred += law.deferred
    if robot.actuated.size < p:     # (the Acrobot's l = 1 < p = 2)
        assert deferred == calls
    else:
        assert deferred < calls / 2


def test_where_the_closed_form_does_not_hold_it_is_the_reference_exactly():
    """Hanging straight, J_radius vanishes (rank loss of com_polar); the
    Acrobot has one actuated joint for two task coordinates. Both go
    through tracking_control itself."""
    rng = np.random.default_rng(5)
    cases = [(Robot.from_pattern('PAAAA'), np.zeros(5)),
             (Robot.from_pattern('PA'), np.array([0.4, -0.7]))]
    task = make_task_space('com_polar')
    for robot, q in cases:
        dq = rng.normal(0.0, 1.0, robot.n)
        ref = _reference(robot, 2, rng, q, dq, with_K=False)
        want = tracking_control(robot, task, q, dq, ref, TrackingGains())
        law = TrackingLaw(robot, task)
        got = law(q, dq, ref)
        assert law.deferred == 1
        for f in FIELDS + ('saturated',):
            assert np.array_equal(getattr(got, f), getattr(want, f)), f
        assert got.sigma_min == want.sigma_min


def test_joint_task_spaces_use_the_reference_law():
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('collocated')
    law = TrackingLaw(robot, task)
    assert not law.compiled
    rng = np.random.default_rng(6)
    q, dq = rng.normal(0, 1, 5), rng.normal(0, 1, 5)
    ref = _reference(robot, 4, rng, q, dq, with_K=False)
    want = tracking_control(robot, task, q, dq, ref, TrackingGains())
    assert np.array_equal(law(q, dq, ref).tau, want.tau)


def _outcome(law, q, dq, ref):
    try:
        return law(q, dq, ref).tau.tolist()
    except ValueError as exc:
        return f'ValueError: {exc}'


def test_references_it_cannot_take_go_to_the_reference_law():
    """A list, a read-only array, a NaN or a wrong size in the reference:
    the compiled law leaves the call to tracking_control, which answers it
    (the same output) or refuses it (the same error)."""
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    law = TrackingLaw(robot, task)
    rng = np.random.default_rng(8)
    q, dq = rng.uniform(-2, 2, 5), rng.normal(0, 1, 5)
    ref = _reference(robot, 2, rng, q, dq, with_K=True)
    frozen = ref.y.copy()
    frozen.flags.writeable = False
    for other in (dataclasses.replace(ref, y=list(ref.y)),
                  dataclasses.replace(ref, y=frozen)):
        got = law(q, dq, other)
        want = tracking_control(robot, task, q, dq, other, TrackingGains())
        assert np.array_equal(got.tau, want.tau)
    assert law.deferred == 2
    nan_q = ref.q.copy()
    nan_q[2] = math.nan                # the null-space reference: NaN
    bad = [dataclasses.replace(ref, q=nan_q),
           dataclasses.replace(ref, y=ref.y[:1]),
           dataclasses.replace(ref, K=ref.K[:, :5])]
    for other in bad:               # the same answer, or the same error
        assert _outcome(law, q, dq, other) == _outcome(
            lambda *a: tracking_control(robot, task, *a, TrackingGains()),
            q, dq, other)
    assert law.deferred == 2 + len(bad)
    with pytest.raises(ValueError, match='damping'):
        TrackingLaw(robot, task, TrackingGains(damping=-1.0))


def test_bad_states_are_refused_as_by_the_reference():
    robot = Robot.from_pattern('PAAAA')
    law = TrackingLaw(robot, make_task_space('com_polar'))
    rng = np.random.default_rng(7)
    ref = _reference(robot, 2, rng, np.zeros(5), np.zeros(5), with_K=False)
    with pytest.raises(NonFiniteStateError):
        law(np.array([0.1, math.nan, 0, 0, 0]), np.zeros(5), ref)
    with pytest.raises(ValueError, match='shape'):
        law(np.zeros(4), np.zeros(4), ref)
    # folded so that the COM sits on the pivot: polar coordinates fail
    two = Robot.from_pattern('PA', mass=[1.0, 1.0], length=[0.2, 0.4],
                             com_distance=[0.1, 0.3])
    with pytest.raises(ValueError, match='pivot'):
        TrackingLaw(two, make_task_space('com_polar'))(
            np.array([0.0, math.pi]), np.zeros(2),
            _reference(two, 2, rng, np.zeros(2), np.zeros(2), with_K=False))
