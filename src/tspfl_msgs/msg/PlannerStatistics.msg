# What one run of the swing-up search did, and where its plan ends.
# Angles follow the project convention: q_i relative joint angles, q = 0
# hanging at rest; theta_com = pi is the centre of mass straight above the pivot.

int64 nodes_simulated            # [1] children simulated over the whole search (one step of duration dT each)
int64[] nodes_kept_per_depth     # [1] leaves kept after pruning, index d-1 for depth d = 1 .. depth_reached
int64 depth_reached              # [1] depth of the returned node: number of steps dT from the start state
float64 step_duration            # [s] dT, the duration of one search step
float64 planning_time            # [s] wall-clock time of search plus verification
float64 final_goal_error         # [rad] |theta_com - pi| at the end of the plan, wrapped to [0, pi]
float64 final_r_com_ratio        # [1] r_com at the end of the plan divided by its straight-chain value
float64 final_energy_error       # [J] total energy at the end of the plan minus that of the upright straight chain at rest
int32 goal_level_reached         # [-] SwingUpPlan.GOAL_LEVEL_* met at the end of the plan
float64[] joint_winding          # [rad] per joint, the unwrapped angle q_i at the end of the plan (not reduced mod 2 pi)
float64[] max_joint_winding      # [rad] per joint, the largest |q_i| along the plan on the unwrapped angle
float64 com_angle_range          # [rad] range of the unwound theta_com along the plan (2 pi or more: the COM circled the pivot)

# The refinement to the upright at rest (GOAL_LEVEL_BALANCED requests; empty and 0 otherwise)
string refine_warm_start         # [-] what the optimization started from: "search" (the search's plan) or "linear" (a straight line from the start to the upright)
int32 refine_iterations          # [1] IPOPT iterations over every solve
float64 refine_time              # [s] wall-clock time of the refinement
float64 refine_cost              # [N^2 m^2 s] the optimized cost: dt sum |u|^2 plus the rate term
float64 refine_max_defect        # [rad, rad/s] largest knot defect of the optimized trajectory
