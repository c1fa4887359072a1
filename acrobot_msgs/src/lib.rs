//! ROS 2 message types of the Acrobot study.
//!
//! * serde structs whose fields follow the `.msg` field order exactly (CDR has no field names, so the
//!   order *is* the wire format): the standard `builtin_interfaces/Time`, `std_msgs/Header`,
//!   `std_msgs/Float64`, `sensor_msgs/JointState`, `rosgraph_msgs/Clock`, `geometry_msgs/{Vector3,
//!   Quaternion, Transform, TransformStamped}` and `tf2_msgs/TFMessage` (`/tf`, `/tf_static`), and
//!   this project's `acrobot_msgs/ControllerStatus`, `acrobot_msgs/HybridStatus` and
//!   `acrobot_msgs/SimulatorStatus`;
//! * [`RosMessage`]: each type's ROS name (`sensor_msgs/msg/JointState`), DDS name
//!   (`sensor_msgs::msg::dds_::JointState_`), `.msg` text and complete definition with dependencies
//!   exactly as rosbag2 writes it into MCAP `ros2msg` schemas (see [`msgdef`]);
//! * [`type_hash`]: each type's REP-2011 type description and RIHS01 hash (`RIHS01_<sha256 hex>`),
//!   what rmw announces in USER_DATA and rosbag2 stores per topic (see [`type_hash`]);
//! * [`to_cdr`] / [`from_cdr`]: CDR_LE with the encapsulation header, the bytes ros2-client/rustdds
//!   put on the wire (see [`cdr`]).
//!
//! One source of truth: the `.msg` files in `msg/` (the rosidl package `acrobot_msgs`, buildable by
//! colcon) and `upstream/<pkg>/msg/` (ROS 2 Jazzy's texts, verbatim) are embedded at build time.
//! With the `ros2` feature every type implements `ros2_client::Message`.

pub mod cdr;
pub mod msgdef;
pub mod type_hash;

pub use cdr::{from_cdr, to_cdr, to_cdr_into, CdrError};
pub use type_hash::{type_description, type_hash, TypeDescription, TypeHashError};

use serde::{de::DeserializeOwned, Deserialize, Serialize};

/// A ROS 2 message type: names, definition texts, and (via serde) its CDR layout.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// Package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Type name, e.g. `JointState`.
    const NAME: &'static str;
    /// Full ROS name, `pkg/msg/Type` (MCAP schema name, rosbag2 topic type).
    const ROS_TYPE: &'static str;
    /// DDS type name, `pkg::msg::dds_::Type_` (what rmw implementations register).
    const DDS_TYPE: &'static str;
    /// The type's own `.msg` text.
    const MSG_TEXT: &'static str;
    /// Complete definition: the `.msg` text, then each dependency after an 80-`=` line and
    /// `MSG: pkg/Type` (rosbag2's `ros2msg` encoding).
    const DEFINITION: &'static str;

    /// [`Self::DEFINITION`] as a function.
    fn definition() -> &'static str {
        Self::DEFINITION
    }

    /// The RIHS01 type hash (see [`type_hash`]).
    fn type_hash() -> Result<String, TypeHashError> {
        type_hash::type_hash(Self::ROS_TYPE)
    }
}

/// Names and definition of one embedded type, for lookups by name (recorder, reader).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TypeInfo {
    pub ros_type: &'static str,
    pub dds_type: &'static str,
    pub definition: &'static str,
}

macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal, $msg_path:literal) => {
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const ROS_TYPE: &'static str = concat!($pkg, "/msg/", $name);
            const DDS_TYPE: &'static str = concat!($pkg, "::msg::dds_::", $name, "_");
            const MSG_TEXT: &'static str = include_str!($msg_path);
            const DEFINITION: &'static str =
                include_str!(concat!(env!("OUT_DIR"), "/defs/", $pkg, "__", $name, ".txt"));
        }
        #[cfg(feature = "ros2")]
        impl ros2_client::Message for $ty {}
    };
}

/// `builtin_interfaces`.
pub mod builtin_interfaces {
    use super::*;

    /// `builtin_interfaces/Time`: `t = sec + nanosec·10⁻⁹` with `0 ≤ nanosec < 10⁹`
    /// (so −1.7 s is `{sec: −2, nanosec: 3·10⁸}`).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }

