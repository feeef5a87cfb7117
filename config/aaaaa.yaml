# tspfl parameters for AAAAA: fully actuated (a reference: every joint has a motor).
# Every link 2 kg, 0.2 m, 0.05 kg m^2 about its own centre of mass, 2 N m
# torque limit (the paper's robot, Section IV).
#
# One file for every node: `/**` holds what all nodes share (the robot and
# sim time), then one section per node name. Only what differs from the
# nodes' own defaults is written here; every parameter, with its units,
# range and default: docs/parameters.md.
#   ros2 run tspfl_sim sim_node --ros-args --params-file config/aaaaa.yaml
#   sim_node --ros-args --params-file config/aaaaa.yaml     (pip-only path)
#   tspfl_bringup --robot aaaaa                             (all three, and a plan)
# Float parameters are written as floats (1.0): an int is refused for a double.
/**:
  ros__parameters:
    use_sim_time: true            # every node follows the simulator's /clock
    robot.pattern: AAAAA           # base joint first; P passive, A actuated

# The planner's search settings for this robot (docs/planner.md).
planner:
  ros__parameters:
    seed: 1                               # used when a request leaves its seed at 0
    search.energy: com                    # E in the metric: 'total' (the paper's) or 'com' (the COM's motion alone: whirling links do not count)
    search.max_time: 180.0                # s, wall-clock budget of a request (all attempts together)
    # goal level 4 (balanced): the refinement to the upright at rest
    # (docs/planner.md). The straight-line guess first: the search's plans
    # wind their joints, and from them the unwound solve did not converge.
    refine.guesses: [plan, linear, search]  # warm starts tried in order ('plan': a re-plan from near the last plan)
    refine.linear_duration: 10.0          # s, horizon of the straight-line guess (fewer IPOPT iterations than 8 s)

sim:
  ros__parameters:
    use_sim_time: false           # the simulator is the clock
    initial_position: [0.0, 0.0, 0.0, 0.0, 0.0]   # rad, relative joint angles (hanging at rest)
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0]   # rad/s
