# Status of the simulator in real-time mode, published with every /joint_states sample (same stamp).
# Sample k (stamp t_k) covers the interval (t_(k-1), t_k] of wall-clock-paced simulation time.

# header.stamp: the stamp of the sensor_msgs/JointState published with this status (t_k).
std_msgs/Header header

# True when the simulator applies zero torque at t_k because no fresh command arrived: the newest
# command answers a state older than the staleness limit (stale_periods control periods).
bool stale

# Seconds of (t_(k-1), t_k] during which zero torque was applied because the command was stale.
float64 stale_time

# The torque applied at t_k [N m] (zero-order hold of the latest fresh command).
float64 effort

# The first answer to each state that arrived in (t_(k-1), t_k]: the state's stamp and the latency
# from that stamp to the arrival of the answer at the simulator [s].
builtin_interfaces/Time[] answered_stamps
float64[] latency

# True when the state stamped t_(k-1) had no answer by t_k (a missed deadline).
bool missed_deadline

# Totals since the start: missed deadlines and periods with stale_time > 0.
uint64 missed_deadlines
uint64 stale_periods