    /// A time that does not fit `builtin_interfaces/Time`.
    #[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
    pub enum TimeError {
        #[error("time {0} s is not finite")]
        NonFinite(f64),
        #[error("time {0} s is outside the int32 seconds range")]
        OutOfRange(f64),
        #[error("nanosec {0} is not below 1e9")]
        BadNanosec(u32),
    }

    impl Time {
        pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

        /// From nanoseconds: `sec = ⌊n / 10⁹⌋`, `nanosec = n − sec·10⁹` (floor division).
        pub fn from_nanos(nanos: i64) -> Result<Time, TimeError> {
            let sec = nanos.div_euclid(1_000_000_000);
            let nanosec = nanos.rem_euclid(1_000_000_000) as u32;
            let sec = i32::try_from(sec).map_err(|_| TimeError::OutOfRange(nanos as f64 * 1e-9))?;
            Ok(Time { sec, nanosec })
        }

        /// From seconds, rounded to the nearest nanosecond.
        pub fn from_secs_f64(t: f64) -> Result<Time, TimeError> {
            if !t.is_finite() {
                return Err(TimeError::NonFinite(t));
            }
            let nanos = (t * 1e9).round();
            if nanos < i32::MIN as f64 * 1e9 || nanos >= (i32::MAX as f64 + 1.0) * 1e9 {
                return Err(TimeError::OutOfRange(t));
            }
            Time::from_nanos(nanos as i64)
        }

        /// Total nanoseconds (errors when `nanosec ≥ 10⁹`, i.e. a malformed message).
        pub fn to_nanos(&self) -> Result<i64, TimeError> {
            if self.nanosec >= 1_000_000_000 {
                return Err(TimeError::BadNanosec(self.nanosec));
            }
            Ok(self.sec as i64 * 1_000_000_000 + self.nanosec as i64)
        }

        /// Seconds as `f64` (`sec + nanosec·10⁻⁹`, no validation).
        pub fn as_secs_f64(&self) -> f64 {
            self.sec as f64 + self.nanosec as f64 * 1e-9
        }
    }

    ros_message!(Time, "builtin_interfaces", "Time", "../upstream/builtin_interfaces/msg/Time.msg");
}

/// `std_msgs`.
pub mod std_msgs {
    use super::builtin_interfaces::Time;
    use super::*;

    /// `std_msgs/Header`: stamp and coordinate frame.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct Header {
        pub stamp: Time,
        pub frame_id: String,
    }

    impl Header {
        pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
            Self { stamp, frame_id: frame_id.into() }
        }
    }

    /// `std_msgs/Float64`: the effort command topics (`/acrobot/effort`, `/lqr/effort`, ...).
    #[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
    pub struct Float64 {
        pub data: f64,
    }

    ros_message!(Header, "std_msgs", "Header", "../upstream/std_msgs/msg/Header.msg");
    ros_message!(Float64, "std_msgs", "Float64", "../upstream/std_msgs/msg/Float64.msg");

    /// `std_msgs/String` (the `/robot_description` URDF).
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct RosString {
        pub data: String,
    }

    ros_message!(RosString, "std_msgs", "String", "../upstream/std_msgs/msg/String.msg");
}

/// `sensor_msgs`.
pub mod sensor_msgs {
    use super::std_msgs::Header;
    use super::*;

    /// `sensor_msgs/JointState`: per joint name, position, velocity, effort (each array either
    /// as long as `name` or empty).
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct JointState {
        pub header: Header,
        pub name: Vec<String>,
        pub position: Vec<f64>,
        pub velocity: Vec<f64>,
        pub effort: Vec<f64>,
    }

