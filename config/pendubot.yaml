# tspfl parameters for the RealAIGym pendubot (dfki-ric-underactuated-lab
# double_pendulum, design C.1, model 1.1: the robot of the RealAIGym v2
# performance and robustness leaderboards): an actuated base joint with a
# 6 N m limit, a passive elbow, no friction, no motor inertia.
#
# RealAIGym gives each link's inertia about its joint (I1 = 0.031887199591513114,
# I2 = 0.05086984812807257 kg m^2); robot.inertia is about the link's own COM:
# I - m r^2 (bench/robustness_bench.py checks the mass matrix).
#   tspfl_bringup --robot pendubot
#   python bench/robustness_bench.py --robots pendubot
# Float parameters are written as floats (1.0): an int is refused for a double.
/**:
  ros__parameters:
    use_sim_time: true            # every node follows the simulator's /clock
    robot.pattern: AP             # base joint first; P passive, A actuated
    robot.mass: [0.5234602302310271, 0.6255677234174437]        # kg
    robot.length: [0.2, 0.3]                                    # m
    robot.com_distance: [0.2, 0.25569305436052964]              # m, joint to COM
    robot.inertia: [0.010948790382272026, 0.009970894693799519]  # kg m^2 about the COM
    robot.torque_limit: [6.0]     # N m, the base joint

# The planner's search settings for this robot (docs/planner.md).
planner:
  ros__parameters:
    seed: 1                           # used when a request leaves its seed at 0
    attempts: 4                       # searches with seeds seed, seed+1, ... until a plan passes both checks
    search.task: theta_com            # task space: 'com_polar' (theta_com, r_com), 'theta_com' or 'theta_end'
    search.depth_limit: 200           # D, largest search depth (steps of step_duration)
    search.action_half_width: [1.5]   # rad/s^2 and m/s^2 per task coordinate: half width of the action grid
    search.max_time: 120.0            # s, default wall-clock budget of one search
    goal.level: 4                     # balanced: the refinement to the upright at rest
    refine.guesses: [plan, linear, search]  # warm starts tried in order ('plan': a re-plan from near the last plan)
    refine.linear_duration: 4.0       # s, horizon of the straight-line guess (the benchmark runs 10 s)

# The controller's estimator (docs/design.md, State estimation): an EKF on
# the chain's dynamics fed positions and velocities. Against the
# positions-only filter it keeps the pendubot balanced under longer
# delays and more pulses, and velocity noise hurts it little
# (bench/robustness_bench.py measures both choices).
controller:
  ros__parameters:
    estimator.kind: ekf

sim:
  ros__parameters:
    use_sim_time: false           # the simulator is the clock
    initial_position: [0.0, 0.0]   # rad, relative joint angles (hanging at rest)
    initial_velocity: [0.0, 0.0]   # rad/s
