"""The simulator node's parameters, as one schema (no rclpy objects).

``read_only`` ones are fixed at start-up (rclpy refuses a ``param set`` of
them); the others are applied when set (:class:`tspfl_sim.sim_core.SimCore`
``set_parameter``, and the node's own timers and log throttle).
"""

from __future__ import annotations

from tspfl_ros.parameters import Param

MODES = ('lockstep', 'realtime')

SIM_PARAMETERS = (
    Param('mode', 'lockstep',
          "timing: 'lockstep' (each publish period waits for the "
          "controller's command: deterministic, as fast as the CPUs allow) "
          "or 'realtime' (wall-clock paced)", choices=MODES),
    Param('physics_step', 0.001, 's, RK4 integration step',
          low=1e-9, high=1.0),
    Param('publish_period', 0.002,
          's, period of /joint_states and /clock; in lockstep the sim time '
          'advanced per command. A whole multiple of physics_step',
          low=1e-9, high=10.0),
    Param('clock_period', 0.01,
          's of sim time between /clock messages (0 = every publish '
          'period). Nodes with use_sim_time follow /clock; the control loop '
          'runs on /joint_states, so a coarser clock spares every '
          'subscriber a callback per period', low=0.0, high=3600.0,
          read_only=False),
    Param('lockstep.resend_period', 0.2,
          's of wall time: in lockstep, republish the waiting state this '
          'often until its command arrives', low=0.001, high=3600.0,
          read_only=False),
    Param('realtime.real_time_factor', 1.0,
          'sim seconds per wall second in realtime mode', low=0.001,
          high=1000.0, read_only=False),
    Param('realtime.command_timeout', 0.1,
          's of sim time: in realtime mode, apply zero torque when no '
          'command arrived for this long', low=0.0, high=3600.0,
          read_only=False),
    Param('marker_period', 0.04,
          's of sim time between /markers messages (0 = none)', low=0.0,
          high=3600.0, read_only=False),
    Param('status_period', 0.5,
          's of wall time between /sim/status messages', low=0.01,
          high=3600.0, read_only=False),
    Param('report_period', 1.0,
          's of wall time: at most one warning per kind of refused or '
          'clipped command (or fault) in this time', low=0.0, high=3600.0,
          read_only=False),
    Param('frame_id', 'base_link',
          'frame of the pivot: /markers and /sim/status header frame (the '
          'URDF root link)'),
    Param('serialized_io', True,
          'take /effort_command and publish /joint_states serialized (rclpy '
          'raw subscription, publish of bytes: the same messages, no Python '
          'message objects per cycle); false = plain messages'),
    Param('max_command_bytes', 65536,
          'bytes: a serialized /effort_command longer than this is refused '
          'unread', low=64, high=10_000_000),
    Param('initial_position', None,
          'rad, initial relative joint angles, one per joint (unset = '
          'hanging at rest); a change applies at the next reset with an '
          'empty request', array='double_array', read_only=False),
    Param('initial_velocity', None,
          'rad/s, initial joint velocities, one per joint (unset = 0); a '
          'change applies at the next reset with an empty request',
          array='double_array', read_only=False),
)
