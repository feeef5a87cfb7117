"""The bringup's run summary, from a tape of simulator samples (no ROS)."""

import math

import numpy as np

from tspfl_bringup.summary import (RunSummary, format_summary,
                                   rms_tracking_error, summarize_motion)
from tspfl_core.goals import GoalSpec
from tspfl_core.model import Robot


def tape(robot, k=101):
    """Hanging at t=0, swinging the base to upright and straight at t=1 s;
    the last actuated joint winds a full turn and back on the way."""
    t = np.linspace(0.0, 1.0, k)
    q = np.zeros((k, robot.n))
    q[:, 0] = math.pi * t
    q[:, -1] = 2.5 * math.pi * np.sin(math.pi * t)
    dq = np.zeros_like(q)
    eff = np.zeros_like(q)
    eff[:, robot.actuated] = np.linspace(-1.0, 2.0, k)[:, None]
    return t, q, dq, eff


def test_level_time_winding_and_torques():
    robot = Robot.from_pattern('PAAAA')
    t, q, dq, eff = tape(robot)
    s = summarize_motion(robot, GoalSpec(), t + 3.0, q, dq, eff, t_start=3.0,
                         summary=RunSummary(pattern='PAAAA', planned=True))
    assert s.samples == 101 and s.duration == 1.0
    # upright at the end: level 1 at least (the winding forbids level 2 only
    # if it stays above pi: here the last joint returns to 0 straight)
    assert s.level_reached >= 1 and s.time_reached is not None
    assert s.theta_error_at_reached < 0.1 and s.r_com_ratio_at_reached >= 0.8
    assert s.max_winding[-1] == max(np.abs(q[:, -1]))
    assert s.max_winding[0] == math.pi
    assert s.level_reached == 1         # the last joint whirled past pi
    assert s.max_torque == [0.0, 2.0, 2.0, 2.0, 2.0]
    assert s.torque_within_limits and s.passive_torque_zero
    assert s.final_level == 1 and s.final_theta_error < 1e-9
    text = format_summary(s)
    assert 'goal level:     1 (com upright)' in text
    assert 're-plans:' in text and 'max |torque|' in text


def test_torque_faults_are_flagged_and_samples_before_the_start_ignored():
    robot = Robot.from_pattern('PAAAA')
    t, q, dq, eff = tape(robot)
    eff[50, 0] = 1e-12                  # "nearly zero" on the passive joint
    eff[60, 2] = 2.5                    # beyond the 2 N m limit
    s = summarize_motion(robot, GoalSpec(), t, q, dq, eff, t_start=0.0,
                         summary=RunSummary(pattern='PAAAA', planned=True))
    assert not s.passive_torque_zero and not s.torque_within_limits
    s2 = summarize_motion(robot, GoalSpec(), t, q, dq, eff, t_start=0.9,
                          summary=RunSummary(pattern='PAAAA', planned=True))
    assert s2.samples == 11 and s2.passive_torque_zero


def test_never_upright():
    robot = Robot.from_pattern('PAAAA')
    t, q, dq, eff = tape(robot)
    q[:, 0] *= 0.5
    s = summarize_motion(robot, GoalSpec(), t, q, dq, eff, t_start=0.0,
                         summary=RunSummary(pattern='PAAAA', planned=True))
    assert s.level_reached == 0 and s.time_reached is None
    assert 'level 1 never reached' in format_summary(s)
    assert 'planned:        NO' in format_summary(
        RunSummary(pattern='PAAAA', planned=False, plan_message='timed out'))


def test_rms_error_uses_the_simulators_states():
    robot = Robot.from_pattern('PAAAA')
    t, q, dq, eff = tape(robot, k=11)
    from tspfl_core.task_space import make_task_space
    task = make_task_space('com_polar')
    y = np.array([task.evaluate(robot, q[i], dq[i]).y for i in range(11)])
    ref = y + np.array([0.1, -0.02])
    ref[:, 0] = np.pi - np.mod(np.pi - ref[:, 0], 2 * np.pi)   # wrapped
    rms = rms_tracking_error(robot, 'com_polar', t, q, dq, t[::2], ref[::2])
    assert np.allclose(rms, [0.1, 0.02])
