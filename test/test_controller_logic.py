"""The controller's plain logic: plan messages back to a reference, when to
re-plan, rank-loss grace, the task target, and the one-map feed-forward of
the tracking law against the two-map form it replaces."""

import math

import numpy as np
import pytest

from tspfl_controller.supervision import (RankWatch, ReplanMonitor,
                                          ReplanSettings, target_point)
from tspfl_core.model import Robot
from tspfl_core.pfl import pfl_map
from tspfl_core.task_space import make_task_space
from tspfl_core.tracking import (Reference, ReferenceTrajectory, TrackingGains,
                                 tracking_control)


# -- the tracking law --------------------------------------------------------

def two_map_tracking_torque(robot, task, q, dq, ref, gains):
    """The feed-forward law as written: tau_d + law(v, r) - law(y_d'', q2_d'')
    with two full law evaluations (the plain reference implementation)."""
    A = robot.actuated
    r = (ref.ddq[A] + gains.kd_joint * (ref.dq[A] - dq[A])
         + gains.kp_joint * (ref.q[A] - q[A]))
    kw = dict(null_space='reference', damping=gains.damping,
              rank_threshold=gains.rank_threshold)
    law = pfl_map(robot, q, dq, task, ddq2_ref=r, **kw)
    on_plan = pfl_map(robot, q, dq, task, ddq2_ref=ref.ddq[A], **kw)
    ts = law.task
    err = (np.asarray(ref.y) - ts.y)
    periodic = np.array(task.periodic, dtype=bool)
    err = np.where(periodic, np.pi - np.mod(np.pi - err, 2 * np.pi), err)
    v = ref.ddy + gains.kd * (ref.dy - ts.dy) + gains.kp * err
    return ref.tau[A] + law.torque(v) - on_plan.torque(ref.ddy)


@pytest.mark.parametrize('pattern, task_name', [
    ('PAAAA', 'com_polar'), ('PAPAA', 'com_polar'), ('PAPAP', 'com_polar'),
    ('AAAAA', 'com_polar'), ('PA', 'theta_com'), ('PAAAA', 'theta_end'),
    ('PAA', 'com_polar')])
def test_one_map_feedforward_equals_two_maps(pattern, task_name):
    robot = Robot.from_pattern(pattern)
    task = make_task_space(task_name)
    rng = np.random.default_rng(7)
    n, p = robot.n, task.dim
    gains = TrackingGains()
    for trial in range(40):
        scale = 0.0 if trial == 0 else 1.0       # trial 0: hanging, rank loss
        q, dq = scale * rng.normal(size=n), scale * rng.normal(size=n)
        ref = Reference(rng.normal(size=p), rng.normal(size=p),
                        rng.normal(size=p), rng.normal(size=n),
                        rng.normal(size=n), rng.normal(size=n),
                        robot.full_torque(rng.normal(size=robot.actuated.size)))
        want = two_map_tracking_torque(robot, task, q, dq, ref, gains)
        got = tracking_control(robot, task, q, dq, ref, gains, clip=False)
        scale = 1.0 + np.max(np.abs(want))
        assert np.max(np.abs(got.tau_unclipped[robot.actuated] - want)) < 1e-9 * scale
        assert np.all(got.tau[robot.passive] == 0.0)


def test_reference_sampling_is_the_linear_interpolation():
    rng = np.random.default_rng(3)
    k, p, n = 30, 2, 5
    t = np.cumsum(rng.uniform(0.001, 0.01, size=k)) - 0.001
    t[0] = 0.0
    arrays = [rng.normal(size=(k, p)) for _ in range(3)] + \
        [rng.normal(size=(k, n)) for _ in range(4)]
    traj = ReferenceTrajectory(t, *arrays)
    for time in rng.uniform(-0.05, t[-1] + 0.05, size=200):
        ref = traj.at(time)
        if time >= t[-1]:
            assert np.array_equal(ref.q, arrays[3][-1])
            assert not ref.dq.any() and not ref.ddy.any()
            continue
        i = max(0, min(np.searchsorted(t, time, side='right') - 1, k - 2))
        a = min(max((time - t[i]) / (t[i + 1] - t[i]), 0.0), 1.0)
        for got, x in zip((ref.y, ref.dy, ref.ddy, ref.q, ref.dq, ref.ddq),
                          arrays[:6]):
            assert np.allclose(got, (1 - a) * x[i] + a * x[i + 1], atol=1e-14)
        assert np.array_equal(ref.tau, arrays[6][i])


