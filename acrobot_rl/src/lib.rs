//! acrobot_rl