    /// A JointState that breaks the message's own rules.
    #[derive(Debug, Clone, PartialEq, thiserror::Error)]
    pub enum JointStateError {
        #[error("{field} has {len} entries but name has {names} (must be equal or empty)")]
        LengthMismatch { field: &'static str, len: usize, names: usize },
        #[error("{field}[{index}] = {value} is not finite")]
        NonFinite { field: &'static str, index: usize, value: f64 },
        #[error("joint {0:?} not present")]
        MissingJoint(String),
    }

    impl JointState {
        /// Check the array lengths (`len ∈ {0, name.len()}`) and that every value is finite.
        pub fn validate(&self) -> Result<(), JointStateError> {
            let names = self.name.len();
            for (field, v) in [("position", &self.position), ("velocity", &self.velocity), ("effort", &self.effort)] {
                if !v.is_empty() && v.len() != names {
                    return Err(JointStateError::LengthMismatch { field, len: v.len(), names });
                }
                if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(JointStateError::NonFinite { field, index, value });
                }
            }
            Ok(())
        }

        /// Index of the joint called `joint`.
        pub fn index_of(&self, joint: &str) -> Result<usize, JointStateError> {
            self.name.iter().position(|n| n == joint).ok_or_else(|| JointStateError::MissingJoint(joint.to_string()))
        }
    }

    ros_message!(JointState, "sensor_msgs", "JointState", "../upstream/sensor_msgs/msg/JointState.msg");
}

/// `rosgraph_msgs`.
pub mod rosgraph_msgs {
    use super::builtin_interfaces::Time;
    use super::*;

    /// `rosgraph_msgs/Clock`: the simulation time on `/clock`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct Clock {
        pub clock: Time,
    }

    ros_message!(Clock, "rosgraph_msgs", "Clock", "../upstream/rosgraph_msgs/msg/Clock.msg");
}

/// `geometry_msgs` (the parts `/tf` needs).
pub mod geometry_msgs {
    use super::std_msgs::Header;
    use super::*;

    /// `geometry_msgs/Vector3`: a vector (here a translation) [m].
    #[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
    pub struct Vector3 {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    /// `geometry_msgs/Quaternion` `x i + y j + z k + w` (the `.msg` defaults: the identity, `w = 1`).
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }

    impl Default for Quaternion {
        fn default() -> Self {
            Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
        }
    }

    /// `geometry_msgs/Transform`: the child frame's pose in the parent frame, `p_parent = R p_child + t`.
    #[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
    pub struct Transform {
        pub translation: Vector3,
        pub rotation: Quaternion,
    }

    /// `geometry_msgs/TransformStamped`: `header.frame_id` (parent) → `child_frame_id` at `header.stamp`.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct TransformStamped {
        pub header: Header,
        pub child_frame_id: String,
        pub transform: Transform,
    }

    ros_message!(Vector3, "geometry_msgs", "Vector3", "../upstream/geometry_msgs/msg/Vector3.msg");
    ros_message!(Quaternion, "geometry_msgs", "Quaternion", "../upstream/geometry_msgs/msg/Quaternion.msg");
    ros_message!(Transform, "geometry_msgs", "Transform", "../upstream/geometry_msgs/msg/Transform.msg");
    ros_message!(
        TransformStamped,
        "geometry_msgs",
        "TransformStamped",
        "../upstream/geometry_msgs/msg/TransformStamped.msg"
    );
}

/// `tf2_msgs`.
pub mod tf2_msgs {
    use super::geometry_msgs::TransformStamped;
    use super::*;

    /// `tf2_msgs/TFMessage`: the transforms on `/tf` and `/tf_static`.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct TFMessage {
        pub transforms: Vec<TransformStamped>,
    }

    ros_message!(TFMessage, "tf2_msgs", "TFMessage", "../upstream/tf2_msgs/msg/TFMessage.msg");
}

/// `rcl_interfaces` (the part the nodes publish: `/rosout`).
pub mod rcl_interfaces {
    use super::builtin_interfaces::Time;
    use super::*;

    /// `rcl_interfaces/Log`: one node log line on `/rosout` (levels `DEBUG` = 10 … `FATAL` = 50).
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct Log {
        pub stamp: Time,
        pub level: u8,
        pub name: String,
        pub msg: String,
        pub file: String,
        pub function: String,
        pub line: u32,
    }

    impl Log {
        pub const DEBUG: u8 = 10;
        pub const INFO: u8 = 20;
        pub const WARN: u8 = 30;
        pub const ERROR: u8 = 40;
        pub const FATAL: u8 = 50;
    }

