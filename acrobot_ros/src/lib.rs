//! DDS glue for the Acrobot nodes (ros2-client 0.12 on rustdds 0.15).
pub mod controller_node;
pub mod env;
pub mod error;
pub mod launch;
pub mod names;
pub mod node;
pub mod qos;
pub mod raw;
pub mod settings;
pub mod simulator;
pub mod stamp;
pub mod switcher_node;

pub use error::{Result, RosError};
