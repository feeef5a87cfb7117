# State of the controller node (/controller_state), published every
# state_period of sim time (a parameter; 0 = every control cycle) and on
# every change of mode. Organized as reference / feedback / error / output,
# like control_msgs/JointTrajectoryControllerState. Task-space arrays are in
# the order of task_coordinate_names, entry i in the unit
# task_coordinate_units[i] (written unit_i); joint arrays in the order of
# joint_names.

uint8 MODE_IDLE=0                 # no plan to track: commands zero torque
uint8 MODE_TRACKING=1             # tracking the current plan
uint8 MODE_HOLDING=2              # the plan has ended: holding its last target
uint8 MODE_SAFE_ZERO=3            # zero torque for safety (stale joint states, rank-degenerate Jbar, non-finite state, the chain left the hold's region): see status
uint8 MODE_BALANCING=4            # the plan has ended at the upright: balancing there with the plan's hold gain

std_msgs/Header header            # [-] stamp: stamp of the joint state this cycle used (sim time under use_sim_time)
uint8 mode                        # [-] one of MODE_*
string status                     # [-] human-readable reason for the mode, e.g. why the torque is zero
string[] joint_names              # [-] joint order of the joint arrays below
string[] task_coordinate_names    # [-] order of the task-space arrays below, e.g. ["theta_com", "r_com"]
string[] task_coordinate_units    # [-] SI unit of each task coordinate, e.g. ["rad", "m"]
builtin_interfaces/Duration plan_time   # [s] time along the tracked plan (time_from_start of the reference)
uint32 replan_count               # [1] plans received from re-planning since the controller started
uint32 replan_attempts            # [1] re-plan requests sent since the controller started (answered or not)
bool replan_pending               # [-] a re-plan request is in flight
float64 compute_time              # [s] CPU time of this cycle's control step, from taking the joint state to the command sent (thread CPU time: not inflated by other processes)

# reference
float64[] y_desired               # [unit_i] y_d
float64[] y_desired_dot           # [unit_i/s] y_d'
float64[] y_desired_ddot          # [unit_i/s^2] y_d''

# feedback
float64[] position                # [rad] measured relative joint angles q (the /joint_states received)
float64[] velocity                # [rad/s] measured joint velocities q'
float64[] y                       # [unit_i] y = f(q)
float64[] y_dot                   # [unit_i/s] y' = J q'
string estimator                  # [-] what the law saw of the joint states: 'none' (the measurement), 'lowpass' or 'ekf' (estimator.kind)
float64[] estimated_position      # [rad] the joint angles the law used: the estimate at the time the command acts (= position with estimator 'none' and no delays)
float64[] estimated_velocity      # [rad/s] the joint velocities the law used

# error
float64[] y_error                 # [unit_i] y_d - y
float64[] y_dot_error             # [unit_i/s] y_d' - y'

# output
float64[] v                       # [unit_i/s^2] commanded task acceleration: v = y_d'' - K (x - x_d) with the plan's feedback gains (plan_feedback), else v = y_d'' + Kd (y_d' - y') + Kp (y_d - y)
bool plan_feedback                # [-] v came from the plan's own feedback gains (a time-varying LQR), not from PD on y
float64[] effort_requested        # [N m] torque the law asked for, before clipping (0 on passive joints)
float64[] effort                  # [N m] torque commanded after clipping to the limits (0 on passive joints)
bool[] saturated                  # [-] per joint: the torque was clipped this cycle
float64 rank_margin               # [units of Jbar] smallest singular value of Jbar (rank condition (5))
float64 rank_threshold            # [units of Jbar] below this the controller treats Jbar as rank-deficient