    ros_message!(Log, "rcl_interfaces", "Log", "../upstream/rcl_interfaces/msg/Log.msg");
}

/// This package's own messages (`acrobot_msgs/msg/*.msg`).
pub mod msg {
    use super::builtin_interfaces::Time;
    use super::std_msgs::Header;
    use super::*;

    /// `acrobot_msgs/ControllerStatus`: one controller answer (see `msg/ControllerStatus.msg`).
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct ControllerStatus {
        pub header: Header,
        pub controller: String,
        pub mode: String,
        pub effort: f64,
        pub state_stamp: Time,
        pub seq: u64,
        pub solve_time: f64,
        pub solver_status: u8,
        pub solver_status_name: String,
    }

    impl ControllerStatus {
        pub const SOLVER_NOT_APPLICABLE: u8 = 0;
        pub const SOLVER_SOLVED: u8 = 1;
        pub const SOLVER_ALMOST_SOLVED: u8 = 2;
        pub const SOLVER_MAX_ITERATIONS: u8 = 3;
        pub const SOLVER_MAX_TIME: u8 = 4;
        pub const SOLVER_INFEASIBLE: u8 = 5;
        pub const SOLVER_NUMERICAL_ERROR: u8 = 6;
        pub const SOLVER_FALLBACK: u8 = 7;
        pub const SOLVER_INVALID_INPUT: u8 = 8;

        /// `(code, snake_case name)` of every solver status, in code order.
        pub const SOLVER_STATUS_NAMES: [(u8, &'static str); 9] = [
            (0, "not_applicable"),
            (1, "solved"),
            (2, "almost_solved"),
            (3, "max_iterations"),
            (4, "max_time"),
            (5, "infeasible"),
            (6, "numerical_error"),
            (7, "fallback"),
            (8, "invalid_input"),
        ];

        /// The code of a snake_case solver status name (`acrobot_sim::SolverStatus::as_str`).
        pub fn solver_status_code(name: &str) -> Option<u8> {
            Self::SOLVER_STATUS_NAMES.iter().find(|(_, n)| *n == name).map(|(c, _)| *c)
        }

        /// The name of a solver status code.
        pub fn solver_status_name_of(code: u8) -> Option<&'static str> {
            Self::SOLVER_STATUS_NAMES.get(code as usize).map(|(_, n)| *n)
        }
    }

    /// `acrobot_msgs/HybridStatus`: the switcher's decision per step (see `msg/HybridStatus.msg`).
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct HybridStatus {
        pub header: Header,
        pub mode: String,
        pub active_candidate: String,
        pub effort: f64,
        pub state_stamp: Time,
        pub switch_count: u32,
        pub last_switch_stamp: Time,
        pub candidates: Vec<String>,
        pub candidate_age: Vec<f64>,
        pub candidate_stale: Vec<bool>,
        pub fallback: bool,
        pub fallback_reason: u8,
        pub fallback_detail: String,
    }

    impl HybridStatus {
        pub const REASON_NONE: u8 = 0;
        pub const REASON_STALE: u8 = 1;
        pub const REASON_MISSING: u8 = 2;
        pub const REASON_NON_FINITE: u8 = 3;
        pub const REASON_SOLVER_FAILED: u8 = 4;
        pub const REASON_INVALID_STATE: u8 = 5;
    }

    ros_message!(ControllerStatus, "acrobot_msgs", "ControllerStatus", "../msg/ControllerStatus.msg");
    /// `acrobot_msgs/SimulatorStatus`: the real-time simulator's timing per published state
    /// (see `msg/SimulatorStatus.msg`).
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct SimulatorStatus {
        pub header: Header,
        pub stale: bool,
        pub stale_time: f64,
        pub effort: f64,
        pub answered_stamps: Vec<Time>,
        pub latency: Vec<f64>,
        pub missed_deadline: bool,
        pub missed_deadlines: u64,
        pub stale_periods: u64,
    }

    ros_message!(HybridStatus, "acrobot_msgs", "HybridStatus", "../msg/HybridStatus.msg");
    ros_message!(SimulatorStatus, "acrobot_msgs", "SimulatorStatus", "../msg/SimulatorStatus.msg");
}

