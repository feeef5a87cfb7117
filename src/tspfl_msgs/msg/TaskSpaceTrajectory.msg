# A trajectory in a task space y = f(q): the task coordinates, their rates
# and accelerations over time. Units are per coordinate (coordinate_units).

string task_space               # [-] name of the task space, e.g. "com_polar" for (theta_com, r_com)
string[] coordinate_names       # [-] one name per task coordinate, e.g. ["theta_com", "r_com"]
string[] coordinate_units       # [-] SI unit of each coordinate, e.g. ["rad", "m"]
TaskSpacePoint[] points         # [unit_i, unit_i/s, unit_i/s^2, s] knots in increasing time_from_start
