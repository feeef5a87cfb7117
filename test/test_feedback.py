"""The plan's own feedback (tspfl_planner.feedback): a time-varying LQR on v.

The batch law and its linearization agree with the Pinocchio tracking law;
the gains are held per control period and travel in the plan message; and
on a plan of a robot with two passive joints the gains are what makes the
closed-loop check pass.
"""

import dataclasses

import numpy as np
import pytest

from tspfl_core import kernels
from tspfl_core.balance import lqr_gains
from tspfl_core.dynamics import rk4_step
from tspfl_core.model import Robot
from tspfl_core.task_space import make_task_space
from tspfl_core.tracking import (Reference, ReferenceTrajectory, TrackingGains,
                                 tracking_control)
from tspfl_planner import feedback
from tspfl_planner.planning import VerifyOptions, plan_swing_up
from tspfl_planner.search import SearchOptions
from tspfl_planner.verify import track_in_closed_loop
from tspfl_ros.messages import PlanError, reference_from_msg


def random_reference(robot, rng, p=2):
    n = robot.n
    tau = np.zeros(n)
    tau[robot.actuated] = rng.normal(0.0, 1.0, robot.actuated.size)
    return Reference(y=rng.normal(size=p), dy=rng.normal(size=p),
                     ddy=rng.normal(size=p),
                     q=rng.uniform(-np.pi, np.pi, n),
                     dq=rng.normal(0.0, 2.0, n), ddq=rng.normal(0.0, 2.0, n),
                     tau=tau, K=rng.normal(0.0, 3.0, (p, 2 * n)))


@pytest.mark.parametrize('pattern, task_name', [
    ('PAAAA', 'com_polar'), ('PAPAA', 'com_polar'), ('PAPAP', 'com_polar'),
    ('AAAAA', 'com_polar'), ('PA', 'theta_com'), ('PAAAA', 'theta_end')])
@pytest.mark.parametrize('feedforward', [True, False])
def test_batch_law_is_the_tracking_law(pattern, task_name, feedforward):
    """tracking_torque_batch at B states = tracking_control with the plan's
    gain (v = y_d'' - K dx) at each, unclipped."""
    rng = np.random.default_rng(3)
    robot = Robot.from_pattern(pattern)
    p = kernels.chain_params(robot)
    task = make_task_space(task_name)
    dim = task.dim
    gains = TrackingGains(feedforward=feedforward)
    refs = [random_reference(robot, rng, dim) for _ in range(30)]
    n = robot.n
    X = np.array([np.concatenate([r.q, r.dq]) + rng.normal(0, 0.05, 2 * n)
                  for r in refs])
    dv = np.array([-r.K @ (x - np.concatenate([r.q, r.dq]))
                   for r, x in zip(refs, X)])
    tau, G = feedback.tracking_torque_batch(p, task_name, X,
                                            feedback.stack_references(refs),
                                            dv, gains)
    for k, r in enumerate(refs):
        out = tracking_control(robot, task, X[k, :n], X[k, n:], r, gains,
                               clip=False)
        scale = 1.0 + np.abs(out.tau_unclipped).max()
        assert np.abs(tau[k] - out.tau_unclipped).max() <= 1e-8 * scale
        assert np.all(tau[k, robot.passive] == 0.0)


@pytest.mark.parametrize('feedforward', [True, False])
def test_linearization_matches_pinocchio_finite_differences(feedforward):
    """A - B K of the period map (law held 2 ms, two RK4 steps of 1 ms; the
    batch kernels) = central differences of the Pinocchio law with gain K
    and Pinocchio's RK4, for a random K: A, B and the way the law applies
    K together, with and without feed-forward."""
    rng = np.random.default_rng(5)
    robot = Robot.from_pattern('PAPAA')
    p = kernels.chain_params(robot)
    task = make_task_space('com_polar')
    gains = TrackingGains(feedforward=feedforward)
    n = robot.n
    refs = [random_reference(robot, rng) for _ in range(3)]
    A, B, _ = feedback._linearize(p, 'com_polar',
                                  feedback.stack_references(refs), gains,
                                  1e-3, 2)

    def period_map(r, x):
        tau = tracking_control(robot, task, x[:n], x[n:], r, gains,
                               clip=False).tau_unclipped
        q, dq = x[:n], x[n:]
        for _ in range(2):
            q, dq = rk4_step(robot, q, dq, tau, 1e-3)
        return np.concatenate([q, dq])
    eps = 1e-6
    for k, r in enumerate(refs):
        x0 = np.concatenate([r.q, r.dq])
        closed = A[k] - B[k] @ r.K
        for i in range(2 * n):
            e = np.zeros(2 * n)
            e[i] = eps
            col = (period_map(r, x0 + e) - period_map(r, x0 - e)) / (2 * eps)
            assert np.allclose(closed[:, i], col, rtol=1e-5, atol=1e-5)


