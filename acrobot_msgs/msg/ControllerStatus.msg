# Status of one controller answer. A controller node publishes one of these next to every
# effort command it sends; the effort here is the torque it published on its effort topic.

# solver_status values (same names as acrobot_sim::SolverStatus).
uint8 SOLVER_NOT_APPLICABLE=0
uint8 SOLVER_SOLVED=1
uint8 SOLVER_ALMOST_SOLVED=2
uint8 SOLVER_MAX_ITERATIONS=3
uint8 SOLVER_MAX_TIME=4
uint8 SOLVER_INFEASIBLE=5
uint8 SOLVER_NUMERICAL_ERROR=6
uint8 SOLVER_FALLBACK=7
uint8 SOLVER_INVALID_INPUT=8

# header.stamp: when the answer was computed (simulation time when /clock is used).
std_msgs/Header header

# Controller name, e.g. "lqr", "mpc", "rl/ppo".
string controller

# Controller mode, e.g. "balance", "track", "swingup".
string mode

# Commanded elbow torque [N m].
float64 effort

# header.stamp of the sensor_msgs/JointState this answer was computed from.
builtin_interfaces/Time state_stamp

# Number of answers this controller published before this one (0 for the first).
# (Not named `sequence`: that is a reserved IDL keyword, and rosidl goes through IDL.)
uint64 seq

# Wall time spent computing this answer [s] (0 for static feedback laws).
float64 solve_time

# One of the SOLVER_* values above, and its snake_case name (e.g. "solved", "not_applicable").
uint8 solver_status
string solver_status_name
