//! QoS profiles as rosbag2 stores them.
//!
//! rosbag2 (Jazzy, bag format version 9) writes the offered QoS of every
//! publisher it recorded, both into the MCAP channel metadata key
//! `offered_qos_profiles` (a YAML string) and into `metadata.yaml` (the same
//! list, inline). Enum values are lower-case names (`reliable`, `keep_last`, …);
//! an unset duration is RMW's "infinite", `{sec: 9223372036, nsec: 854775807}`.

use serde::{Deserialize, Serialize};

/// A ROS duration (`sec`, `nsec`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RosDuration {
    pub sec: i64,
    pub nsec: u32,
}

impl RosDuration {
    /// RMW_DURATION_INFINITE as rosbag2 prints it.
    pub const INFINITE: RosDuration = RosDuration { sec: 9_223_372_036, nsec: 854_775_807 };
}

/// Reliability policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    Reliable,
    BestEffort,
}

/// Durability policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    Volatile,
    TransientLocal,
}

/// History policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum History {
    KeepLast,
    KeepAll,
}

/// One offered QoS profile (the fields rosbag2 records).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosProfile {
    pub history: History,
    pub depth: u32,
    pub reliability: Reliability,
    pub durability: Durability,
    pub deadline: RosDuration,
    pub lifespan: RosDuration,
    /// `automatic` or `manual_by_topic`.
    pub liveliness_manual: bool,
    pub liveliness_lease_duration: RosDuration,
}

impl Default for QosProfile {
    /// The project's topic QoS: Reliable, KeepLast(10), Volatile, no deadline.
    fn default() -> Self {
        Self::reliable(10)
    }
}

impl QosProfile {
    /// Reliable, KeepLast(depth), Volatile.
    pub fn reliable(depth: u32) -> Self {
        Self {
            history: History::KeepLast,
            depth,
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            deadline: RosDuration::INFINITE,
            lifespan: RosDuration::INFINITE,
            liveliness_manual: false,
            liveliness_lease_duration: RosDuration::INFINITE,
        }
    }

    /// Same profile with Transient-Local durability (late joiners get the last sample).
    pub fn transient_local(mut self) -> Self {
        self.durability = Durability::TransientLocal;
        self
    }

    fn enum_name<T: Serialize>(v: &T) -> String {
        serde_json::to_value(v).ok().and_then(|j| j.as_str().map(str::to_string)).unwrap_or_default()
    }

    /// The YAML block of one profile as a list item, each line prefixed by `indent`.
    pub fn yaml_item(&self, indent: &str) -> String {
        let d = |name: &str, v: &RosDuration| {
            format!("{indent}  {name}:\n{indent}    sec: {}\n{indent}    nsec: {}\n", v.sec, v.nsec)
        };
        let mut s = String::new();
        s += &format!("{indent}- history: {}\n", Self::enum_name(&self.history));
        s += &format!("{indent}  depth: {}\n", self.depth);
        s += &format!("{indent}  reliability: {}\n", Self::enum_name(&self.reliability));
        s += &format!("{indent}  durability: {}\n", Self::enum_name(&self.durability));
        s += &d("deadline", &self.deadline);
        s += &d("lifespan", &self.lifespan);
        s += &format!(
            "{indent}  liveliness: {}\n",
            if self.liveliness_manual { "manual_by_topic" } else { "automatic" }
        );
        s += &d("liveliness_lease_duration", &self.liveliness_lease_duration);
        s += &format!("{indent}  avoid_ros_namespace_conventions: false\n");
        s
    }
}

/// The `offered_qos_profiles` YAML text of a list of profiles (no indent).
pub fn offered_qos_yaml(profiles: &[QosProfile]) -> String {
    if profiles.is_empty() {
        return "[]".to_string();
    }
    let s: String = profiles.iter().map(|p| p.yaml_item("")).collect();
    s.trim_end().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_has_rosbag2_v9_keys() {
        let y = offered_qos_yaml(&[QosProfile::reliable(7).transient_local()]);
        assert!(
            y.starts_with("- history: keep_last\n  depth: 7\n  reliability: reliable\n  durability: transient_local\n")
        );
        assert!(y.contains("  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"));
        assert!(y.ends_with("avoid_ros_namespace_conventions: false"));
        assert_eq!(offered_qos_yaml(&[]), "[]");
    }
}
