# Status of the hybrid switcher, published once per control step next to /acrobot/effort.

# fallback_reason values.
uint8 REASON_NONE=0
uint8 REASON_STALE=1
uint8 REASON_MISSING=2
uint8 REASON_NON_FINITE=3
uint8 REASON_SOLVER_FAILED=4
uint8 REASON_INVALID_STATE=5

# header.stamp: when the switcher answered (simulation time when /clock is used).
std_msgs/Header header

# Hybrid mode chosen by the switching logic, e.g. "swingup", "balance".
string mode

# Name of the candidate whose effort was applied; empty when a fallback torque was applied.
string active_candidate

# The torque published on /acrobot/effort [N m].
float64 effort

# header.stamp of the sensor_msgs/JointState this answer was computed from.
builtin_interfaces/Time state_stamp

# Number of mode switches since the start, and the time of the latest one (zero when none yet).
uint32 switch_count
builtin_interfaces/Time last_switch_stamp

# The candidates known to the switcher, in a fixed order. For each: the age [s] of its latest
# answer relative to header.stamp (negative when it has never answered), and whether that answer
# counts as stale.
string[] candidates
float64[] candidate_age
bool[] candidate_stale

# True when the applied torque is a safe fallback instead of the logic's choice; the reason as one
# of the REASON_* values above, and a human-readable detail (empty when there is no fallback).
bool fallback
uint8 fallback_reason
string fallback_detail