# -- plan messages -------------------------------------------------------------

@pytest.fixture(scope='module')
def short_plan():
    """A real plan (the planner's search cut at 4 steps) and its message."""
    from std_msgs.msg import Header
    from tspfl_ros.messages import plan_to_msg
    from tspfl_planner.planner_node import NODE_DEFAULTS
    from tspfl_planner.planning import VerifyOptions, plan_swing_up
    robot = Robot.from_pattern('PAAAA')
    out = plan_swing_up(robot, np.zeros(5), np.zeros(5),
                        NODE_DEFAULTS.with_overrides(depth_limit=4), seed=2,
                        verify=VerifyOptions(closed_loop=False))
    msg = plan_to_msg(robot, out, seed=2, header=Header(frame_id='pivot'),
                      verify_step=1e-3, segment_tolerance=5e-3)
    return robot, out.plan, msg


def test_plan_message_round_trip(short_plan):
    from tspfl_ros.messages import plan_key, reference_from_msg
    robot, plan, msg = short_plan
    tracked = reference_from_msg(robot, msg)
    want, got = plan.trajectory, tracked.trajectory
    assert np.allclose(got.t, want.t, atol=1e-9)
    for f in ('y', 'dy', 'ddy', 'q', 'dq', 'ddq', 'tau'):
        assert np.array_equal(getattr(got, f), getattr(want, f)), f
    assert tracked.task == 'com_polar'
    assert tracked.coordinate_names == ('theta_com', 'r_com')
    assert tracked.seed == 2 and tracked.key == plan_key(msg)
    assert tracked.duration == pytest.approx(plan.duration, abs=1e-9)


def test_plan_message_in_another_joint_order(short_plan):
    from tspfl_ros.messages import reference_from_msg
    robot, plan, msg = short_plan
    import copy
    m = copy.deepcopy(msg)
    order = [4, 3, 2, 1, 0]
    m.joint_trajectory.joint_names = [msg.joint_trajectory.joint_names[i] for i in order]
    for pt in m.joint_trajectory.points:
        for f in ('positions', 'velocities', 'accelerations', 'effort'):
            setattr(pt, f, [getattr(pt, f)[i] for i in order])
    got = reference_from_msg(robot, m).trajectory
    assert np.array_equal(got.q, plan.trajectory.q)
    assert np.array_equal(got.tau, plan.trajectory.tau)


def test_plans_that_cannot_be_tracked_are_refused(short_plan):
    import copy
    from tspfl_ros.messages import PlanError, reference_from_msg
    robot, plan, msg = short_plan

    def refused(edit, match):
        m = copy.deepcopy(msg)
        edit(m)
        with pytest.raises(PlanError, match=match):
            reference_from_msg(robot, m)
    refused(lambda m: setattr(m, 'joint_pattern', 'PAPAA'), 'joint_pattern')
    refused(lambda m: setattr(m.joint_trajectory, 'joint_names',
                              ['a', 'b', 'c', 'd', 'e']), 'joint_names')
    refused(lambda m: setattr(m.task_space_trajectory, 'task_space', 'x'),
            'task_space')
    refused(lambda m: setattr(m.joint_trajectory, 'points', []), 'no points')
    refused(lambda m: m.task_space_trajectory.points.pop(), 'points')

    def nan(m):
        m.joint_trajectory.points[3].positions[1] = math.nan
    refused(nan, 'NaN')

    def passive(m):
        m.joint_trajectory.points[0].effort[0] = 0.5
    refused(passive, 'passive')

    def short_row(m):
        m.joint_trajectory.points[2].velocities = [0.0] * 4
    refused(short_row, 'velocities')

    def backwards(m):
        pts = m.joint_trajectory.points
        pts[1].time_from_start, pts[2].time_from_start = \
            pts[2].time_from_start, pts[1].time_from_start
    refused(backwards, 'increase')
    robot2 = Robot.from_pattern('PA')
    with pytest.raises(PlanError, match='joint_pattern'):
        reference_from_msg(robot2, msg)


