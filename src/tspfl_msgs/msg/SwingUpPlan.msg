# A swing-up plan: the answer of /plan_swing_up, also published on /plan
# (transient-local, so a late controller still receives the last plan).
#
# Index k of joint_trajectory.points and of task_space_trajectory.points
# describes the same instant (same time_from_start).

# Goal levels (each includes the ones below it).
int32 GOAL_LEVEL_NONE=0           # no goal level reached
int32 GOAL_LEVEL_COM_UPRIGHT=1    # theta_com within tolerance of pi and r_com >= 0.8 of its straight-chain value
int32 GOAL_LEVEL_NO_WHIRL=2       # level 1, and every relative joint within +-pi on the unwound angle (no link whirled a full turn)
int32 GOAL_LEVEL_STRAIGHT=3       # level 2, and nearly straight (|q_i| below a tolerance for i >= 2) and slow
int32 GOAL_LEVEL_BALANCED=4       # level 3, and the plan ends at the upright straight equilibrium at rest (every absolute link angle within 0.01 rad of pi mod 2 pi, every rate below 0.05 rad/s); the controller then holds it (hold_* below)

# What feedback_gains act on.
uint8 FEEDBACK_TASK_ACCELERATION=0   # the task acceleration v; the task-space PFL law turns v into torque
uint8 FEEDBACK_JOINT_TORQUE=1        # the actuated joint torques directly (plans refined to the upright, where the task Jacobian loses rank)

std_msgs/Header header            # [-] stamp: when the plan was made (planner clock; sim time under use_sim_time); frame_id: frame of the pivot
string joint_pattern              # [-] one letter per joint, base first: P passive, A actuated, e.g. "PAAAA"
string[] joint_names              # [-] joint names in pattern order (same as joint_trajectory.joint_names)
float64[] torque_limits           # [N m] per joint in pattern order, 0 on passive joints: the limits the plan respects
float64 torque_margin             # [1] fraction of torque_limits held back for feedback: the plan uses at most (1 - torque_margin) * torque_limits
int64 seed                        # [-] seed of the random pruning that produced this plan
int32 goal_level_requested        # [-] GOAL_LEVEL_* the planner searched for

# Positions q [rad] (relative joint angles), velocities q' [rad/s],
# accelerations q'' [rad/s^2], effort = planned torque [N m] applied from this
# point until the next (exactly 0 on passive joints), time_from_start [s]
# after the start state. joint_trajectory.header equals header.
trajectory_msgs/JointTrajectory joint_trajectory   # [rad, rad/s, rad/s^2, N m, s] the plan in joint space

TaskSpaceTrajectory task_space_trajectory          # [unit_i, unit_i/s, unit_i/s^2, s] y, y', y'' of the plan
float64 feedback_period                            # [s] each feedback gain is held this long, gain i from i * feedback_period (0: the plan has none, the controller uses PD on y)
uint8 feedback_kind                                # [-] FEEDBACK_*: what feedback_gains act on
float64[] feedback_gains                           # [unit_i/s^2 per rad, unit_i/s^2 per rad/s] (FEEDBACK_TASK_ACCELERATION) row-major (k, p, 2n): v = y'' planned - K_i [q - q_planned; q' - q'_planned]; [N m/rad, N m s/rad] (FEEDBACK_JOINT_TORQUE) row-major (k, l, 2n), l actuated joints in pattern order: tau = tau planned - K_i [q - q_planned; q' - q'_planned]. k = one gain per feedback_period of the plan, columns [q; q'] in joint_trajectory.joint_names order: a time-varying LQR the planner designed for this plan

# Holding the upright after the plan (GOAL_LEVEL_BALANCED plans; empty and 0 otherwise).
float64[] hold_position                            # [rad] (n) the equilibrium held after the plan: its last joint angles (the 2 pi branch it arrived on), at rest
float64[] hold_gain                                # [N m/rad, N m s/rad] row-major (l, 2n), l actuated joints in pattern order: tau = -K [q - hold_position; q'], the infinite-horizon discrete LQR of the upright
float64 hold_period                                # [s] the control period hold_gain was designed for
float64 hold_region                                # [rad, rad/s] the controller balances while every |q_i - hold_position_i| and every |q_i'| stays below this; beyond it the chain has left the hold's region
PlannerStatistics statistics                       # [-] what the search did and where the plan ends
PlanVerification verification                      # [-] the independent checks of the plan
