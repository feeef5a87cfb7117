"""The one-command bringup: simulator, planner and controller as separate
processes over real DDS, a plan requested over /plan_swing_up, executed in
closed loop (stopping it: test_bringup_stop.py)."""

import json
import time

import numpy as np
import pytest

from conftest import VENV

pytestmark = pytest.mark.ros

BRINGUP = VENV / 'lib' / 'tspfl_bringup' / 'tspfl_bringup'


@pytest.fixture
def probe():
    from ros_probe import Probe
    p = Probe()
    yield p
    p.close()


@pytest.mark.parametrize('robot, pattern, extra', [
    ('paaaa', 'PAAAA', []), ('pa', 'PA', []),
    # two passive joints: its plan (seed 1) reaches level 1 in closed loop
    # only with the plan's own feedback (test_feedback.py); re-planning off
    # so that the run ends with the plan
    ('papaa', 'PAPAA', ['--param', 'controller:replan.enabled:=false'])],
    ids=['paaaa', 'pa', 'papaa'])
def test_swing_up_end_to_end_reaches_goal_level_1(launch, probe, tmp_path,
                                                   robot, pattern, extra):
    """The bringup with config/<robot>.yaml as it is (its seed, its search
    settings): PAAAA, the paper's robot (2 N m, task (theta_com, r_com);
    about 20-60 s of planning on 2 cores, then ~7 s of motion in lockstep),
    the Acrobot PA (theta_com task, ~10 s) and PAPAA (~15-30 s of planning,
    ~8 s of motion). The motion is judged from what the simulator
    published, recorded here independently of the bringup.
    """
    from sensor_msgs.msg import JointState
    from tspfl_core.goals import GoalSpec, goal_levels, wrap
    from tspfl_core.metrics import com_polar
    from tspfl_core.model import Robot
    js = probe.record('/joint_states', JointState, depth=5000)
    summary_path = tmp_path / 'summary.json'
    run = launch.command([BRINGUP, '--robot', robot, '--no-bag',
                          '--summary-json', summary_path,
                          '--log-dir', tmp_path / 'nodes', '--timeout', '600',
                          *extra],
                         name='bringup')
    deadline = time.monotonic() + 700
    while run.is_running() and time.monotonic() < deadline:
        probe.spin(0.1)
    assert not run.is_running(), run.describe()
    while True:                         # take what is still queued
        n = js.received
        probe.spin(1.0)
        if js.received == n:
            break
    out = run.output()
    assert run.popen.returncode == 0, run.describe() + _node_logs(tmp_path)
    s = json.loads(summary_path.read_text())
    # what the bringup reports
    assert s['planned'] and s['level_reached'] >= 1 and s['time_reached'] is not None
    # the controller tracked with the plan's own feedback gains (the
    # planner designed them; they came in the plan message)
    assert s['plan_feedback_share'] >= 0.99, out
    assert s['torque_within_limits'] and s['passive_torque_zero']
    if robot == 'pa':
        # the Acrobot's config re-plans: after its plan the chain falls, the
        # controller asks /plan_swing_up from the actual state (without
        # blocking its loop) and switches to the plan that comes back
        assert s['replan_attempts'] >= 1 and s['replans'] >= 1, out

    # what the simulator actually published, judged here
    robot = Robot.from_pattern(pattern)
    names = list(js[0].name)
    order = [names.index(n) for n in robot.joint_names]
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in js])
    q = np.array([list(m.position) for m in js])[:, order]
    dq = np.array([list(m.velocity) for m in js])[:, order]
    effort = np.array([list(m.effort) for m in js])[:, order]
    assert len(js) > 0.8 * s['samples'], (len(js), s['samples'])
    assert np.all(np.abs(effort) <= robot.torque_limits)       # every torque
    assert np.all(effort[:, robot.passive] == 0.0)              # exactly zero
    assert np.abs(effort[:, robot.actuated]).max() > 0.5        # it did act
    theta, r = com_polar(robot, q, dq)
    winding = np.maximum.accumulate(np.abs(q), axis=0)
    levels = goal_levels(GoalSpec(), theta, r, robot.straight_com_radius(), q, dq,
                         winding)
    assert levels.max() >= 1, (np.abs(wrap(theta - np.pi)).min(), r.max())
    first = t[np.argmax(levels >= 1)]
    assert first == pytest.approx(s['time_reached'], abs=0.05)


def _node_logs(tmp_path):
    out = []
    for f in sorted((tmp_path / 'nodes').glob('*.log')):
        out.append(f'--- {f.name}:\n' + '\n'.join(f.read_text().splitlines()[-30:]))
    return '\n'.join(out)
