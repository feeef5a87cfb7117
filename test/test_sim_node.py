"""The simulator node as a real process over DDS: lockstep stepping, refused
and clipped commands (it keeps publishing), reset, real-time mode, URDF and
markers."""

import math

import pytest

from conftest import REPO, VENV

pytestmark = pytest.mark.ros

CONFIG = REPO / 'config' / 'paaaa.yaml'
ACT = ['joint2', 'joint3', 'joint4', 'joint5']


def node_argv(package, exe, node, *params, config=CONFIG):
    """How `ros2 run <package> <exe> --ros-args --params-file ...` starts it."""
    argv = [VENV / 'lib' / package / exe, '--ros-args', '--params-file', config]
    for p in params:
        argv += ['-p', f'{node}:{p}']
    return argv


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture
def probe():
    from ros_probe import Probe
    p = Probe()
    yield p
    p.close()


def command(names, efforts, stamp_ns):
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    m.name = list(names)
    m.effort = [float(x) for x in efforts]
    return m


def test_lockstep_refuses_each_malformed_command_and_keeps_publishing(launch, probe):
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import SimulatorStatus as S
    js = probe.record('/joint_states', JointState)
    status = probe.record('/sim/status', S)
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim',
                                   'status_period:=0.2', 'report_period:=0.0001'),
                         name='sim')
    probe.wait_for(lambda: js, 60, 'the first /joint_states', on_timeout=sim.describe)
    assert ns(js[0].header.stamp) == 0 and list(js[0].position) == [0.0] * 5
    pub = probe.publisher('/effort_command', JointState)
    probe.wait_for(lambda: pub.get_subscription_count() > 0, 30, 'the sim subscribing')

    def newest():
        return max(ns(m.header.stamp) for m in js)

    # a good command for the state at t = 0 advances one publish period
    pub.publish(command(ACT, [0.1, 0.1, 0.1, 0.1], 0))
    probe.wait_for(lambda: newest() == 2_000_000, 20, 'the state at 2 ms')
    step = [m for m in js if ns(m.header.stamp) == 2_000_000][0]
    assert list(step.effort) == [0.0, 0.1, 0.1, 0.1, 0.1]
    assert list(step.name) == ['joint1'] + ACT
    assert step.position[1] != 0.0

    bad = [
        ('length', ACT, [0.1, 0.1, 0.1]),
        ('length', ACT[:3], [0.1, 0.1, 0.1]),
        ('unknown_name', ACT + ['wrist'], [0.1, 0.1, 0.1, 0.1, 0.0]),
        ('duplicate_name', ['joint2', 'joint2', 'joint4', 'joint5'], [0.1] * 4),
        ('non_finite', ACT, [0.1, math.nan, 0.1, 0.1]),
        ('non_finite', ACT, [0.1, 0.1, math.inf, 0.1]),
        ('passive_joint', ['joint1'] + ACT, [0.5, 0.1, 0.1, 0.1, 0.1]),
    ]
    kinds = ('length', 'unknown_name', 'duplicate_name', 'non_finite',
             'passive_joint', 'stamp')
    expected = [0] * S.REFUSED_COUNT
    for kind, names, efforts in bad + [('stamp', ACT, [0.1] * 4)]:
        stamp = 2_000_000 if kind != 'stamp' else 4_000_000  # a future state
        expected[kinds.index(kind)] += 1
        before = js.received
        pub.publish(command(names, efforts, stamp))
        probe.wait_for(lambda: status and list(status[-1].commands_refused) == expected,
                       20, f'the refusal ({kind}) on /sim/status',
                       on_timeout=lambda: f'{status[-1] if status else None}\n'
                                          + sim.describe())
        assert status[-1].last_refusal.startswith(kind)
        # it keeps publishing (the waiting state, again) and did not step
        probe.wait_for(lambda: js.received > before, 10, 'more /joint_states')
        assert newest() == 2_000_000
    assert status[-1].commands_accepted == 1
    # an answer to an older state is ignored, not refused
    pub.publish(command(ACT, [0.2] * 4, 0))
    probe.wait_for(lambda: status and status[-1].commands_stale == 1, 20, 'a stale count')
    assert newest() == 2_000_000 and list(status[-1].commands_refused) == expected

    # beyond the limit: clipped, reported, applied at the limit; passive exactly 0
    pub.publish(command(ACT, [5.0, -7.0, 1.0, 0.5], 2_000_000))
    probe.wait_for(lambda: newest() == 4_000_000, 20, 'the state at 4 ms')
    step = [m for m in js if ns(m.header.stamp) == 4_000_000][0]
    assert list(step.effort) == [0.0, 2.0, -2.0, 1.0, 0.5]
    probe.wait_for(lambda: status[-1].commands_clipped == 1, 20, 'the clip report')
    assert list(status[-1].clipped) == [False, True, True, False, False]
    assert list(status[-1].effort_requested) == [0.0, 5.0, -7.0, 1.0, 0.5]
    assert status[-1].mode == S.MODE_LOCKSTEP and status[-1].waiting_for_command
    assert list(status[-1].commands_refused) == expected
    assert sim.is_running(), sim.describe()
    assert sim.stop() == 0, sim.describe()


