# tspfl parameters for PAPAP: alternating: passive joints 1, 3 and 5, actuated 2 and 4.
# Every link 2 kg, 0.2 m, 0.05 kg m^2 about its own centre of mass, 2 N m
# torque limit (the paper's robot, Section IV).
#
# One file for every node. `/**` holds what all nodes share (the robot and
# sim time); then one section per node name: planner, sim, controller.
#   ros2 run tspfl_sim sim_node --ros-args --params-file config/papap.yaml
#   sim_node --ros-args --params-file config/papap.yaml     (pip-only path)
#   tspfl_bringup --robot papap                             (all three, and a plan)
# Float parameters are written as floats (1.0): an int is refused for a double.
/**:
  ros__parameters:
    use_sim_time: true            # every node follows the simulator's /clock
    robot.pattern: PAPAP           # base joint first; P passive, A actuated
    robot.mass: [2.0]             # kg, one value for all links or one per link
    robot.length: [0.2]           # m, joint to joint
    robot.inertia: [0.05]         # kg m^2, about each link's own centre of mass
    robot.com_distance: [0.0]     # m, joint to link COM; [0.0] = half of each length
    robot.torque_limit: [2.0]     # N m, one value for all actuated joints or one per actuated joint
    robot.position_limit: [0.0]   # rad, |q_i| limit; [0.0] = unlimited
    robot.gravity: 9.81           # m/s^2
    robot.urdf_file: ""           # a URDF planar chain instead of the above ("" = use them)

# The planner's settings (search.* above all) are tuned by the planner's
# maintainers; every parameter, with units and defaults: docs/parameters.md.
# verify.control_period and verify.gains.* should equal the controller's
# control_period and gains.*: the plan's closed-loop check runs the same law, and the
# plan's feedback gains are designed for that law at that period (the controller warns
# when its control_period differs from a plan's feedback period).
planner:
  ros__parameters:
    seed: 1                               # used when a request leaves its seed at 0
    attempts: 3                           # searches with seeds seed, seed+1, ... until a plan passes both checks
    search.task: com_polar                # task space: 'com_polar' (theta_com, r_com), 'theta_com' or 'theta_end'
    search.actions_per_dim: 11            # N, task accelerations per task coordinate
    search.depth_limit: 65                # D, largest search depth (steps of step_duration)
    search.branching: 2.0                 # K: leaves kept per depth B = K N^p when nodes_per_depth = 0
    search.nodes_per_depth: 0             # B, leaves kept per depth (0 = K N^p)
    search.step_duration: 0.15            # s, dT: how long each action is held
    search.integrator: dopri5             # 'dopri5' (Dormand-Prince 5(4), error-controlled) or 'rk4' (fixed substeps)
    search.tolerance: 3.0e-05             # rad and rad/s, dopri5's largest local error per step
    search.substep: 0.03                  # s, longest integration step inside dT
    search.substep_angle: 0.25            # rad a joint may turn in one RK4 step (rk4 only)
    search.law: min_torque                # 'min_torque' (Theorem 2, least-torque null space) or 'min_norm' (Theorem 1, the paper's)
    search.action_grid: least_torque      # 'least_torque' (grid centred per node on its least-torque action) or 'fixed' (the paper's)
    search.action_half_width: [1.5, 1.0]  # rad/s^2 and m/s^2 per task coordinate: half width of the action grid
    search.damping: 0.0001                # lambda of the damped pseudo-inverse near rank loss
    search.torque_margin: 0.0             # fraction of each torque limit held back for feedback, in [0, 1)
    search.pruning_alpha: 0.25            # alpha of Algorithm 2, in (0, 1]
    search.energy_weight: 1.0             # metric weight of |E - E_goal| / E_goal
    search.energy: com                    # E in the metric: 'total' (the paper's) or 'com' (the COM's motion alone: whirling links do not count)
    search.posture_weight: 0.05           # metric weight of the base-weighted |q_i| / pi, i >= 2
    search.whirl_limit: false             # forbid |q_i| > pi (i >= 2) along every step
    search.max_joint_speed: 0.0           # rad/s, forbid faster joints along every step (0 = no limit)
    search.max_time: 180.0                # s, wall-clock budget of a request (all attempts together)
    search.goal_headroom: 0.5             # the search aims at theta_tolerance * (1 - this)
    search.evaluation: lazy               # 'all' (the paper's: every child simulated and goal-tested) or 'lazy' (only the children Algorithm 2 could keep)
    search.goal_weight: 0.0               # metric weight of COM angle and r_com near the goal energy
    search.internal_weight: 0.0           # metric weight of (E - E_com) / E_goal: the links' motion about the COM
    goal.level: 1                         # goal level planned for by default: 1, 2, 3 or 4 (balanced)
    goal.theta_tolerance: 0.1             # rad, |theta_com - pi| accepted as upright
    goal.radius_fraction: 0.8             # of the straight chain r_com, least accepted r_com
    goal.straight_tolerance: 0.3          # rad, |q_i| (i >= 2) accepted as straight (level 3)
    goal.speed_tolerance: 1.0             # rad/s, |q_i'| accepted as slow (level 3)
    verify.fine_step: 0.001               # s, Pinocchio RK4 step of both plan checks
    verify.segment_tolerance: 0.005       # rad and rad/s, allowed knot mismatch of a segment
    verify.closed_loop: true              # run the closed-loop check before answering
    verify.control_period: 0.002          # s, tracking-law period in the closed-loop check
    verify.hold: 0.5                      # s, time after the plan kept in the closed-loop check
    verify.gains.kp: 100.0                # 1/s^2, PD on the task coordinates y (closed-loop check)
    verify.gains.kd: 20.0                 # 1/s, PD on y
    verify.gains.kp_joint: 100.0          # 1/s^2, null-space PD toward the planned actuated joints
    verify.gains.kd_joint: 20.0           # 1/s, null-space PD toward the planned actuated joints
    verify.gains.feedforward: true        # add the plan's torque as feed-forward
    verify.gains.damping: 0.0001          # lambda of the damped pseudo-inverse of Jbar near rank loss
    feedback.enabled: true                # design each plan's own feedback: a time-varying LQR on the whole state (check (b) and the controller use it along the plan instead of PD on y)
    feedback.q_weight: 10.0               # 1/rad^2, LQR cost of joint-angle error
    feedback.dq_weight: 1.0               # s^2/rad^2, LQR cost of joint-rate error
    feedback.torque_weight: 1.0           # 1/(N m)^2, LQR cost of the torque the feedback adds
    feedback.regularization: 1.0e-06      # LQR cost of the task acceleration itself
    # goal level 4 (balanced): the refinement to the upright at rest
    # (docs/planner.md). The straight-line guess first: the search's plans
    # wind their joints, and from them the unwound solve did not converge.
    refine.guesses: [linear, search]      # warm starts tried in order
    refine.linear_duration: 12.0          # s, horizon of the straight-line guess (fewer IPOPT iterations than 8 s)
    balance.hold_time: 10.0               # s of balancing after the plan in the closed-loop check

sim:
  ros__parameters:
    use_sim_time: false           # the simulator is the clock
    mode: lockstep                # lockstep (waits for each command: deterministic) or realtime
    physics_step: 0.001           # s, RK4 step (1 kHz)
    publish_period: 0.002         # s, /joint_states period (500 Hz); a multiple of physics_step
    clock_period: 0.01            # s of sim time between /clock (0 = every publish period)
    initial_position: [0.0, 0.0, 0.0, 0.0, 0.0]   # rad, relative joint angles (hanging at rest)
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0]   # rad/s
    lockstep.resend_period: 0.2   # s of wall time: republish a waiting state this often
    realtime.real_time_factor: 1.0
    realtime.command_timeout: 0.1 # s of sim time without a command -> zero torque (realtime)
    marker_period: 0.04           # s of sim time between /markers (0 = none)
    status_period: 0.5            # s of wall time between /sim/status
    report_period: 1.0            # s of wall time: one warning per kind of refused command at most
    frame_id: base_link

controller:
  ros__parameters:
    control_period: 0.002         # s of sim time (500 Hz)
    auto_start: true              # track a plan as soon as it arrives on /plan
    joint_state_timeout: 0.5      # s of wall time without /joint_states -> zero torque
    state_period: 0.01            # s of sim time between /controller_state (0 = every cycle)
    target_period: 0.04           # s of sim time between /task_target
    gains.kp: [100.0]             # 1/s^2, PD on y (one value or one per task coordinate)
    gains.kd: [20.0]              # 1/s
    gains.kp_joint: 100.0         # 1/s^2, null-space PD toward the planned actuated joints
    gains.kd_joint: 20.0          # 1/s
    gains.feedforward: true       # add the plan's torque
    gains.plan_feedback: true     # along a plan with feedback gains, v = y_d'' - K (x - x_d) instead of PD on y
    gains.damping: 0.0001         # damped pseudo-inverse of Jbar near rank loss
    gains.rank_threshold: 1.0e-06 # sigma_min(Jbar) below this counts as rank loss
    safety.rank_grace: 0.1        # s of sim time with rank loss before zero torque
    replan.enabled: true
    replan.error_threshold: [1.0, 0.15]   # rad (and m) per task coordinate: |y_d - y| above it ...
    replan.error_duration: 0.3    # s of sim time ... for this long -> re-plan
    replan.saturation_fraction: 1.0   # share of saturated cycles within replan.window -> re-plan
    replan.window: 0.5            # s of sim time
    replan.min_interval: 2.0      # s of sim time between requests
    replan.max_attempts: 5
    replan.max_planning_time: 20.0   # s of wall time per re-plan (0 = planner default)
    replan.goal_level: 0          # 0 = the current plan's
    replan.hold_simulation: false # lockstep only (the bringup sets it in lockstep)
    replan.timeout: 120.0         # s of wall time
    replan.service: /plan_swing_up
