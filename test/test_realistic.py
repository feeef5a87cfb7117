"""An imperfect robot end to end: ``tspfl_bringup --robot pa --realistic``
(config/realistic.yaml on top of config/pa.yaml: a 12-bit encoder
differentiated at 500 Hz, 4 ms sensing and 2 ms actuation delay, torque
noise, friction; the controller's EKF with the same encoder and delays)
as real processes over DDS, in lockstep, recorded. The Acrobot's balanced
plan (goal level 4) is tracked and the chain balanced on the estimate;
2 s after the plan's end /sim/push gives joint2 1 N m for 0.1 s. Judged
on the true state (/sim/true_joint_states): upright before the push, the
push applied, upright again after it, and upright at the end; the bag
holds the true state beside the measured one, the measured positions on
the encoder's grid. And, without ROS, the summary's parts that say so:
measured and true states matched by stamp, each push's recovery, the
text."""

import json
import math

import numpy as np
import pytest

from conftest import VENV
from test_recorder import read_with_rosbags

BRINGUP = VENV / 'lib' / 'tspfl_bringup' / 'tspfl_bringup'
TRUE = '/sim/true_joint_states'
COUNTS = 4096                 # config/realistic.yaml: sensor.encoder_counts


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _node_logs(path):
    return '\n'.join(f'--- {f.name}:\n' + '\n'.join(f.read_text().splitlines()[-30:])
                     for f in sorted(path.glob('*.log')))


@pytest.mark.ros
@pytest.mark.slow
def test_the_acrobot_on_an_imperfect_robot_balances_and_recovers_from_a_push(
        launch, tmp_path):
    from tspfl_core.metrics import UPRIGHT_TOLERANCE, upright_deviation
    from tspfl_core.model import Robot
    bag = tmp_path / 'bag'
    summary_path = tmp_path / 'summary.json'
    run = launch.command([BRINGUP, '--robot', 'pa', '--realistic',
                          '--goal-level', '4', '--mode', 'lockstep',
                          '--bag', bag, '--summary-json', summary_path,
                          '--log-dir', tmp_path / 'nodes',
                          '--max-planning-time', '300', '--timeout', '600'],
                         name='bringup')
    code = run.wait(timeout=700.0)
    out = run.output()
    logs = out + _node_logs(tmp_path / 'nodes')
    assert code == 0, logs
    s = json.loads(summary_path.read_text())
    assert s['planned'] and s['plan_goal_level'] == 4, logs
    # judged on the true state; the controller ran its EKF on the measurement
    assert s['judged_on'] == TRUE, logs
    assert 'judged on:      the true state (/sim/true_joint_states)' in out
    assert 'encoder 4096 counts/turn' in s['perturbations']
    assert 'delay 0.004 s' in s['perturbations'], s['perturbations']
    assert s['estimator'] == 'ekf'
    assert s['measured_samples'] > 0.9 * s['samples'], logs
    assert all(0.0 < e < 0.05 for e in s['measured_position_rms'])
    # the swing-up: level 4 reached, upright before the push
    assert s['level_reached'] == 4
    assert s['upright_before_push'] is not None, out
    # one push, 1 N m for 0.1 s on joint2, 2 s after the plan's end, applied
    assert len(s['pushes']) == 1
    push = s['pushes'][0]
    assert push['scheduled'] and push['joint'] == 'joint2', push
    assert push['torque'] == 1.0 and push['duration'] == 0.1
    assert push['time'] == pytest.approx(s['plan_duration'] + 2.0, abs=0.005)
    assert s['upright_before_push'] < push['time']
    assert s['pushes_applied'] == 1, out
    # it knocked the chain out of the upright tolerance, which came back
    assert push['left_upright'] and push['max_deviation'] > UPRIGHT_TOLERANCE
    assert push['recovered'], out
    assert 0.0 < push['recovery_time'] < 5.0
    assert 'recovered after' in out
    # the run went on at least 5 s past the push, and ended upright
    assert s['duration'] >= push['time'] + push['duration'] + 5.0 - 0.01
    b = s['balance']
    assert b['arrived'] and b['final_deviation'] < UPRIGHT_TOLERANCE, b
    assert s['torque_within_limits'] and s['passive_torque_zero']

    # the bag: the true state beside the measured one, judged here
    decoded, types = read_with_rosbags(bag)
    assert types[TRUE] == 'sensor_msgs/msg/JointState'
    measured = {_ns(m.header.stamp): m for _, m in decoded['/joint_states']}
    true = {_ns(m.header.stamp): m for _, m in decoded[TRUE]}
    assert len(true) > 0.9 * len(measured) > 1000
    stamps = sorted(set(measured) & set(true))
    robot = Robot.from_pattern('PA')
    qm = np.array([measured[t].position for t in stamps])
    qt = np.array([true[t].position for t in stamps])
    # measured positions on the encoder's grid (no position noise), true
    # ones anywhere; both the same chain
    grid = qm * COUNTS / (2 * math.pi)
    assert np.abs(grid - np.round(grid)).max() < 1e-6
    assert np.abs(qm - qt).max() > 0.0
    assert list(true[stamps[-1]].name) == list(robot.joint_names)
    # the true state at the end of the run, upright
    assert upright_deviation(qt[-1])[0] < UPRIGHT_TOLERANCE
    # the push in the true effort (motor + push torque), not in the measured
    pushed = [t for t in stamps if abs(true[t].effort[1] - measured[t].effort[1]) > 0.5]
    assert pushed, 'no push torque in /sim/true_joint_states'
    status = [m for _, m in decoded['/sim/status']]
    assert status and status[-1].pushes_applied == 1
    assert status[-1].perturbations