pub use builtin_interfaces::Time;
pub use geometry_msgs::{Quaternion, Transform, TransformStamped, Vector3};
pub use msg::{ControllerStatus, HybridStatus, SimulatorStatus};
pub use rcl_interfaces::Log;
pub use rosgraph_msgs::Clock;
pub use sensor_msgs::JointState;
pub use std_msgs::{Float64, Header, RosString};
pub use tf2_msgs::TFMessage;

fn info<T: RosMessage>() -> TypeInfo {
    TypeInfo { ros_type: T::ROS_TYPE, dds_type: T::DDS_TYPE, definition: T::DEFINITION }
}

/// Every embedded type.
pub fn all_types() -> [TypeInfo; 15] {
    [
        info::<Time>(),
        info::<Header>(),
        info::<Float64>(),
        info::<RosString>(),
        info::<JointState>(),
        info::<Clock>(),
        info::<Log>(),
        info::<Vector3>(),
        info::<Quaternion>(),
        info::<Transform>(),
        info::<TransformStamped>(),
        info::<TFMessage>(),
        info::<ControllerStatus>(),
        info::<HybridStatus>(),
        info::<SimulatorStatus>(),
    ]
}

/// `(package, Type, .msg text)` of every embedded type (the inputs of [`type_hash`]).
pub fn all_msg_texts() -> [(&'static str, &'static str, &'static str); 15] {
    fn t<T: RosMessage>() -> (&'static str, &'static str, &'static str) {
        (T::PACKAGE, T::NAME, T::MSG_TEXT)
    }
    [
        t::<Time>(),
        t::<Header>(),
        t::<Float64>(),
        t::<RosString>(),
        t::<JointState>(),
        t::<Clock>(),
        t::<Log>(),
        t::<Vector3>(),
        t::<Quaternion>(),
        t::<Transform>(),
        t::<TransformStamped>(),
        t::<TFMessage>(),
        t::<ControllerStatus>(),
        t::<HybridStatus>(),
        t::<SimulatorStatus>(),
    ]
}

/// Look a type up by ROS name (`pkg/msg/Type` or `pkg/Type`) or DDS name (`pkg::msg::dds_::Type_`).
pub fn type_info(name: &str) -> Option<TypeInfo> {
    all_types().into_iter().find(|t| {
        t.ros_type == name
            || t.dds_type == name
            || msgdef::split_type_name(name).is_ok_and(|(p, n)| t.ros_type == format!("{p}/msg/{n}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert_eq!(JointState::ROS_TYPE, "sensor_msgs/msg/JointState");
        assert_eq!(JointState::DDS_TYPE, "sensor_msgs::msg::dds_::JointState_");
        assert_eq!(
            type_info("acrobot_msgs/HybridStatus").map(|t| t.dds_type),
            Some("acrobot_msgs::msg::dds_::HybridStatus_")
        );
        assert_eq!(type_info("nope/msg/X"), None);
    }

    #[test]
    fn definitions_start_with_own_text_and_list_each_dependency_once() {
        let d = JointState::DEFINITION;
        assert!(d.starts_with(JointState::MSG_TEXT));
        assert_eq!(d.matches("\nMSG: ").count(), 2);
        let h = d.find("MSG: std_msgs/Header\n").unwrap();
        let t = d.find("MSG: builtin_interfaces/Time\n").unwrap();
        assert!(h < t, "Header's dependency Time follows it (depth first)");
        assert_eq!(Float64::DEFINITION, Float64::MSG_TEXT);
        let c = ControllerStatus::DEFINITION;
        assert_eq!(c.matches("\nMSG: ").count(), 2);
        assert!(c.find("MSG: builtin_interfaces/Time").unwrap() < c.find("MSG: std_msgs/Header").unwrap(), "sorted");
    }

    #[test]
    fn time_conversions() {
        let t = Time::from_secs_f64(-1.7).unwrap();
        assert_eq!(t, Time { sec: -2, nanosec: 300_000_000 });
        assert_eq!(t.to_nanos().unwrap(), -1_700_000_000);
        assert!(Time::from_secs_f64(f64::NAN).is_err());
        assert!(Time::from_secs_f64(3e9).is_err());
        assert!(Time { sec: 0, nanosec: 1_000_000_000 }.to_nanos().is_err());
    }

    #[test]
    fn joint_state_validate() {
        let mut js = JointState { name: vec!["a".into(), "b".into()], position: vec![1.0, 2.0], ..Default::default() };
        assert!(js.validate().is_ok());
        js.velocity = vec![1.0];
        assert!(matches!(js.validate(), Err(sensor_msgs::JointStateError::LengthMismatch { .. })));
        js.velocity = vec![1.0, f64::NAN];
        assert!(matches!(js.validate(), Err(sensor_msgs::JointStateError::NonFinite { .. })));
        assert_eq!(js.index_of("b"), Ok(1));
    }

    #[test]
    fn cdr_roundtrip_and_errors() {
        let js = JointState {
            header: Header::new(Time { sec: 1, nanosec: 2 }, "x"),
            name: vec!["shoulder".into(), "elbow".into()],
            position: vec![0.1, 0.2],
            velocity: vec![],
            effort: vec![3.0, 4.0],
        };
        let b = to_cdr(&js).unwrap();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(from_cdr::<JointState>(&b).unwrap(), js);
        assert_eq!(from_cdr::<JointState>(&b[..2]), Err(CdrError::TooShort { len: 2 }));
        assert!(matches!(from_cdr::<JointState>(&b[..b.len() - 1]), Err(CdrError::Decode { .. })));
        let mut long = b.clone();
        long.extend_from_slice(&[0; 4]);
        assert_eq!(from_cdr::<JointState>(&long), Err(CdrError::TrailingBytes { extra: 4 }));
        let mut bad = b;
        bad[1] = 0x07;
        assert!(matches!(from_cdr::<JointState>(&bad), Err(CdrError::UnsupportedEncapsulation(_))));
    }

    #[test]
    fn solver_status_names_match_codes() {
        for (code, name) in ControllerStatus::SOLVER_STATUS_NAMES {
            assert_eq!(ControllerStatus::solver_status_code(name), Some(code));
            assert_eq!(ControllerStatus::solver_status_name_of(code), Some(name));
        }
        assert!(ControllerStatus::MSG_TEXT.contains("uint8 SOLVER_INVALID_INPUT=8"));
    }
}

/// ros2-client glue (feature `ros2`): every type here is a `ros2_client::Message`.
#[cfg(feature = "ros2")]
pub mod ros2 {
    use super::RosMessage;

    /// The `ros2_client::MessageTypeName` of `T` (`pkg/msg/Type`, registered as `pkg::msg::dds_::Type_`).
    pub fn message_type_name<T: RosMessage>() -> ros2_client::MessageTypeName {
        ros2_client::MessageTypeName::new(T::PACKAGE, T::NAME)
    }

    /// ros2-client's `Time` (i64 nanoseconds in memory, the same `{sec, nanosec}` on the wire).
    impl TryFrom<ros2_client::builtin_interfaces::Time> for super::Time {
        type Error = super::builtin_interfaces::TimeError;
        fn try_from(t: ros2_client::builtin_interfaces::Time) -> Result<Self, Self::Error> {
            super::Time::from_nanos(t.to_nanos())
        }
    }

    impl TryFrom<super::Time> for ros2_client::builtin_interfaces::Time {
        type Error = super::builtin_interfaces::TimeError;
        fn try_from(t: super::Time) -> Result<Self, Self::Error> {
            Ok(ros2_client::builtin_interfaces::Time::from_nanos(t.to_nanos()?))
        }
    }

    #[cfg(test)]
    mod tests {
        use super::super::*;

        #[test]
        fn time_is_wire_compatible_with_ros2_client() {
            let ours = Time { sec: -2, nanosec: 300_000_000 };
            let theirs = ros2_client::builtin_interfaces::Time::try_from(ours).unwrap();
            assert_eq!(theirs.to_nanos(), -1_700_000_000);
            let their_bytes = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&theirs).unwrap();
            assert_eq!(&to_cdr(&ours).unwrap()[4..], &their_bytes[..]);
            assert_eq!(Time::try_from(theirs).unwrap(), ours);
            assert_eq!(ros2::message_type_name::<JointState>().dds_msg_type(), JointState::DDS_TYPE);
        }
    }
}