def test_lqr_gains_solve_the_riccati_equation():
    """Constant A, B over a long horizon: K[0] is the infinite-horizon gain.
    Scalar case against the closed form of the discrete Riccati equation;
    a random unstable 4-state, 2-input system is stabilized."""
    a, b, q, r = 1.3, 0.7, 2.0, 0.5
    k = 400
    K = lqr_gains(np.full((k, 1, 1), a), np.full((k, 1, 1), b),
                           np.array([[q]]), np.full((k, 1, 1), r))
    # s = q + a^2 s - (a b s)^2 / (r + b^2 s), solved for s > 0
    c2, c1, c0 = b * b, r - a * a * r - q * b * b, -q * r
    s_inf = (-c1 + np.sqrt(c1 * c1 - 4 * c2 * c0)) / (2 * c2)
    assert K[0, 0, 0] == pytest.approx(a * b * s_inf / (r + b * b * s_inf),
                                       rel=1e-12)
    rng = np.random.default_rng(0)
    A = np.eye(4) + 0.3 * rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 2))
    assert max(abs(np.linalg.eigvals(A))) > 1.0
    K = lqr_gains(np.repeat(A[None], k, 0), np.repeat(B[None], k, 0),
                           np.eye(4), np.repeat(np.eye(2)[None], k, 0))
    assert max(abs(np.linalg.eigvals(A - B @ K[0]))) < 1.0


def test_verify_options_are_validated_by_name():
    with pytest.raises(ValueError, match='verify.control_period'):
        VerifyOptions(control_period=0.0025).validate()
    with pytest.raises(ValueError, match='verify.fine_step'):
        VerifyOptions(fine_step=0.0).validate()
    with pytest.raises(ValueError, match='verify.hold'):
        VerifyOptions(hold=-1.0).validate()
    with pytest.raises(ValueError, match='feedback.q_weight'):
        VerifyOptions(feedback=feedback.FeedbackOptions(
            q_weight=-1.0)).validate()
    assert VerifyOptions().validate() == VerifyOptions()


def test_gains_need_a_positive_period():
    robot = Robot.from_pattern('PAPAA')
    with pytest.raises(ValueError, match='feedback_period'):
        dataclasses.replace(short_trajectory(robot, np.zeros((4, 2, 10))),
                            feedback_period=0.0)


def short_trajectory(robot, K):
    n = robot.n
    t = np.array([0.0, 0.004, 0.008])
    z = np.zeros((3, n))
    return ReferenceTrajectory(t=t, y=np.zeros((3, 2)), dy=np.zeros((3, 2)),
                               ddy=np.zeros((3, 2)), q=z, dq=z, ddq=z,
                               tau=z, feedback_gains=K, feedback_period=0.002)


def test_gains_are_held_per_period_and_dropped_after_the_plan():
    robot = Robot.from_pattern('PAPAA')
    K = np.arange(4 * 2 * 10, dtype=float).reshape(4, 2, 10)
    traj = short_trajectory(robot, K)
    # 1e-9 * k * 2e6 is not exact: the 1 ns rule picks the period that
    # starts at the sample
    for time, i in ((0.0, 0), (0.0019, 0), (0.002 - 1e-12, 1), (0.0041, 2),
                    (0.006, 3), (0.0079, 3)):
        assert np.array_equal(traj.at(time).K, K[i]), time
    assert traj.at(0.008).K is None
    assert traj.at(1.0).K is None


def test_plan_feedback_off_means_pd():
    rng = np.random.default_rng(2)
    robot = Robot.from_pattern('PAAAA')
    task = make_task_space('com_polar')
    r = random_reference(robot, rng)
    q, dq = r.q + 0.01, r.dq - 0.02
    with_k = tracking_control(robot, task, q, dq, r, TrackingGains())
    off = tracking_control(robot, task, q, dq, r,
                           TrackingGains(plan_feedback=False))
    pd = tracking_control(robot, task, q, dq,
                          dataclasses.replace(r, K=None), TrackingGains())
    assert np.array_equal(off.tau_unclipped, pd.tau_unclipped)
    assert with_k.plan_feedback and not off.plan_feedback and not pd.plan_feedback
    assert not np.allclose(with_k.v, pd.v)
    assert np.allclose(with_k.v, r.ddy - r.K @ np.concatenate(
        [q - r.q, dq - r.dq]))


