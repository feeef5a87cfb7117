# The independent checks a plan passed or failed before it was returned:
# (a) segment by segment: from the plan's own state at each knot, its torques
#     reproduce the state at the next knot (Pinocchio, fine step);
# (b) closed loop: the task-space PFL tracking law, tracking the plan on a
#     fine-step simulation with the torque limits enforced.

bool performed                     # [-] false: the checks were not run (nothing below is meaningful)
float64 integration_step           # [s] fine step used by both checks
bool segments_ok                   # [-] (a) passed: every knot within segment_tolerance, torques within limits, passive torques exactly 0
float64 segment_max_error          # [rad, rad/s] largest infinity-norm state error (q and q' together) found at a knot by (a)
float64 segment_tolerance          # [rad, rad/s] tolerance (a) applied to segment_max_error
float64 max_torque_ratio           # [1] largest |tau_i| / tau_limit_i over the plan's actuated joints and knots
bool closed_loop_ok                # [-] (b) passed: the closed-loop run reached the requested goal level
int32 closed_loop_goal_level       # [-] SwingUpPlan.GOAL_LEVEL_* the closed-loop run reached
string message                     # [-] what failed, if anything; empty when both checks passed
float64 hold_duration              # [s] how long (b) balanced the chain after a GOAL_LEVEL_BALANCED plan (0 for other plans)
float64 final_deviation            # [rad] (b) at its end: largest |theta_i - pi| over the absolute link angles (wrapped)
