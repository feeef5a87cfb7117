"""The controller's plain logic: plan messages back to a reference, when to
re-plan, rank-loss grace, the task target, and the one-map feed-forward of
the tracking law against the two-map form it replaces."""

import math

import numpy as np
import pytest

from tspfl_controller.pfl import pfl_map
from tspfl_controller.supervision import (RankWatch, ReplanMonitor,
                                          ReplanSettings, target_point)
from tspfl_controller.task_space import make_task_space
from tspfl_controller.tracking import (Reference, ReferenceTrajectory,
                                       TrackingGains, tracking_control)
from tspfl_sim.model import Robot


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
    from tspfl_planner.conversions import plan_to_msg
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
    from tspfl_controller.plan_msgs import plan_key, reference_from_msg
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
    from tspfl_controller.plan_msgs import reference_from_msg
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
    from tspfl_controller.plan_msgs import PlanError, reference_from_msg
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