def test_feedback_options_are_validated_by_name():
    for name, value in (('q_weight', -1.0), ('dq_weight', float('nan')),
                        ('torque_weight', float('inf'))):
        with pytest.raises(ValueError, match=f'feedback.{name}'):
            dataclasses.replace(feedback.FeedbackOptions(),
                                **{name: value}).validate()
    with pytest.raises(ValueError, match='q_weight'):
        feedback.FeedbackOptions(q_weight=0.0, dq_weight=0.0).validate()


def test_gains_survive_the_plan_message_in_the_robots_joint_order():
    from msg_samples import make_plan
    msg = make_plan(seed=4)
    robot = Robot.from_pattern(msg.joint_pattern)
    n = robot.n
    sent = np.array(msg.feedback_gains).reshape(-1, 2, 2 * n)
    # the message lists the joints reversed: the reader must reorder
    names = list(msg.joint_names)
    msg.joint_names = names[::-1]
    msg.joint_trajectory.joint_names = names[::-1]
    for pt in msg.joint_trajectory.points:
        for f in ('positions', 'velocities', 'accelerations', 'effort'):
            setattr(pt, f, list(getattr(pt, f))[::-1])
    K = sent.copy()
    K[:, :, :n] = sent[:, :, :n][:, :, ::-1]
    K[:, :, n:] = sent[:, :, n:][:, :, ::-1]
    msg.feedback_gains = K.ravel().tolist()
    got = reference_from_msg(robot, msg).trajectory
    assert got.feedback_period == 0.5
    assert np.array_equal(got.feedback_gains, sent)


@pytest.mark.parametrize('change,field', [
    (lambda m: setattr(m, 'feedback_gains', [1.0] * 7), 'feedback_gains'),
    (lambda m: setattr(m, 'feedback_gains',
                       [float('nan')] + list(m.feedback_gains)[1:]),
     'feedback_gains'),
    (lambda m: setattr(m, 'feedback_period', 0.0), 'feedback_period'),
    # gains for half of the plan only
    (lambda m: setattr(m, 'feedback_gains', list(m.feedback_gains)[:20]),
     'feedback_gains'),
    (lambda m: setattr(m, 'feedback_period', 0.25), 'feedback_gains'),
])
def test_bad_gains_in_a_plan_are_refused_by_name(change, field):
    from msg_samples import make_plan
    msg = make_plan(seed=4)
    robot = Robot.from_pattern(msg.joint_pattern)
    change(msg)
    with pytest.raises(PlanError, match=field):
        reference_from_msg(robot, msg)


@pytest.mark.slow
def test_papaa_plan_passes_the_closed_loop_check_only_with_its_feedback():
    """The config's PAPAA search (seed 1): its plan reaches level 1 in the
    closed-loop check with the plan's gains, and not with PD on y alone
    (the drift of two passive joints, docs/planner.md)."""
    robot = Robot.from_pattern('PAPAA', torque_limit=2.0)
    opts = SearchOptions().with_overrides(energy='com', max_time=300.0)
    verify = VerifyOptions()
    z = np.zeros(robot.n)
    out = plan_swing_up(robot, z, z, opts, seed=1, verify=verify)
    assert out.success, out.message
    assert out.closed_loop.level >= 1
    assert out.plan.trajectory.feedback_gains is not None
    pd = track_in_closed_loop(
        robot, out.plan, gains=dataclasses.replace(verify.gains,
                                                   plan_feedback=False),
        physics_step=verify.fine_step, control_period=verify.control_period,
        hold=verify.hold, goal=opts.goal)
    assert pd.level == 0
    assert pd.saturated_fraction > 0.5 > out.closed_loop.saturated_fraction


def test_a_failed_design_leaves_the_plan_without_gains_and_says_why():
    """Undamped law at the straight hanging pose: Jbar loses rank, the
    batch inverse fails; the plan goes on with PD on y and a note."""
    import types
    from tspfl_planner.planning import add_feedback
    robot = Robot.from_pattern('PAAAA')
    traj = short_trajectory(robot, None)
    plan = types.SimpleNamespace(trajectory=traj, task='com_polar')
    note = add_feedback(robot, plan, VerifyOptions(
        gains=TrackingGains(damping=0.0)))
    assert 'no feedback gains' in note and 'PD on y' in note
    assert traj.feedback_gains is None
    assert add_feedback(robot, plan, VerifyOptions()) == ''
    assert traj.feedback_gains.shape == (4, 2, 10)
