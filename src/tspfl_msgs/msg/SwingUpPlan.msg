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
float64[] feedback_gains                           # [unit_i/s^2 per rad, unit_i/s^2 per rad/s] row-major (k, p, 2n), k = len / (p 2n) = one per period of the plan, columns [q; q'] in joint_trajectory.joint_names order: along the plan v = y'' planned - K_i [q - q_planned; q' - q'_planned], a time-varying LQR the planner designed for this plan
PlannerStatistics statistics                       # [-] what the search did and where the plan ends
PlanVerification verification                      # [-] the independent checks of the plan
