"""ROS parameters that describe the robot, shared by every tspfl node.

Each node declares the same ``robot.*`` parameters (config/<robot>.yaml sets
them for all nodes at once) and builds the same model from them.
"""

from __future__ import annotations

from rclpy.node import Node

from tspfl_core.model import (GRAVITY, PAPER_ROBOT, RobotSpec, from_urdf,
                              make_spec)
from tspfl_ros.parameters import Param, declare

#: the robot.* parameters: read-only (the model is built once, at start-up)
ROBOT_PARAMETERS = (
    Param('robot.pattern', PAPER_ROBOT['pattern'],
          'joint pattern over {P, A}, base first (P passive, A actuated), '
          'e.g. PAAAA'),
    Param('robot.mass', [PAPER_ROBOT['mass']],
          'kg, link masses: one value for all links or one per link',
          low=0.0),
    Param('robot.length', [PAPER_ROBOT['length']],
          'm, link lengths (joint to joint): one or one per link', low=0.0),
    Param('robot.inertia', [PAPER_ROBOT['inertia']],
          'kg m^2, link inertia about its own COM: one or per link',
          low=0.0),
    Param('robot.com_distance', [0.0],
          'm, joint to link COM along the link; [0.0] = half of each '
          'length', low=0.0),
    Param('robot.torque_limit', [PAPER_ROBOT['torque_limit']],
          'N m, |tau| limit: one value or one per actuated joint', low=0.0),
    Param('robot.position_limit', [0.0],
          'rad, |q_i| limit: one or per joint; [0.0] = unlimited', low=0.0),
    Param('robot.gravity', GRAVITY, 'm/s^2, gravity acceleration (downward)'),
    Param('robot.urdf_file', '',
          'path of a URDF planar chain to use instead of the parameters '
          'above ("" = use them)'),
)


def declare_robot(node: Node) -> RobotSpec:
    """Declare the robot.* parameters on ``node`` and return the spec.

    Raises ValueError (a ModelSpecError) naming the bad parameter.
    """
    values = declare(node, ROBOT_PARAMETERS)
    urdf = values['robot.urdf_file']
    if urdf:
        try:
            with open(urdf, encoding='utf-8') as f:
                text = f.read()
        except OSError as exc:
            raise ValueError(f'robot.urdf_file: cannot read {urdf!r}: '
                             f'{exc.strerror}') from None
        return from_urdf(text, gravity=values['robot.gravity'])

    def one_or_many(name):
        v = list(values[name])
        return v[0] if len(v) == 1 else v

    com = list(values['robot.com_distance'])
    plim = list(values['robot.position_limit'])
    try:
        return make_spec(
            values['robot.pattern'], mass=one_or_many('robot.mass'),
            length=one_or_many('robot.length'),
            inertia=one_or_many('robot.inertia'),
            com_distance=None if com == [0.0] else one_or_many(
                'robot.com_distance'),
            torque_limit=one_or_many('robot.torque_limit'),
            position_limit=None if plim == [0.0] else one_or_many(
                'robot.position_limit'),
            gravity=values['robot.gravity'])
    except ValueError as exc:
        raise ValueError(f'robot.{exc}') from None
