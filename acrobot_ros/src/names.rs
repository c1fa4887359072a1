//! ROS names → DDS names (the rmw conventions), and the default topic names of
//! the node graph.
//!
//! * topic `/a/b` → DDS topic `rt/a/b`;
//! * type `pkg/msg/Type` → DDS type `pkg::msg::dds_::Type_`.

use ros2_client::{MessageTypeName, Name};

use crate::error::{Result, RosError};

/// `/joint_states` (sensor_msgs/msg/JointState).
/// Node log lines (`rcl_interfaces/msg/Log`).
pub const ROSOUT: &str = "/rosout";
/// The URDF (`std_msgs/msg/String`, transient local), as robot_state_publisher publishes it.
pub const ROBOT_DESCRIPTION: &str = "/robot_description";
pub const JOINT_STATES: &str = "/joint_states";
/// The moving joints' transforms (`tf2_msgs/msg/TFMessage`), one message per joint state.
pub const TF: &str = "/tf";
/// The fixed transforms (`tf2_msgs/msg/TFMessage`, transient local, keep last 1).
pub const TF_STATIC: &str = "/tf_static";
/// `/clock` (rosgraph_msgs/msg/Clock).
pub const CLOCK: &str = "/clock";
/// `/acrobot/effort` (std_msgs/msg/Float64): the torque command the simulator applies.
pub const EFFORT: &str = "/acrobot/effort";
/// `/acrobot/status` (acrobot_msgs/msg/ControllerStatus): the lockstep companion of [`EFFORT`].
pub const EFFORT_STATUS: &str = "/acrobot/status";
/// `/simulator/status` (acrobot_msgs/msg/SimulatorStatus): the real-time simulator's timing and staleness.
pub const SIMULATOR_STATUS: &str = "/simulator/status";
/// `/hybrid/status` (acrobot_msgs/msg/HybridStatus).
pub const HYBRID_STATUS: &str = "/hybrid/status";

/// Joint names in `/joint_states`.
pub const JOINT_NAMES: [&str; 2] = ["shoulder", "elbow"];

fn check_topic(ros_topic: &str) -> Result<()> {
    let ok = ros_topic.starts_with('/')
        && ros_topic.len() > 1
        && !ros_topic.ends_with('/')
        && !ros_topic.contains("//")
        && ros_topic.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
        && ros_topic.split('/').skip(1).all(|p| !p.is_empty() && !p.starts_with(|c: char| c.is_ascii_digit()));
    if ok {
        Ok(())
    } else {
        Err(RosError::Settings { node: "-".into(), reason: format!("`{ros_topic}` is not an absolute ROS topic name") })
    }
}

/// `/a/b` → `rt/a/b`.
pub fn dds_topic_name(ros_topic: &str) -> Result<String> {
    check_topic(ros_topic)?;
    Ok(format!("rt{ros_topic}"))
}

/// Split `pkg/msg/Type` (or `pkg/Type`) into (pkg, Type).
pub fn split_type(ros_type: &str) -> Result<(&str, &str)> {
    let parts: Vec<&str> = ros_type.split('/').collect();
    let bad = || RosError::Settings {
        node: "-".into(),
        reason: format!("`{ros_type}` is not a ROS message type name (pkg/msg/Type)"),
    };
    let (pkg, ty) = match parts.as_slice() {
        [p, "msg", t] => (*p, *t),
        [p, t] => (*p, *t),
        _ => return Err(bad()),
    };
    if pkg.is_empty() || ty.is_empty() {
        return Err(bad());
    }
    Ok((pkg, ty))
}

/// `pkg/msg/Type` → `pkg::msg::dds_::Type_`.
pub fn dds_type_name(ros_type: &str) -> Result<String> {
    let (pkg, ty) = split_type(ros_type)?;
    Ok(format!("{pkg}::msg::dds_::{ty}_"))
}

/// ros2-client's type name for `pkg/msg/Type`.
pub fn message_type_name(ros_type: &str) -> Result<MessageTypeName> {
    let (pkg, ty) = split_type(ros_type)?;
    Ok(MessageTypeName::new(pkg, ty))
}

/// ros2-client's `Name` for an absolute topic.
pub fn topic_name(ros_topic: &str) -> Result<Name> {
    check_topic(ros_topic)?;
    Name::parse(ros_topic)
        .map_err(|e| RosError::Settings { node: "-".into(), reason: format!("topic `{ros_topic}`: {e:?}") })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmw_name_mangling() {
        assert_eq!(dds_topic_name("/joint_states").unwrap(), "rt/joint_states");
        assert_eq!(dds_topic_name("/rl/ppo/effort").unwrap(), "rt/rl/ppo/effort");
        assert_eq!(dds_type_name("sensor_msgs/msg/JointState").unwrap(), "sensor_msgs::msg::dds_::JointState_");
        assert_eq!(message_type_name("std_msgs/msg/Float64").unwrap().dds_msg_type(), "std_msgs::msg::dds_::Float64_");
        for bad in ["joint_states", "/", "/a//b", "/a/", "/a b", "/1x"] {
            assert!(dds_topic_name(bad).is_err(), "{bad}");
        }
        assert!(dds_type_name("JointState").is_err());
    }
}