def test_realtime_reset_description_and_markers(launch, probe):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from tspfl_msgs.msg import SimulatorStatus
    from tspfl_msgs.srv import ResetSimulation
    from visualization_msgs.msg import MarkerArray
    js = probe.record('/joint_states', JointState)   # (the reset state comes once)
    clock = probe.record('/clock', Clock, keep=50)
    urdf = probe.record('/robot_description', String, latched=True)
    markers = probe.record('/markers', MarkerArray, keep=5)
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim', 'mode:=realtime'),
                         name='sim')
    probe.wait_for(lambda: js and ns(js[-1].header.stamp) > 300_000_000, 60,
                   'sim time passing in realtime mode', on_timeout=sim.describe)
    # hanging at rest with no command: nothing moves, exactly
    assert list(js[-1].position) == [0.0] * 5 and list(js[-1].effort) == [0.0] * 5
    probe.wait_for(lambda: urdf, 20, '/robot_description (transient-local)')
    assert '<robot name="tspfl_paaaa">' in urdf[0].data and 'joint5' in urdf[0].data
    probe.wait_for(lambda: len(clock) > 2, 20, '/clock')
    stamps = [ns(c.clock) for c in clock]
    assert stamps == sorted(stamps) and stamps[-1] > stamps[0]
    probe.wait_for(lambda: markers, 20, '/markers')
    spaces = {m.ns: m for m in markers[-1].markers}
    assert set(spaces) == {'links', 'joints', 'com', 'task_target'}
    assert len(spaces['links'].points) == 6
    assert spaces['links'].points[-1].z == pytest.approx(-1.0)
    assert spaces['com'].pose.position.z == pytest.approx(-0.5)

    req = ResetSimulation.Request(position=[0.4, 0.0, 0.0, 0.0, 0.0])
    resp = probe.call(ResetSimulation, '/sim/reset', req)
    assert resp.success, resp.message
    at = ns(resp.stamp)
    probe.wait_for(lambda: any(ns(m.header.stamp) == at for m in js), 20,
                   'the reset state')
    first = [m for m in js if ns(m.header.stamp) == at][0]
    assert list(first.position) == [0.4, 0.0, 0.0, 0.0, 0.0]
    # the pendulum now swings (realtime, zero torque)
    probe.wait_for(lambda: ns(js[-1].header.stamp) > at + 100_000_000, 20, 'time')
    assert js[-1].position[0] < 0.4
    status = probe.record('/sim/status', SimulatorStatus)
    probe.wait_for(lambda: status, 20, '/sim/status')
    resets = status[-1].resets
    assert resets == 1
    mark = js.received
    bad = probe.call(ResetSimulation, '/sim/reset',
                     ResetSimulation.Request(position=[0.1, 0.2, 0.3]))
    assert not bad.success and 'PAAAA has 5 joints' in bad.message
    # refused: the state swings on from where it was, the count unchanged
    probe.wait_for(lambda: js.received > mark + 20, 20, 'more states')
    after = js.since(mark - 1)
    stamps = [ns(m.header.stamp) for m in after]
    assert stamps == sorted(stamps) and stamps[0] > at
    q1 = [m.position[0] for m in after]
    assert max(abs(b - a) for a, b in zip(q1, q1[1:])) < 0.05  # no jump
    probe.wait_for(lambda: status.received > 2, 20, 'a later /sim/status')
    assert status[-1].resets == resets
    assert sim.is_running(), sim.describe()
    assert sim.stop() == 0, sim.describe()


def test_bad_parameters_are_refused_at_start(launch):
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim',
                                   'publish_period:=0.0015'), name='sim')
    assert sim.wait(timeout=60) == 2
    assert 'publish_period' in sim.output() and 'multiple' in sim.output()
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim',
                                   'initial_position:=[0.1, 0.2]'), name='sim2')
    assert sim.wait(timeout=60) == 2
    assert 'initial state' in sim.output(), sim.output()


