//! acrobot_viz
