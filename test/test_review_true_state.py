"""tspfl_review on a bag with the simulator's true state beside the
measured one (/sim/true_joint_states next to /joint_states, as the
simulator sends them when its robot is imperfect): the summary's measured
vs true line and numbers, computed here from the states written, and the
figures drawn with both. The bag is written in process (the bag writer,
rclpy's serializer; no DDS)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tspfl_core.model import Robot, to_urdf
from tspfl_core.perturbation import Perturbations, Push, SensorSettings
from tspfl_core.simulator import Simulator

JS = 'sensor_msgs/msg/JointState'
PERIODS = 400


def _joint_state(stamp_ns, names, q, dq, effort):
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    m.name = list(names)
    m.position, m.velocity, m.effort = (list(map(float, x)) for x in (q, dq, effort))
    return m


def write_run(path, robot, *, with_true: bool):
    """A PA run with a noisy, delayed sensor and a push: the bag, and the
    (measured, true) states per stamp."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from test_recorder import qos_reliable
    from tspfl_recording.bag_writer import BagWriter
    sim = Simulator(robot, 0.001, [0.5, 0.0], [0.0, 0.0], period_steps=2,
                    perturbations=Perturbations(seed=1, sensor=SensorSettings(
                        position_noise=0.01, velocity_noise=0.1, delay=0.004)))
    sim.push(Push(0, 0.3, 0.2, 0.05))
    w = BagWriter(path, flush_period=1.0)
    desc = w.add_topic('/robot_description', 'std_msgs/msg/String',
                       qos_reliable('transient_local'))
    w.write(desc, serialize_message(String(data=to_urdf(robot.spec))), 1)
    js = w.add_topic('/joint_states', JS, qos_reliable())
    true = w.add_topic('/sim/true_joint_states', JS, qos_reliable()) if with_true else None
    rows = []
    for k in range(PERIODS):
        if k:
            sim.advance(robot.full_torque([0.2 * np.sin(0.05 * k)]), 2)
        log = 1_000 + k * 1_000_000
        qm, dqm = sim.measured
        w.write(js, serialize_message(_joint_state(
            sim.time_ns, robot.joint_names, qm, dqm, sim.tau)), log)
        if true is not None:
            w.write(true, serialize_message(_joint_state(
                sim.time_ns, robot.joint_names, sim.q, sim.dq,
                sim.tau + sim.push_torque)), log)
        rows.append((qm.copy(), dqm.copy(), sim.q.copy(), sim.dq.copy()))
    w.close()
    return [np.array(x) for x in zip(*rows)]


@pytest.fixture(scope='module')
def robot():
    return Robot.from_pattern('PA')


def test_review_compares_measured_and_true_states(robot, tmp_path):
    from tspfl_recording import review
    bag = tmp_path / 'imperfect'
    qm, dqm, q, dq = write_run(bag, robot, with_true=True)
    out = tmp_path / 'out'
    code = review.main([str(bag), '-o', str(out), '--no-gif', '--json',
                        str(tmp_path / 's.json')])
    assert code == 0
    s = json.loads((tmp_path / 's.json').read_text())[0]
    mt = s['measured_vs_true']
    assert mt['topic'] == '/sim/true_joint_states' and mt['samples'] == PERIODS
    assert mt['position_rms'] == pytest.approx(np.sqrt(np.mean((qm - q) ** 2)), rel=1e-12)
    assert mt['position_max'] == pytest.approx(np.abs(qm - q).max(), rel=1e-12)
    assert mt['velocity_rms'] == pytest.approx(np.sqrt(np.mean((dqm - dq) ** 2)),
                                               rel=1e-12)
    assert mt['velocity_max'] == pytest.approx(np.abs(dqm - dq).max(), rel=1e-12)
    text = (out / 'summary.txt').read_text()
    assert 'measured vs true (/sim/true_joint_states, 400 common stamps): position RMS' \
        in text
    for name in ('theta_com.png', 'torques.png', 'upright_deviation.png', 'poses.png'):
        assert (out / name).stat().st_size > 5_000, name
    # the review of the measured state itself is what it was
    run = review.load_run(bag, review.parse_args([str(bag)]))
    assert run.joint_topic == '/joint_states'
    np.testing.assert_array_equal(run.q, qm)
    np.testing.assert_array_equal(run.true_q, q)
    assert run.true_effort[:, 0].max() == pytest.approx(0.3)   # the push


def test_review_without_a_true_state_says_nothing_of_it(robot, tmp_path):
    from tspfl_recording import review
    bag = tmp_path / 'plain'
    write_run(bag, robot, with_true=False)
    code = review.main([str(bag), '-o', str(tmp_path / 'out'), '--no-gif',
                        '--json', str(tmp_path / 's.json')])
    assert code == 0
    s = json.loads((tmp_path / 's.json').read_text())[0]
    assert s['measured_vs_true'] is None
    assert 'measured vs true' not in (tmp_path / 'out' / 'summary.txt').read_text()