def test_an_imperfect_robot_measured_true_and_pushed(launch, probe):
    """Sensor noise and delay: /joint_states is the true state of 2 periods
    ago plus noise of the configured spread, the true state on
    /sim/true_joint_states with the same stamps; a push asked on /sim/push
    shows in the true effort and on /sim/status; a bad one is refused by
    field and the simulator runs on."""
    import numpy as np
    from sensor_msgs.msg import JointState
    from tspfl_msgs.msg import SimulatorStatus
    from tspfl_msgs.srv import ApplyPush
    js = probe.record('/joint_states', JointState, depth=5000)
    true = probe.record('/sim/true_joint_states', JointState, depth=5000)
    status = probe.record('/sim/status', SimulatorStatus)
    sim = launch.command(node_argv(
        'tspfl_sim', 'sim_node', 'sim', 'status_period:=0.1',
        'initial_velocity:=[1.0, 0.0, -1.0, 0.0, 0.5]',
        'perturbation.seed:=3', 'sensor.position_noise:=0.01',
        'sensor.velocity_noise:=0.1', 'sensor.delay:=0.004'), name='sim')
    probe.wait_for(lambda: js and true, 60, 'the first /joint_states and '
                   '/sim/true_joint_states', on_timeout=sim.describe)
    pub = probe.publisher('/effort_command', JointState)
    probe.wait_for(lambda: pub.get_subscription_count() > 0, 30, 'the sim subscribing')

    def newest(box):
        return max(ns(m.header.stamp) for m in box) if box else -1

    def step(periods):
        for _ in range(periods):
            t = newest(js)
            pub.publish(command(ACT, [0.0] * 4, t))
            probe.wait_for(lambda: newest(js) > t and newest(true) > t, 20,
                           f'the state after {t} ns', on_timeout=sim.describe)

    step(400)

    def by_stamp(box):
        return {ns(m.header.stamp): m for m in box}
    measured, truth = by_stamp(js), by_stamp(true)
    assert set(measured) == set(truth)
    stamps = sorted(measured)[2:]
    dq = np.array([measured[t].position for t in stamps]) - \
        np.array([truth[t - 4_000_000].position for t in stamps])
    dv = np.array([measured[t].velocity for t in stamps]) - \
        np.array([truth[t - 4_000_000].velocity for t in stamps])
    assert abs(dq.mean()) < 0.002 and 0.009 < dq.std() < 0.011
    assert abs(dv.mean()) < 0.02 and 0.09 < dv.std() < 0.11
    assert all(list(measured[t].effort) == list(truth[t].effort) == [0.0] * 5
               for t in stamps)
    probe.wait_for(lambda: status and status[-1].perturbations, 20, '/sim/status')
    s = status[-1]
    assert s.perturbation_seed == 3 and s.pushes_applied == 0
    assert s.perturbations == ('sensor: position noise 0.01 rad, velocity noise '
                               '0.1 rad/s, delay 0.004 s')

    now = newest(js)
    resp = probe.call(ApplyPush, '/sim/push', ApplyPush.Request(
        joint='joint1', torque=0.5, duration=0.01, start_time=0.0, shape=''))
    assert resp.success and resp.start_time == pytest.approx(now * 1e-9), resp.message
    for req, field in [(ApplyPush.Request(joint='wrist', torque=1.0, duration=0.1),
                        'joint'),
                       (ApplyPush.Request(joint='joint2', torque=math.nan,
                                          duration=0.1), 'torque'),
                       (ApplyPush.Request(joint='joint2', torque=1.0,
                                          duration=0.0), 'duration'),
                       (ApplyPush.Request(joint='joint2', torque=1.0, duration=0.1,
                                          shape='triangle'), 'shape')]:
        bad = probe.call(ApplyPush, '/sim/push', req)
        assert not bad.success and bad.message.startswith(f'refused: {field}:'), \
            bad.message
    step(10)
    pushed = [m for t, m in sorted(by_stamp(true).items()) if t > now]
    assert [m.effort[0] for m in pushed[:5]] == [0.5] * 5
    assert pushed[5].effort[0] == 0.0 and list(pushed[5].effort) == [0.0] * 5
    probe.wait_for(lambda: status[-1].pushes_applied == 1, 20, 'the push on /sim/status')
    s = status[-1]
    assert s.push_impulse[0] == pytest.approx(0.005, abs=1e-12)
    assert list(s.push_impulse[1:]) == [0.0] * 4
    assert list(s.push_torque) == [0.0] * 5 and '1 pushes requested' in s.perturbations
    assert sim.is_running(), sim.describe()
    assert sim.stop() == 0, sim.describe()


def test_the_true_state_is_not_published_when_nothing_is_imperfect(launch, probe):
    from sensor_msgs.msg import JointState
    js = probe.record('/joint_states', JointState)
    true = probe.record('/sim/true_joint_states', JointState)
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim',
                                   'lockstep.resend_period:=0.05'), name='sim')
    probe.wait_for(lambda: js.received > 5, 60, 'resent /joint_states',
                   on_timeout=sim.describe)
    assert true.received == 0
    assert sim.stop() == 0, sim.describe()


@pytest.mark.parametrize('param, words', [
    ('sensor.delay:=0.003', 'sensor.delay: 0.003 s is not a whole multiple'),
    ('actuator.response:=0.0', 'actuator.response'),
    ("sensor.velocity_source:=guess", 'sensor.velocity_source'),
    ('plant.mass:=[1.0, 2.0]', 'plant.mass'),
])
def test_a_bad_perturbation_parameter_is_refused_at_start(launch, param, words):
    sim = launch.command(node_argv('tspfl_sim', 'sim_node', 'sim', param), name='sim')
    assert sim.wait(timeout=60) == 2, sim.output()
    assert words in sim.output(), sim.output()