# -- supervision ---------------------------------------------------------------

def test_replan_on_tracking_error_then_min_interval_then_max_attempts():
    m = ReplanMonitor(ReplanSettings(error_threshold=(0.3, 0.05),
                                     error_duration=0.0,
                                     saturation_fraction=2.0, window=0.5,
                                     min_interval=1.0, max_attempts=2))
    assert m.update(0.0, [0.1, 0.01], False) is None
    reason = m.update(0.002, [0.1, -0.06], False)
    assert reason and 'coordinate 1' in reason and m.attempts == 1
    assert m.update(0.5, [1.0, 1.0], False) is None         # too soon
    assert m.update(1.01, [-0.4, 0.0], False) is not None   # angle, signed
    assert m.attempts == 2
    assert m.update(5.0, [1.0, 1.0], False) is None         # attempts spent


def test_replan_thresholds_fit_the_plans_task():
    """The default (theta_com, r_com) pair on a one-coordinate plan (the
    Acrobot's theta_com) is its first value, one value is every
    coordinate's; the monitor takes a plan of either size."""
    from tspfl_controller.supervision import thresholds_for
    assert thresholds_for((1.0, 0.15), 1).tolist() == [1.0]
    assert thresholds_for((0.5,), 3).tolist() == [0.5, 0.5, 0.5]
    assert thresholds_for((1.0, 0.15), 3).tolist() == [1.0, 0.15, 0.15]
    m = ReplanMonitor(ReplanSettings(error_duration=0.0,
                                     saturation_fraction=2.0))
    assert m.update(0.0, [0.5], False) is None
    assert m.update(0.002, [1.5], False) is not None


def test_replan_on_error_needs_it_to_persist():
    m = ReplanMonitor(ReplanSettings(error_threshold=(1.0,), error_duration=0.3,
                                     saturation_fraction=2.0))
    # 0.2 s above the threshold, 0.1 s below, again and again: never
    for k in range(1500):
        assert m.update(k * 0.002, [1.5 if k % 150 < 100 else 0.2], True) is None
    m = ReplanMonitor(ReplanSettings(error_threshold=(1.0,), error_duration=0.3,
                                     saturation_fraction=2.0))
    reasons = [m.update(k * 0.002, [-1.5], False) for k in range(200)]
    first = next(i for i, r in enumerate(reasons) if r)
    assert first * 0.002 == pytest.approx(0.3, abs=0.003)
    assert 'for 0.30 s' in reasons[first]


def test_replan_on_saturation_needs_a_full_window():
    m = ReplanMonitor(ReplanSettings(error_threshold=(0.0,),
                                     saturation_fraction=0.9, window=0.5,
                                     min_interval=0.0, max_attempts=10))
    t = 0.0
    for k in range(200):            # 0.4 s saturated: window not yet full
        t = k * 0.002
        assert m.update(t, [9.9], True) is None
    reason = None
    for k in range(200, 300):
        t = k * 0.002
        reason = reason or m.update(t, [9.9], True)
    assert reason and 'saturated' in reason
    m.restart_window()
    assert m.saturated_share() == 0.0
    # 80 % saturated never triggers at 90 %
    m2 = ReplanMonitor(ReplanSettings(error_threshold=(0.0,),
                                      saturation_fraction=0.9, window=0.5,
                                      min_interval=0.0))
    assert all(m2.update(k * 0.002, [0.0], k % 5 != 0) is None
               for k in range(1000))


