"""config/<robot>.yaml: every robot has one, each node starts with it, and
every parameter it sets is one the node declares (a misspelt name would be
ignored silently by ROS). The overlays (config/realistic.yaml) go on top of
any robot's file: each node given both has the overlay's values and keeps
the robot's others."""

from pathlib import Path

import pytest
import yaml

from conftest import REPO

#: files for any robot, given after the robot's own (no `/**` section)
OVERLAY_NAMES = {'realistic'}
CONFIGS = sorted(p for p in (REPO / 'config').glob('*.yaml')
                 if p.stem not in OVERLAY_NAMES)
OVERLAYS = sorted(REPO / 'config' / f'{name}.yaml' for name in OVERLAY_NAMES)
#: files named by their robot: its pattern (the RealAIGym robots)
NAMED = {'acrobot': 'PA', 'pendubot': 'AP'}
NODES = {
    'sim': ('tspfl_sim.sim_node', 'SimNode'),
    'controller': ('tspfl_controller.controller_node', 'ControllerNode'),
    'planner': ('tspfl_planner.planner_node', 'PlannerNode'),
}


def _effective(path, node_name, *overlays):
    """The parameter values a node runs with, started with ``path`` (then
    the ``overlays``, as further --params-file)."""
    import importlib
    import rclpy
    module, cls = NODES[node_name]
    files = sum((['--params-file', str(p)] for p in (path, *overlays)), [])
    rclpy.init(args=['--ros-args', *files])
    node = None
    try:
        node = getattr(importlib.import_module(module), cls)()
        # (a parameter left unset, such as sim's plant.mass, has no value)
        return {name: p.value for name, p in node._parameters.items()
                if p.type_.value != 0}
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def test_one_config_per_robot():
    assert {p.stem for p in CONFIGS} >= {'pa', 'paaaa', 'papaa', 'papap', 'aaaaa'}
    for path in CONFIGS:
        cfg = yaml.safe_load(path.read_text())
        # only what differs from the defaults: a section may be left out
        assert {'/**', 'planner', 'sim'} <= set(cfg) <= {'/**', *NODES}, path.name
        shared = cfg['/**']['ros__parameters']
        # a file is named by its pattern, or by its robot's name
        pattern = NAMED.get(path.stem, path.stem.upper())
        assert shared['robot.pattern'] == pattern
        assert shared['use_sim_time'] is True
        assert cfg['sim']['ros__parameters']['use_sim_time'] is False
        n = len(pattern)
        sim = cfg['sim']['ros__parameters']
        assert len(sim['initial_position']) == n == len(sim['initial_velocity'])


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.stem)
def test_the_planner_checks_plans_with_the_controllers_law_and_rate(path):
    """With each file (and the defaults it leaves), the planner's closed-loop
    check runs the controller's period and gains."""
    pln, ctl = _effective(path, 'planner'), _effective(path, 'controller')
    assert pln['verify.control_period'] == ctl['control_period']
    for g in ('kp', 'kd'):
        assert [pln[f'verify.gains.{g}']] == list(ctl[f'gains.{g}'])
    for g in ('kp_joint', 'kd_joint'):
        assert pln[f'verify.gains.{g}'] == ctl[f'gains.{g}']


def _floats_are_floats(section, where):
    """ROS refuses an int for a double parameter: floats must be written 1.0."""
    return [f'{where}: {k}' for k, v in section.items()
            if isinstance(v, list) and any(isinstance(x, int) and not isinstance(x, bool)
                                           for x in v)]


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.stem)
@pytest.mark.parametrize('node_name', sorted(NODES))
def test_node_declares_every_parameter_it_is_given(path, node_name):
    import importlib
    import rclpy
    module, cls = NODES[node_name]
    cfg = yaml.safe_load(Path(path).read_text())
    given = dict(cfg['/**']['ros__parameters'])
    given.update(cfg.get(node_name, {}).get('ros__parameters', {}))
    assert not _floats_are_floats(given, path.name)
    rclpy.init(args=['--ros-args', '--params-file', str(path)])
    node = None
    try:
        node = getattr(importlib.import_module(module), cls)()
        declared = set(node._parameters)
        assert set(given) - declared == set(), \
            f'{path.name} gives {node_name} undeclared parameters'
        for name, value in given.items():
            got = node.get_parameter(name).value
            if isinstance(value, list):
                got = list(got)
            assert got == value, (name, got, value)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def _given(path, node_name):
    cfg = yaml.safe_load(Path(path).read_text())
    given = dict((cfg.get('/**') or {}).get('ros__parameters', {}))
    given.update((cfg.get(node_name) or {}).get('ros__parameters', {}))
    return given


@pytest.mark.parametrize('overlay', OVERLAYS, ids=lambda p: p.stem)
def test_an_overlay_holds_only_node_sections(overlay):
    """No robot in it (no `/**`): it goes on any robot's file; floats as
    floats."""
    cfg = yaml.safe_load(overlay.read_text())
    assert cfg and set(cfg) <= set(NODES), overlay.name
    for name, section in cfg.items():
        assert set(section) == {'ros__parameters'}
        assert not _floats_are_floats(section['ros__parameters'],
                                      f'{overlay.name} {name}')


@pytest.mark.parametrize('overlay', OVERLAYS, ids=lambda p: p.stem)
@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.stem)
@pytest.mark.parametrize('node_name', ['sim', 'controller'])
def test_an_overlay_on_every_robot(path, overlay, node_name):
    """Started with the robot's file and then the overlay, a node has every
    value the overlay gives it (declared: none is ignored) and every other
    value of the robot's file (rclpy merges the two files, the later
    winning)."""
    eff = _effective(path, node_name, overlay)
    robot, over = _given(path, node_name), _given(overlay, node_name)
    assert over
    for name, value in {**robot, **over}.items():
        assert name in eff, f'{overlay.name} gives {node_name} {name}, undeclared'
        got = eff[name]
        if isinstance(value, list):
            got = list(got)
        assert got == value, (name, got, value)


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.stem)
def test_the_realistic_estimator_knows_the_simulated_robot(path):
    """config/realistic.yaml: the controller's estimator has the
    simulator's encoder, delays and physics step, and the delays are whole
    publish (and control) periods."""
    overlay = REPO / 'config' / 'realistic.yaml'
    sim = _effective(path, 'sim', overlay)
    ctl = _effective(path, 'controller', overlay)
    assert sim['sensor.encoder_counts'] == ctl['estimator.encoder_counts'] == 4096
    assert sim['sensor.velocity_source'] == 'differentiated'
    assert not ctl['estimator.use_velocity']
    assert ctl['estimator.kind'] == 'ekf'
    assert ctl['estimator.measurement_delay'] == sim['sensor.delay']
    assert ctl['estimator.actuation_delay'] == sim['actuator.delay']
    assert ctl['estimator.physics_step'] == sim['physics_step']
    for delay in (sim['sensor.delay'], sim['actuator.delay']):
        for period in (sim['publish_period'], ctl['control_period']):
            k = delay / period
            assert k >= 1 and abs(k - round(k)) < 1e-9, (delay, period)
