# tspfl parameters for PA: the Acrobot: a passive base joint, one actuated elbow.
# Every link 2 kg, 0.2 m, 0.05 kg m^2 about its own centre of mass, 2 N m
# torque limit (the paper's robot, Section IV).
#
# One file for every node: `/**` holds what all nodes share (the robot and
# sim time), then one section per node name. Only what differs from the
# nodes' own defaults is written here; every parameter, with its units,
# range and default: docs/parameters.md.
#   ros2 run tspfl_sim sim_node --ros-args --params-file config/pa.yaml
#   sim_node --ros-args --params-file config/pa.yaml     (pip-only path)
#   tspfl_bringup --robot pa                             (all three, and a plan)
# Float parameters are written as floats (1.0): an int is refused for a double.
/**:
  ros__parameters:
    use_sim_time: true            # every node follows the simulator's /clock
    robot.pattern: PA           # base joint first; P passive, A actuated

# The planner's search settings for this robot (docs/planner.md).
planner:
  ros__parameters:
    seed: 1                           # used when a request leaves its seed at 0
    attempts: 4                       # searches with seeds seed, seed+1, ... until a plan passes both checks
    search.task: theta_com            # task space: 'com_polar' (theta_com, r_com), 'theta_com' or 'theta_end'
    search.depth_limit: 200           # D, largest search depth (steps of step_duration)
    search.action_half_width: [1.5]   # rad/s^2 and m/s^2 per task coordinate: half width of the action grid
    search.max_time: 120.0            # s, default wall-clock budget of one search
    # goal level 4 (balanced): the refinement to the upright at rest
    # (docs/planner.md). The straight-line guess first: the search's plans
    # wind their joints, and from them the unwound solve did not converge.
    refine.guesses: [plan, linear, search]  # warm starts tried in order ('plan': a re-plan from near the last plan)

sim:
  ros__parameters:
    use_sim_time: false           # the simulator is the clock
    initial_position: [0.0, 0.0]   # rad, relative joint angles (hanging at rest)
    initial_velocity: [0.0, 0.0]   # rad/s

controller:
  ros__parameters:
    replan.error_threshold: [1.0]   # rad (and m) per task coordinate: |y_d - y| above it ...