def test_replan_settings_are_checked():
    for bad in (dict(error_threshold=()), dict(error_threshold=(-1.0,)),
                dict(window=-1.0), dict(max_attempts=-1),
                dict(saturation_fraction=math.nan)):
        with pytest.raises(ValueError):
            ReplanSettings(**bad).validate()


def test_rank_watch_grace():
    w = RankWatch(1e-6, 0.1, min_cycles=2)
    # a jump of sim time between two cycles is not time spent
    assert not w.degenerate(0.0, 0.0) and not w.degenerate(0.5, 0.0)
    assert w.degenerate(0.6, 0.0)
    w.reset()
    assert not w.degenerate(0.0, 0.0)           # hanging start: rank loss
    assert not w.degenerate(0.05, 1e-9)
    assert not w.degenerate(0.1, 1e-9)
    assert w.degenerate(0.102, 1e-9)            # longer than the grace
    assert not w.degenerate(0.104, 1e-3)        # recovered
    assert not w.degenerate(0.2, 0.0)           # a new grace period


def test_target_point():
    com = make_task_space('com_polar')
    x, y, z = target_point(com, [math.pi, 0.5], 0.0)
    assert (x, y, z) == pytest.approx((0.0, 0.0, 0.5))
    assert target_point(com, [math.pi / 2, 0.4], 0.0) == pytest.approx(
        (0.0, 0.4, 0.0), abs=1e-12)
    theta = make_task_space('theta_com')
    assert target_point(theta, [0.0], 0.3) == pytest.approx((0, 0, -0.3))
    assert target_point(make_task_space('collocated'), [0.0], 0.3) is None


# -- plans that end at the upright: joint-torque gains and the hold -----------

def _reverse_joints(msg, n):
    """The same plan with its joints listed in reverse order (every joint
    array and gain column reordered): the reader must undo it."""
    names = list(msg.joint_names)[::-1]
    msg.joint_names = names
    msg.joint_trajectory.joint_names = names
    for pt in msg.joint_trajectory.points:
        for f in ('positions', 'velocities', 'accelerations', 'effort'):
            setattr(pt, f, list(getattr(pt, f))[::-1])
    rev = list(range(n))[::-1] + [n + i for i in range(n)][::-1]
    l = len(msg.hold_gain) // (2 * n)
    K = np.array(msg.feedback_gains).reshape(-1, l, 2 * n)[:, :, rev]
    msg.feedback_gains = K.ravel().tolist()
    msg.hold_gain = np.array(msg.hold_gain).reshape(l, 2 * n)[:, rev] \
        .ravel().tolist()
    msg.hold_position = list(msg.hold_position)[::-1]


@pytest.mark.parametrize('pattern', ['PA', 'PAPAA'])
@pytest.mark.parametrize('reverse', [False, True])
def test_joint_torque_gains_and_hold_survive_the_message(pattern, reverse):
    from balance_plans import upright_plan_msg, upright_trajectory
    from tspfl_core import balance
    from tspfl_ros.messages import (FEEDBACK_JOINT_TORQUE,
                                            reference_from_msg)
    robot = Robot.from_pattern(pattern)
    n, l = robot.n, robot.actuated.size
    msg = upright_plan_msg(robot, 0.5, region=0.4)
    traj, q_star = upright_trajectory(robot, 0.5)
    K_hold, S = balance.upright_hold_gain(robot, q_star, 0.002, 0.001)
    gains = balance.joint_tvlqr(robot, traj, 0.002, 0.001, S)
    if reverse:
        _reverse_joints(msg, n)
    tracked = reference_from_msg(robot, msg)
    assert tracked.feedback_kind == FEEDBACK_JOINT_TORQUE
    assert tracked.trajectory.feedback_gains.shape == (250, l, 2 * n)
    assert np.array_equal(tracked.trajectory.feedback_gains, gains)
    assert tracked.trajectory.feedback_period == 0.002
    hold = tracked.hold
    assert np.array_equal(hold.position, q_star)
    assert np.array_equal(hold.gain, K_hold)
    assert hold.period == 0.002 and hold.region == 0.4
    # the gain of each period reaches the law as ref.K (l, 2n)
    assert tracked.trajectory.at(0.1).K.shape == (l, 2 * n)