# -- the summary's parts, without ROS -------------------------------------------------

def _upright(dev):
    """PA joint angles whose upright deviation is ``dev`` (rad)."""
    return np.array([math.pi + dev, 0.0])


def test_push_recovery_before_and_after_each_push():
    from tspfl_bringup.summary import PushRecovery
    r = PushRecovery(0.02)
    t = np.arange(0.0, 20.0, 0.002)
    r.add_push(12.0)              # added before the samples reach them
    r.add_push(6.0)

    def dev(x):
        if x < 3.0:
            return 1.0                          # swinging up
        if 6.0 <= x < 6.5:
            return 0.1                          # the first push: back at 6.5
        if x >= 12.0:
            return 0.3                          # the second: never back
        return 0.001
    for x in t:
        r.add(x, _upright(dev(x)))
    assert r.upright_since(0) == pytest.approx(3.0)
    first, second = r.result(0), r.result(1)
    assert first['left_upright'] and first['recovered']
    assert first['recovery_time'] == pytest.approx(0.5, abs=1e-9)
    assert first['max_deviation'] == pytest.approx(0.1)
    assert second['left_upright'] and not second['recovered']
    assert second['recovery_time'] is None
    assert second['max_deviation'] == pytest.approx(0.3)


def test_push_recovery_of_a_push_that_did_not_move_it_out():
    from tspfl_bringup.summary import PushRecovery
    r = PushRecovery(0.02)
    r.add_push(1.0)
    for x in np.arange(0.0, 3.0, 0.01):
        r.add(x, _upright(0.005))
    res = r.result(0)
    assert not res['left_upright'] and res['recovered']
    assert res['recovery_time'] == 0.0
    # a push past the last sample has no result
    r.add_push(5.0)
    assert r.result(1) == {}


def test_state_pairs_match_by_stamp_in_either_order_once():
    from tspfl_bringup.summary import MeasurementError, StatePairs
    p = StatePairs(window=4)
    q = np.zeros(2)
    assert p.add_measured(0, q + 0.1, q, q) is None
    got = p.add_true(0, q, q + 1.0)
    assert got[0] == 0 and got[1][0] == 0.1 and got[5][0] == 1.0
    assert p.add_measured(0, q, q, q) is None          # a resend: paired once
    assert p.add_true(0, q, q) is None
    assert p.add_true(2, q, q) is None                 # true first this time
    assert p.add_measured(2, q, q, q)[0] == 2
    for k in range(3, 20):                             # unmatched, bounded
        p.add_measured(k, q, q, q)
    assert len(p.measured) == 4
    e = MeasurementError()
    e.add([0.1, 2 * math.pi - 0.1], [1.0, -1.0], [0.0, -0.1], [0.0, 0.0])
    assert e.samples == 1
    # positions wrapped: 2 pi - 0.1 against -0.1 is no error
    assert e.position.value() == pytest.approx([0.1, 0.0], abs=1e-12)
    assert e.velocity.value() == pytest.approx([1.0, 1.0])


def test_the_summary_says_what_it_was_judged_on_and_each_push():
    from tspfl_bringup.summary import (TRUE, PushResult, RunSummary,
                                       format_summary)
    s = RunSummary(pattern='PA', planned=True, samples=10, duration=15.0,
                   judged_on=TRUE, perturbations='sensor: encoder 4096',
                   estimator='ekf', measured_samples=10,
                   measured_position_rms=[0.01, 0.014],
                   measured_velocity_rms=[0.2, 0.3], pushes_applied=2,
                   upright_before_push=4.8, pushes=[
                       PushResult('joint2', 1.0, 0.1, 2.0, True, 'ok', 10.0,
                                  0.12, True, True, 1.114),
                       PushResult('joint1', 3.0, 0.1, 4.0, True, 'ok', 12.0,
                                  1.5, True, False, None),
                       PushResult('joint9', 1.0, 0.1, 2.0, False,
                                  'refused: joint')])
    text = format_summary(s)
    assert ('judged on:      the true state (/sim/true_joint_states); the '
            'controller saw /joint_states as measured') in text
    assert 'positions 0.01 0.014 rad, velocities 0.2 0.3 rad/s' in text
    assert 'estimator:      ekf' in text
    assert '3 asked for, 2 scheduled, 2 applied' in text
    assert 'from t = 4.800 s to the first push' in text
    assert 'at t = 10.000 s (2 s after the plan\'s end): max deviation 0.12 rad, ' \
           'recovered after 1.114 s' in text
    assert 'max deviation 1.5 rad, did not recover' in text
    assert 'NOT SCHEDULED (refused: joint)' in text
    d = s.to_dict()
    assert d['pushes'][0]['recovery_time'] == 1.114
    assert d['judged_on'] == TRUE
    # a perfect robot: none of it
    plain = format_summary(RunSummary(pattern='PA', planned=True))
    assert 'judged on' not in plain and 'pushes' not in plain
