//! acrobot_msgs