def test_task_acceleration_plans_read_as_before():
    from msg_samples import make_plan
    from tspfl_ros.messages import (FEEDBACK_TASK_ACCELERATION,
                                            reference_from_msg)
    msg = make_plan(seed=3)
    tracked = reference_from_msg(Robot.from_pattern(msg.joint_pattern), msg)
    assert tracked.feedback_kind == FEEDBACK_TASK_ACCELERATION
    assert tracked.hold is None
    assert tracked.trajectory.feedback_gains.shape == (2, 2, 10)


def _set(field, value):
    return lambda m: setattr(m, field, value)


@pytest.mark.parametrize('change, field', [
    (_set('feedback_kind', 2), 'feedback_kind'),
    # joint-torque gains read as task-acceleration ones: 1 x 4 is not 2 x 4
    (lambda m: setattr(m, 'feedback_gains', list(m.feedback_gains)[:-4]),
     'feedback_gains'),
    (_set('feedback_gains', []), 'feedback_gains'),
    (_set('hold_gain', [1.0, 2.0, 3.0]), 'hold_gain'),
    (lambda m: setattr(m, 'hold_gain', [math.nan] + list(m.hold_gain)[1:]),
     'hold_gain'),
    (_set('hold_position', []), 'hold_position'),
    (_set('hold_position', [math.pi]), 'hold_position'),
    (_set('hold_position', [math.pi, math.inf]), 'hold_position'),
    (_set('hold_period', 0.0), 'hold_period'),
    (_set('hold_period', -0.002), 'hold_period'),
    (_set('hold_period', math.nan), 'hold_period'),
    (_set('hold_region', 0.0), 'hold_region'),
    (_set('hold_region', -1.0), 'hold_region'),
    (_set('hold_region', math.inf), 'hold_region'),
    # the rest of a hold without its gain
    (_set('hold_gain', []), 'hold_position'),
])
def test_malformed_balanced_plans_are_refused_by_name(change, field):
    from balance_plans import upright_plan_msg
    from tspfl_ros.messages import PlanError, reference_from_msg
    robot = Robot.from_pattern('PA')
    msg = upright_plan_msg(robot, 0.2)
    change(msg)
    with pytest.raises(PlanError, match=field):
        reference_from_msg(robot, msg)


def test_a_hold_without_gain_or_period_is_refused_by_name():
    from balance_plans import upright_plan_msg
    from tspfl_ros.messages import PlanError, reference_from_msg
    robot = Robot.from_pattern('PA')
    for keep in ('hold_period', 'hold_region'):
        msg = upright_plan_msg(robot, 0.2)
        msg.hold_gain, msg.hold_position = [], []
        for other in ('hold_period', 'hold_region'):
            if other != keep:
                setattr(msg, other, 0.0)
        with pytest.raises(PlanError, match=keep):
            reference_from_msg(robot, msg)


