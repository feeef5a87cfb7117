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

# -- imperfect worlds (tspfl_core.plant, tspfl_core.perturbation): all off by
# default, read at start-up only
PERTURBATION_PARAMETERS = (
    Param('perturbation.seed', 0,
          'seed of the sensor, actuator and random-push noise (one '
          'numpy SeedSequence split into a stream each: the same seed '
          'repeats a run exactly)', low=0),
    Param('plant.mass', None,
          "kg, the simulated links' masses where they differ from the "
          "model's (robot.mass, which the planner and controller use): one "
          'value for all links or one per link; unset or empty = '
          'robot.mass', array='double_array', low=0.0),
    Param('plant.length', None,
          "m, the simulated links' lengths: one or one per link; unset or "
          'empty = robot.length', array='double_array', low=0.0),
    Param('plant.com_distance', None,
          "m, joint to the simulated link's COM: one or one per link; unset "
          "or empty = the model's COM distances (as robot.com_distance "
          'made them)', array='double_array', low=0.0),
    Param('plant.inertia', None,
          "kg m^2, the simulated links' inertia about their COM: one or one "
          'per link; unset or empty = robot.inertia', array='double_array',
          low=0.0),
    Param('plant.viscous_friction', [0.0],
          'N m s/rad, viscous joint friction b (f = b dq): one value for '
          'all joints or one per joint', low=0.0),
    Param('plant.coulomb_friction', [0.0],
          'N m, Coulomb joint friction c (f = c (2/pi) atan(dq / '
          'plant.coulomb_velocity)): one value for all joints or one per '
          'joint', low=0.0),
    Param('plant.coulomb_velocity', 0.01,
          'rad/s, the Coulomb friction reaches half of c at this joint '
          'velocity (the smoothing that lets RK4 integrate it)', low=1e-6,
          high=100.0),
    Param('plant.motor_inertia', [0.0],
          "kg m^2, the motors' reflected inertia added to each joint "
          "(Pinocchio's armature): one value for all joints or one per "
          'joint', low=0.0),
    Param('sensor.position_noise', 0.0,
          'rad, standard deviation of Gaussian noise on each measured '
          'position (/joint_states)', low=0.0, high=1.0),
    Param('sensor.velocity_noise', 0.0,
          'rad/s, standard deviation of Gaussian noise on each measured '
          'velocity', low=0.0, high=100.0),
    Param('sensor.encoder_counts', 0,
          'counts per turn: measured positions rounded to whole multiples '
          'of 2 pi / counts (0 = exact; else >= 4)', low=0, high=2 ** 31),
    Param('sensor.velocity_source', 'sensor',
          "measured velocities: 'sensor' (the true ones, plus "
          "sensor.velocity_noise) or 'differentiated' (the measured "
          'positions differentiated over the publish period, plus the '
          'noise)', choices=('sensor', 'differentiated')),
    Param('sensor.delay', 0.0,
          's of sim time: /joint_states reports the state this long ago; a '
          'whole multiple of publish_period', low=0.0, high=10.0),
    Param('actuator.torque_noise', 0.0,
          'N m, standard deviation of Gaussian noise added to the applied '
          'torque of each actuated joint, drawn once per publish period',
          low=0.0, high=1000.0),
    Param('actuator.response', 1.0,
          'torque response k, per publish period: tau += k (tau_cmd - '
          'tau) (1 = at once; must be > 0)', low=0.0, high=2.0),
    Param('actuator.time_constant', 0.0,
          's, first-order lag of the motor torque, applied per physics '
          'step (0 = none)', low=0.0, high=10.0),
    Param('actuator.delay', 0.0,
          's of sim time: a command acts this much later (zero torque '
          'until then); a whole multiple of publish_period', low=0.0,
          high=10.0),
    Param('pushes.random_count', 0,
          'Gaussian torque pulses at random times (0 = none)', low=0,
          high=10_000),
    Param('pushes.random_start', 0.0,
          's of sim time: the random pulses peak in [random_start, '
          'random_end)', low=0.0, high=1e9),
    Param('pushes.random_end', 10.0,
          's of sim time, the end of the random pulses\' window', low=0.0,
          high=1e9),
    Param('pushes.random_amplitude_min', 0.0,
          'N m, the smallest |peak torque| of a random pulse (its sign is '
          'drawn)', low=0.0, high=1000.0),
    Param('pushes.random_amplitude_max', 0.0,
          'N m, the largest |peak torque| of a random pulse', low=0.0,
          high=1000.0),
    Param('pushes.random_width_min', 0.01,
          's, the shortest standard deviation of a random pulse', low=1e-4,
          high=10.0),
    Param('pushes.random_width_max', 0.01,
          's, the longest standard deviation of a random pulse', low=1e-4,
          high=10.0),
    Param('pushes.random_joints', None,
          'joint indices (0 = the base joint) the random pulses may hit, '
          'passive ones included; unset or empty = every joint',
          array='integer_array', low=0),
)

SIM_PARAMETERS = SIM_PARAMETERS + PERTURBATION_PARAMETERS
