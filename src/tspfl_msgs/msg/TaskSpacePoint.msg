# One knot of a task-space trajectory y(t) = f(q(t)).
#
# Entry i of every array belongs to TaskSpaceTrajectory.coordinate_names[i]
# and is in the unit TaskSpaceTrajectory.coordinate_units[i] (written unit_i
# below; e.g. rad for theta_com, m for r_com), per second for y_dot and per
# second squared for y_ddot.

float64[] y                                   # [unit_i] task coordinates y = f(q)
float64[] y_dot                               # [unit_i/s] task velocities y' = J q'
float64[] y_ddot                              # [unit_i/s^2] task accelerations y''
builtin_interfaces/Duration time_from_start   # [s] time of this knot after the trajectory's start
