"""config/<robot>.yaml: every robot has one, each node starts with it, and
every parameter it sets is one the node declares (a misspelt name would be
ignored silently by ROS)."""

from pathlib import Path

import pytest
import yaml

from conftest import REPO

CONFIGS = sorted((REPO / 'config').glob('*.yaml'))
#: files named by their robot: its pattern (the RealAIGym robots)
NAMED = {'acrobot': 'PA', 'pendubot': 'AP'}
NODES = {
    'sim': ('tspfl_sim.sim_node', 'SimNode'),
    'controller': ('tspfl_controller.controller_node', 'ControllerNode'),
    'planner': ('tspfl_planner.planner_node', 'PlannerNode'),
}


def _effective(path, node_name):
    """The parameter values a node runs with, started with ``path``."""
    import importlib
    import rclpy
    module, cls = NODES[node_name]
    rclpy.init(args=['--ros-args', '--params-file', str(path)])
    node = None
    try:
        node = getattr(importlib.import_module(module), cls)()
        return {name: node.get_parameter(name).value
                for name in node.list_parameters([], 0).names
                if node.get_parameter(name).type_.value != 0}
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
