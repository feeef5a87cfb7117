"""The controller's messages without DDS: joint states read into the
model's order whatever order they name the joints in, and /controller_state
filled from the core's reports (every field on every fill)."""

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from msg_samples import make_plan
from tspfl_controller.controller_core import (IDLE, TRACKING, ControllerCore,
                                              CoreSettings)
from tspfl_controller.controller_messages import (ControllerStateWriter,
                                                  JointStateOrder)
from tspfl_controller.supervision import ReplanSettings
from tspfl_core.model import Robot
from tspfl_core.tracking import TrackingGains
from tspfl_ros.messages import reference_from_msg
from tspfl_ros.stamps import ns_of

NAMES = ['joint1', 'joint2', 'joint3']


def test_joint_states_are_read_into_the_model_order():
    order = JointStateOrder(NAMES)
    msg = JointState(name=['joint3', 'extra', 'joint1', 'joint2'],
                     position=[3.0, 9.0, 1.0, 2.0],
                     velocity=[30.0, 90.0, 10.0, 20.0])
    q, dq = order.read(msg)
    assert q.tolist() == [1.0, 2.0, 3.0] and dq.tolist() == [10.0, 20.0, 30.0]
    # another order of names is worked out again
    msg = JointState(name=NAMES, position=[4.0, 5.0, 6.0],
                     velocity=[0.0, 0.0, 0.0])
    assert order.read(msg)[0].tolist() == [4.0, 5.0, 6.0]


@pytest.mark.parametrize('msg, words', [
    (JointState(name=['joint1', 'joint2'], position=[0.0, 0.0],
                velocity=[0.0, 0.0]), "lacks joint(s) ['joint3']"),
    (JointState(name=NAMES, position=[0.0, 0.0], velocity=[0.0] * 3),
     '3 names, 2 positions and 3 velocities'),
    (JointState(name=NAMES, position=[0.0] * 3, velocity=[]),
     '3 names, 3 positions and 0 velocities'),
])
def test_a_joint_state_that_cannot_be_read_says_why(msg, words):
    with pytest.raises(ValueError) as err:
        JointStateOrder(NAMES).read(msg)
    assert words in str(err.value)


def test_the_state_report_fills_every_field_and_clears_the_tracking_ones():
    robot = Robot.from_pattern('PAAAA')
    core = ControllerCore(robot, CoreSettings(), TrackingGains(),
                          ReplanSettings(enabled=False),
                          planner_ready=lambda: True)
    writer = ControllerStateWriter(robot.joint_names)
    plan = reference_from_msg(robot, make_plan(1))
    q, dq = plan.trajectory.q[0].copy(), plan.trajectory.dq[0].copy()
    idle = core.joint_state(0, q, dq, now=0.0).states[-1]
    s = writer.fill(idle, 0.01)
    assert s.mode == IDLE and len(s.y) == 0 and s.rank_margin == 0.0
    assert list(s.effort_requested) == [0.0] * 5
    assert list(s.saturated) == [False] * 5
    assert s.task_coordinate_names == [] and ns_of(s.plan_time) == 0
    o = core.plan_received(core.prepare(plan), 'test')
    tracking = o.states[-1]
    s = writer.fill(tracking, 0.02)
    assert s.mode == TRACKING and s.rank_threshold == 0.02
    assert s.task_coordinate_names == list(plan.coordinate_names)
    assert len(s.y) == len(s.y_desired) == len(plan.coordinate_names)
    np.testing.assert_allclose(s.y_error, np.asarray(s.y_desired)
                               - np.asarray(s.y), atol=1e-12)
    assert list(s.position) == q.tolist() and s.rank_margin > 0
    # back to a report without tracking figures: those fields are cleared
    s = writer.fill(idle, 0.01)
    assert len(s.y) == len(s.v) == 0 and s.task_coordinate_names == []
