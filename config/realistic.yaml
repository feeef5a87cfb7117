# An imperfect robot: an overlay for any robot's parameter file. It holds
# only what makes the simulated robot imperfect (sim:) and what the
# controller knows about it (controller:); give it after the robot's file
# (later files override earlier ones):
#   sim_node --ros-args --params-file config/pa.yaml --params-file config/realistic.yaml
#   controller_node --ros-args --params-file config/pa.yaml --params-file config/realistic.yaml
#   tspfl_bringup --robot paaaa --realistic             (the same, plus a push while balancing)
# The planner plans on the model as before. /joint_states then carries what
# the sensors measure and /sim/true_joint_states the true state. Every
# parameter, its units and range: docs/parameters.md; what the simulator
# does with them: docs/design.md (Imperfect worlds).
sim:
  ros__parameters:
    # sensing: a 12-bit encoder per joint (4096 counts per turn, positions
    # rounded to 1.5 mrad) and no velocity sensor: the motor driver
    # differentiates the encoder's positions over the 2 ms publish period
    # (500 Hz); every reading is 4 ms old (two publish periods)
    sensor.encoder_counts: 4096
    sensor.velocity_source: differentiated
    sensor.delay: 0.004               # s of sim time
    # actuation: a command acts 2 ms (one publish period) late, with
    # Gaussian torque noise of 0.05 N m on every actuated joint
    actuator.delay: 0.002             # s of sim time
    actuator.torque_noise: 0.05       # N m, standard deviation, drawn once per publish period
    # a little friction in every joint: viscous 0.005 N m s/rad and
    # Coulomb 0.005 N m (which the model does not have)
    plant.viscous_friction: [0.005]   # N m s/rad, one value for all joints
    plant.coulomb_friction: [0.005]   # N m, one value for all joints
    perturbation.seed: 1              # the noise's seed: a run repeats exactly in lockstep

controller:
  ros__parameters:
    # the matching state estimator: an extended Kalman filter on the
    # chain's own dynamics, fed the encoder positions alone (the
    # differentiated velocities are quantization noise over 2 ms), their
    # counts, the known delays (the estimate is predicted to the time the
    # torque acts) and a process noise large enough for the friction and
    # the torque noise the model lacks
    estimator.kind: ekf
    estimator.use_velocity: false
    estimator.encoder_counts: 4096    # counts per turn, as the sensor's
    estimator.position_noise: 0.0     # rad: the encoder's rounding is the only position error
    estimator.process_noise: 1.0      # rad/s^2, white joint acceleration the model does not explain
    estimator.measurement_delay: 0.004   # s, = sim sensor.delay
    estimator.actuation_delay: 0.002     # s, = sim actuator.delay
    estimator.physics_step: 0.001     # s, = the simulator's physics_step (its default)