def test_fill_refuses_malformed_arguments_by_name():
    from tspfl_msgs.msg import SwingUpPlan
    from tspfl_ros.messages import (FEEDBACK_JOINT_TORQUE,
                                            FEEDBACK_TASK_ACCELERATION,
                                            fill_feedback, fill_hold)
    msg = SwingUpPlan(joint_pattern='PA')
    K = np.ones((1, 4))
    fill_hold(msg, [math.pi, 0.0], K, 0.002, 0.3)
    assert list(msg.hold_gain) == [1.0] * 4 and msg.hold_region == 0.3
    for args, name in (((np.zeros(3), K, 0.002, 0.3), 'hold_position'),
                       (([math.pi, 0.0], np.ones((2, 4)), 0.002, 0.3),
                        'hold_gain'),
                       (([math.pi, 0.0], K * math.nan, 0.002, 0.3),
                        'hold_gain'),
                       (([math.pi, 0.0], K, 0.0, 0.3), 'hold_period'),
                       (([math.pi, 0.0], K, 0.002, -1.0), 'hold_region')):
        with pytest.raises(ValueError, match=name):
            fill_hold(msg, *args)
    fill_feedback(msg, FEEDBACK_JOINT_TORQUE, np.ones((3, 1, 4)), 0.002)
    assert msg.feedback_kind == FEEDBACK_JOINT_TORQUE
    assert len(msg.feedback_gains) == 12
    fill_feedback(msg, FEEDBACK_TASK_ACCELERATION, np.ones((3, 2, 4)), 0.002)
    assert msg.feedback_kind == FEEDBACK_TASK_ACCELERATION
    for args, name in (((FEEDBACK_JOINT_TORQUE, np.ones((3, 2, 4)), 0.002),
                        'feedback_gains'),
                       ((FEEDBACK_JOINT_TORQUE, np.ones((3, 1, 5)), 0.002),
                        'feedback_gains'),
                       ((7, np.ones((3, 1, 4)), 0.002), 'feedback_kind'),
                       ((FEEDBACK_JOINT_TORQUE, np.ones((3, 1, 4)), 0.0),
                        'feedback_period')):
        with pytest.raises(ValueError, match=name):
            fill_feedback(msg, *args)
    with pytest.raises(ValueError, match='joint_pattern'):
        fill_hold(SwingUpPlan(), [0.0], K, 0.002, 0.3)


# -- which law runs when (balance.PlanLaws) ------------------------------------

def test_plan_laws_track_balance_and_latch_leaving_the_region():
    from balance_plans import upright_plan_msg
    from tspfl_core import balance
    from tspfl_ros.messages import reference_from_msg
    robot = Robot.from_pattern('PA')
    tracked = reference_from_msg(robot, upright_plan_msg(robot, 0.5,
                                                         region=0.2))
    laws = balance.PlanLaws(robot, tracked, TrackingGains())
    assert isinstance(laws.law, balance.TorqueFeedbackLaw)
    q = np.array([math.pi + 0.01, -0.01])
    dq = np.zeros(2)
    step = laws.step(0.1, q, dq)
    assert step.phase == balance.TRACKING
    K = tracked.trajectory.feedback_gains[50]
    want = -K @ np.concatenate([q - [math.pi, 0.0], dq])
    assert np.allclose(step.out.tau_unclipped[1], want[0])
    assert step.out.tau[0] == 0.0
    step = laws.step(0.5, q, dq)                 # the plan's last instant
    assert step.phase == balance.TRACKING
    step = laws.step(0.502, q, dq)
    assert step.phase == balance.BALANCING
    assert np.allclose(step.out.tau_unclipped[1],
                       -(tracked.hold.gain @ np.concatenate(
                           [q - [math.pi, 0.0], dq]))[0])
    assert step.deviation == pytest.approx(0.01)
    # out of the region: latched, the hold's output still given (no
    # reference: the controller decides whether to apply it)
    far = np.array([math.pi + 0.3, 0.0])
    step = laws.step(1.0, far, dq)
    assert step.phase == balance.LEFT_REGION and step.out is not None
    assert laws.left_at == 1.0 and laws.left_deviation == pytest.approx(0.3)
    for t, state in ((1.002, far), (1.004, q)):
        step = laws.step(t, state, dq)
        assert step.phase == balance.LEFT_REGION and step.ref is None
        assert step.out is not None


