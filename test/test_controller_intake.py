"""Input the controller reads before any of it reaches the core, without
DDS: serialized plans (plan_intake.read_plan against rclpy's own
deserialization, refusals by field, bounds), the worker thread, and
serialized joint states that are no JointState."""

import math
import threading

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from msg_samples import make_plan
from test_controller_faults import synthetic_plan
from tspfl_controller.controller_core import ControllerCore
from tspfl_controller.plan_intake import PlanIntake, read_plan
from tspfl_core.model import Robot
from tspfl_ros.joint_state_cdr import joint_state_problem
from tspfl_ros.messages import (MAX_PLAN_POINTS, PlanError, Ragged,
                                arrays_from_msg, reference_from_msg,
                                tracked_from_arrays)


def assert_same_arrays(a, b):
    for name, want in vars(b).items():
        got = getattr(a, name)
        if isinstance(want, dict):
            for f in want:
                if isinstance(want[f], Ragged):
                    assert (got[f].point, got[f].width) == (
                        want[f].point, want[f].width), (name, f)
                else:
                    assert np.array_equal(got[f], want[f]), (name, f)
        elif isinstance(want, np.ndarray):
            assert np.array_equal(got, want), name
        else:
            assert got == want or list(got) == list(want), (name, got, want)


@pytest.mark.parametrize('balanced', [False, True])
def test_read_plan_reads_what_the_message_holds(balanced):
    m = make_plan(1, balanced=balanced)
    assert_same_arrays(read_plan(serialize_message(m)), arrays_from_msg(m))


@pytest.mark.parametrize('points', [4, 5, 7, 2049])
def test_read_plan_fast_and_ragged_points(points):
    rng = np.random.default_rng(points)
    m = synthetic_plan(points, 3)
    for p in m.joint_trajectory.points:
        p.positions = rng.normal(size=5).tolist()
    for p in m.task_space_trajectory.points:
        p.y = rng.normal(size=2).tolist()
    assert_same_arrays(read_plan(serialize_message(m)), arrays_from_msg(m))
    m.joint_trajectory.points[-1].velocities = [1.0] * 4     # ragged
    m.task_space_trajectory.points[points // 2].y_dot = [1.0] * 3
    a = read_plan(serialize_message(m))
    assert_same_arrays(a, arrays_from_msg(m))
    assert isinstance(a.joint['velocities'], Ragged)
    robot = Robot.from_pattern('PAAAA')
    with pytest.raises(PlanError, match=rf'joint_trajectory.velocities: '
                                        rf'point {points - 1} has 4 values'):
        tracked_from_arrays(robot, a)


def test_truncated_and_oversized_plans_are_refused_by_field():
    raw = serialize_message(synthetic_plan(50, 3))
    for cut in (3, 20, len(raw) // 3, len(raw) // 2):
        with pytest.raises(PlanError, match='truncated|count of|not CDR'):
            read_plan(raw[:cut])
    # the joint points' count set past the bound: refused before reading
    b = bytearray(serialize_message(synthetic_plan(3, 3)))
    at = b.index(b'joint5\x00', b.index(b'joint5\x00') + 1) + 7
    at += -(at - 4) % 4
    assert b[at:at + 4] == (3).to_bytes(4, 'little')
    b[at:at + 4] = (MAX_PLAN_POINTS + 1).to_bytes(4, 'little')
    with pytest.raises(PlanError, match=r'joint_trajectory.points: 100001 '
                                        r'elements, more than the 100000'):
        read_plan(bytes(b))
    b[at:at + 4] = (90_000).to_bytes(4, 'little')       # more than is there
    with pytest.raises(PlanError, match='joint_trajectory.points: a count of '
                                        '90000'):
        read_plan(bytes(b))


@pytest.mark.parametrize('task, dim', [('collocated', 4),
                                       ('noncollocated', 1)])
def test_joint_task_spaces_with_no_coordinates_are_refused(task, dim):
    robot = Robot.from_pattern('PAAAA')
    m = synthetic_plan(5, 3)
    ts = m.task_space_trajectory
    ts.task_space, ts.coordinate_names, ts.coordinate_units = task, [], []
    for p in ts.points:
        p.y = p.y_dot = p.y_ddot = []
    for arrays in (arrays_from_msg(m), read_plan(serialize_message(m))):
        with pytest.raises(PlanError, match=rf'coordinate_names: {task} has '
                                            rf'{dim} coordinates, the plan '
                                            rf'names 0'):
            tracked_from_arrays(robot, arrays)


def test_noncollocated_on_a_robot_without_passive_joints_is_refused():
    robot = Robot.from_pattern('AAAAA')
    m = synthetic_plan(5, 3)
    m.joint_pattern = 'AAAAA'
    m.task_space_trajectory.task_space = 'noncollocated'
    with pytest.raises(PlanError, match='noncollocated has no coordinates'):
        reference_from_msg(robot, m)


def test_a_feedback_period_that_would_need_too_many_gains_is_refused():
    robot = Robot.from_pattern('PAAAA')
    m = synthetic_plan(50, 3, feedback_period=5e-324,
                       feedback_gains=[0.5] * 20)
    with pytest.raises(PlanError, match='feedback_period: 4.94066e-324 s '
                                        'would need more than 100000'):
        reference_from_msg(robot, m)


def test_the_intake_prepares_in_its_thread_and_refuses_by_field():
    robot = Robot.from_pattern('PAAAA')
    core = ControllerCore(robot)
    ready = threading.Event()
    intake = PlanIntake(robot, core.prepare, on_ready=ready.set)
    try:
        good = make_plan(4)
        bad = make_plan(5)
        bad.joint_pattern = 'PA'
        for m in (good, bad):
            intake.submit(serialize_message(m))
        got = []
        while len(got) < 2:
            assert ready.wait(60), 'the intake never answered'
            ready.clear()
            got += intake.take()
        (k1, active, why1), (k2, none, why2) = got
        assert why1 is None and k1 == active.tracked.key == (
            arrays_from_msg(good).key)
        want = reference_from_msg(robot, good).trajectory
        assert np.array_equal(active.traj.q, want.q)
        assert none is None and why2.startswith('joint_pattern: the plan is '
                                                "for 'PA'")
        intake.submit(b'\x00\x01\x00\x00\x07')
        assert ready.wait(60)
        (k3, _, why3), = intake.take()
        assert k3 is None and 'truncated' in why3
    finally:
        intake.close()


def test_joint_state_problem():
    from sensor_msgs.msg import JointState
    m = JointState(name=['joint1', 'joint2'], position=[1.0, 2.0],
                   velocity=[0.5, math.pi], effort=[])
    m.header.frame_id = 'base'
    raw = serialize_message(m)
    assert joint_state_problem(raw) is None
    assert joint_state_problem(serialize_message(JointState())) is None
    # every cut before the last field's end is refused, by what it cuts
    for cut in range(len(raw) - 8):
        why = joint_state_problem(raw[:cut])
        assert why is not None, cut
    assert 'not plain CDR' in joint_state_problem(b'\x01\x00\x00\x00' + raw[4:])
    huge = bytearray(raw)
    huge[12:16] = b'\xff\xff\xff\xff'
    assert joint_state_problem(bytes(huge)).startswith(
        'header.frame_id: count 4294967295 does not fit')
    assert 'more than' in joint_state_problem(raw + bytes(1 << 20))
    # what it passes, rclpy reads
    assert deserialize_message(raw, JointState).name == ['joint1', 'joint2']
