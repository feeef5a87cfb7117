"""The simulator's parameters: declared from sim_parameters' schema (ranges,
read-only), injected with ``parameter_overrides``, changed at run time
through the SetParameters service of a real process (read-only refused by
name, out of range refused, an applied one taking effect), and the node's
net for unexpected errors in a callback."""

import numpy as np
import pytest

from conftest import REPO, VENV

pytestmark = pytest.mark.ros

CONFIG = REPO / 'config' / 'paaaa.yaml'


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture
def context():
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def node_of(context):
    made = []

    def make(**overrides):
        from rclpy.parameter import Parameter
        from tspfl_sim.sim_node import SimNode
        node = SimNode(context=context, parameter_overrides=[
            Parameter(k.replace('__', '.'), value=v)
            for k, v in overrides.items()])
        made.append(node)
        return node
    yield make
    for node in made:
        node.loop.destroy_node()
        node.destroy_node()


def test_the_schema_is_what_the_node_declares(node_of):
    from tspfl_sim.sim_parameters import SIM_PARAMETERS
    node = node_of()
    for p in SIM_PARAMETERS:
        d = node.describe_parameter(p.name)
        assert d.read_only == p.read_only, p.name
        assert d.description == p.description
        if isinstance(p.default, float) and p.low is not None:
            assert d.floating_point_range[0].from_value == p.low


def test_parameter_overrides_are_taken(node_of):
    node = node_of(mode='realtime', realtime__real_time_factor=2.0,
                   initial_position=[0.3, 0.0, 0.0, 0.0, 0.0])
    assert not node.core.lockstep
    assert node.core.tick_period == pytest.approx(0.001)
    assert node.sim.q.tolist() == [0.3, 0.0, 0.0, 0.0, 0.0]


def test_the_imperfect_world_from_parameters(node_of):
    plain = node_of()
    assert plain.core.plant is None and not plain.core.publish_true
    assert plain.sim.sensor is None and plain.sim.actuator is None
    node = node_of(perturbation__seed=4, plant__mass=[2.5],
                   plant__coulomb_friction=[0.0, 0.1, 0.1, 0.1, 0.1],
                   plant__motor_inertia=[0.001],
                   sensor__encoder_counts=4096,
                   sensor__velocity_source='differentiated',
                   sensor__delay=0.004, actuator__time_constant=0.01,
                   actuator__delay=0.002, pushes__random_count=3,
                   pushes__random_amplitude_max=0.5,
                   pushes__random_joints=[0, 2])
    core = node.core
    assert core.plant.links.spec.masses == (2.5,) * 5
    assert core.plant.coulomb.tolist() == [0.0, 0.1, 0.1, 0.1, 0.1]
    assert core.plant.motor.tolist() == (0.001 * np.eye(5)).tolist()
    assert core.sim.sensor.lag == 2 and core.sim.actuator.lag == 1
    assert core.sim.perturbations.seed == 4
    assert {p.joint for p in core.sim.pushes.pending} <= {0, 2}
    assert len(core.sim.pushes.pending) == 3 and core.publish_true
    assert 'encoder 4096 counts/turn' in core.perturbations


@pytest.mark.parametrize('name, value, words', [
    ('mode', 'fast', "mode: must be one of ['lockstep', 'realtime']"),
    ('realtime.real_time_factor', 0.0, 'realtime.real_time_factor'),
    ('status_period', -1.0, 'status_period'),
    ('publish_period', 0.0015, 'publish_period'),
    ('plant.mass', [1.0, 2.0], 'plant.mass'),
    ('plant.viscous_friction', [-0.1], 'plant.viscous_friction'),
    ('sensor.velocity_source', 'guess', 'sensor.velocity_source'),
    ('sensor.position_noise', 2.0, 'sensor.position_noise'),
    ('sensor.encoder_counts', 2, 'sensor.encoder_counts'),
    ('sensor.delay', 0.003, 'sensor.delay'),
    ('actuator.response', 0.0, 'actuator.response'),
    ('pushes.random_joints', [9], 'pushes.random_joints'),
    ('pushes.random_width_min', 0.0, 'pushes.random_width_min'),
])
def test_bad_values_are_refused_at_start_by_name(node_of, name, value, words):
    with pytest.raises(ValueError, match=words.replace('[', r'\[')
                       .replace(']', r'\]')):
        node_of(**{name.replace('.', '__'): value})