def test_plan_laws_leave_only_after_the_dwell_outside():
    from balance_plans import upright_plan_msg
    from tspfl_core import balance
    from tspfl_ros.messages import reference_from_msg
    robot = Robot.from_pattern('PA')
    tracked = reference_from_msg(robot, upright_plan_msg(robot, 0.5,
                                                         region=0.2))
    laws = balance.PlanLaws(robot, tracked, dwell=0.01)
    near, far = np.array([math.pi, 0.0]), np.array([math.pi + 0.3, 0.0])
    dq = np.zeros(2)
    # outside for less than the dwell, then back: still balancing
    for t, q in ((0.6, far), (0.606, far), (0.608, near), (0.61, far)):
        assert laws.step(t, q, dq).phase == balance.BALANCING
    # outside for the dwell without a break: left, at its end
    for t in (0.612, 0.614, 0.616, 0.618):
        assert laws.step(t, far, dq).phase == balance.BALANCING
    assert laws.step(0.62, far, dq).phase == balance.LEFT_REGION
    assert laws.left_at == pytest.approx(0.62)
    with pytest.raises(ValueError, match='hold_dwell'):
        balance.PlanLaws(robot, tracked, dwell=-0.1)


def test_plan_laws_for_task_acceleration_plans_are_the_tracking_law():
    """Unchanged: TrackingLaw along the plan and after it (HOLDING), the
    same outputs as calling it directly."""
    from msg_samples import make_plan
    from tspfl_core import balance
    from tspfl_ros.messages import reference_from_msg
    from tspfl_core.tracking import TrackingLaw
    msg = make_plan(seed=3)
    robot = Robot.from_pattern(msg.joint_pattern)
    tracked = reference_from_msg(robot, msg)
    gains = TrackingGains()
    laws = balance.PlanLaws(robot, tracked, gains)
    assert isinstance(laws.law, TrackingLaw)
    law = TrackingLaw(robot, make_task_space(tracked.task), gains)
    rng = np.random.default_rng(1)
    for t, phase in ((0.3, balance.TRACKING), (1.0, balance.TRACKING),
                     (1.5, balance.HOLDING)):
        q, dq = rng.normal(size=robot.n), rng.normal(size=robot.n)
        step = laws.step(t, q, dq)
        assert step.phase == phase
        want = law(q, dq, tracked.trajectory.at(t))
        assert np.array_equal(step.out.tau, want.tau)


def test_plan_laws_without_a_hold_keep_the_last_gain():
    from balance_plans import upright_plan_msg
    from tspfl_core import balance
    from tspfl_ros.messages import reference_from_msg
    robot = Robot.from_pattern('PA')
    msg = upright_plan_msg(robot, 0.2)
    msg.hold_gain, msg.hold_position = [], []
    msg.hold_period = msg.hold_region = 0.0
    tracked = reference_from_msg(robot, msg)
    assert tracked.hold is None
    laws = balance.PlanLaws(robot, tracked)
    q, dq = np.array([math.pi + 0.01, 0.0]), np.zeros(2)
    step = laws.step(1.0, q, dq)
    assert step.phase == balance.HOLDING
    K = tracked.trajectory.feedback_gains[-1]
    assert np.allclose(step.out.tau_unclipped[1],
                       -(K @ np.concatenate([q - [math.pi, 0.0], dq]))[0])


def test_replan_monitor_request_respects_attempts_and_interval():
    mon = ReplanMonitor(ReplanSettings(max_attempts=2, min_interval=1.0))
    assert mon.request(0.0, 'left') == 'left' and mon.attempts == 1
    assert mon.request(0.5, 'left') is None
    assert mon.request(1.5, 'left') == 'left' and mon.attempts == 2
    assert mon.request(5.0, 'left') is None
    off = ReplanMonitor(ReplanSettings(enabled=False))
    assert off.request(0.0, 'left') is None and off.attempts == 0