def test_run_time_changes_in_process(node_of):
    from rclpy.parameter import Parameter
    node = node_of(mode='realtime')
    results = node.set_parameters([Parameter('mode', value='lockstep')])
    assert not results[0].successful and 'read-only' in results[0].reason
    assert not node.set_parameters([
        Parameter('status_period', value=0.0)])[0].successful
    assert node.set_parameters([
        Parameter('status_period', value=0.25)])[0].successful
    assert node.status_timer.timer_period_ns == 250_000_000
    assert node.set_parameters([
        Parameter('realtime.real_time_factor', value=4.0)])[0].successful
    assert node.pace_timer.timer_period_ns == 500_000
    bad = node.set_parameters([Parameter('initial_velocity', value=[1.0])])[0]
    assert not bad.successful and 'initial_velocity' in bad.reason
    assert node.set_parameters([
        Parameter('report_period', value=0.5)])[0].successful
    assert node.warn.period == 0.5


def test_an_unexpected_error_in_a_callback_is_a_fault_not_an_exit(node_of):
    node = node_of(mode='realtime')
    node.core.on_command(['joint2', 'joint3', 'joint4', 'joint5'], [0.1] * 4,
                         0, 0.0)
    assert node.core.last_command is not None

    def broken():
        raise RuntimeError('a bug')
    assert node.guard(broken)() is None
    assert node.core.faults == 1 and node.core.last_command is None
    # the node goes on: its warnings after the error report log (no second
    # fault), and a refusal is counted
    node.guard(node.on_command_raw)(b'\x00')
    node.guard(node.on_tick)()
    assert node.core.faults == 1
    assert node.core.refused[0] == 1


def test_param_set_over_dds(launch):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from ros_probe import Probe
    from sensor_msgs.msg import JointState
    from tspfl_msgs.srv import ResetSimulation
    probe = Probe()
    try:
        js = probe.record('/joint_states', JointState, keep=50)
        sim = launch.command([VENV / 'lib' / 'tspfl_sim' / 'sim_node',
                              '--ros-args', '--params-file', CONFIG],
                             name='sim')
        probe.wait_for(lambda: js.received, 60, 'the first /joint_states',
                       on_timeout=sim.describe)

        def set_(name, kind, **value):
            req = SetParameters.Request(parameters=[ParameterMsg(
                name=name, value=ParameterValue(type=kind, **value))])
            return probe.call(SetParameters, '/sim/set_parameters',
                              req).results[0]
        r = set_('mode', ParameterType.PARAMETER_STRING, string_value='realtime')
        assert not r.successful and 'read-only' in r.reason, r.reason
        r = set_('physics_step', ParameterType.PARAMETER_DOUBLE,
                 double_value=0.0005)
        assert not r.successful
        r = set_('realtime.real_time_factor', ParameterType.PARAMETER_DOUBLE,
                 double_value=1e6)
        assert not r.successful
        r = set_('initial_position', ParameterType.PARAMETER_DOUBLE_ARRAY,
                 double_array_value=[0.1, 0.2])
        assert not r.successful and 'initial_position' in r.reason
        r = set_('initial_position', ParameterType.PARAMETER_DOUBLE_ARRAY,
                 double_array_value=[0.25, 0.0, 0.0, 0.0, 0.0])
        assert r.successful, r.reason
        # applied: the next reset with an empty request starts there
        resp = probe.call(ResetSimulation, '/sim/reset',
                          ResetSimulation.Request())
        assert resp.success, resp.message
        at = ns(resp.stamp)
        probe.wait_for(lambda: any(ns(m.header.stamp) == at for m in js),
                       20, 'the reset state')
        first = [m for m in js if ns(m.header.stamp) == at][0]
        assert list(first.position) == [0.25, 0.0, 0.0, 0.0, 0.0]
        assert sim.is_running() and sim.stop() == 0, sim.describe()
    finally:
        probe.close()
