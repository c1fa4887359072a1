//! rosbag2 bag directories: `metadata.yaml` in the Jazzy format (version 9).
//!
//! `ros2 bag info DIR` and `ros2 bag play DIR` read `DIR/metadata.yaml` and
//! the files it lists. The layout written here follows rosbag2 Jazzy:
//! `rosbag2_bagfile_information` with `version: 9`, `storage_identifier: mcap`,
//! `duration.nanoseconds`, `starting_time.nanoseconds_since_epoch`,
//! `message_count`, `topics_with_message_count` (each `topic_metadata` with
//! `name`, `type`, `serialization_format: cdr`, `offered_qos_profiles` as an
//! inline list, `type_description_hash`), `compression_format`,
//! `compression_mode`, `relative_file_paths`, `files`, `custom_data`,
//! `ros_distro`. The same YAML (without the top key) is what rosbag2 also puts
//! into the MCAP metadata record `rosbag2` / `serialized_metadata`.

use crate::qos::QosProfile;

/// One topic's entry.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicInfo {
    pub name: String,
    pub ros_type: String,
    pub qos: Vec<QosProfile>,
    pub type_hash: String,
    pub count: u64,
}

/// What `metadata.yaml` describes (one storage file).
#[derive(Clone, Debug, PartialEq)]
pub struct BagInfo {
    /// The `.mcap` file name, relative to the bag directory.
    pub file_name: String,
    pub start_ns: u64,
    pub duration_ns: u64,
    pub topics: Vec<TopicInfo>,
    pub ros_distro: String,
}

impl BagInfo {
    /// Messages over all topics.
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }
}

fn quoted(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".to_string())
}

/// The body of `rosbag2_bagfile_information`, each line prefixed with `indent`.
pub fn bag_info_yaml(info: &BagInfo, indent: &str) -> String {
    let i = indent;
    let mut s = String::new();
    s += &format!("{i}version: 9\n{i}storage_identifier: mcap\n");
    s += &format!("{i}duration:\n{i}  nanoseconds: {}\n", info.duration_ns);
    s += &format!("{i}starting_time:\n{i}  nanoseconds_since_epoch: {}\n", info.start_ns);
    s += &format!("{i}message_count: {}\n", info.message_count());
    if info.topics.is_empty() {
        s += &format!("{i}topics_with_message_count: []\n");
    } else {
        s += &format!("{i}topics_with_message_count:\n");
        for t in &info.topics {
            s += &format!("{i}  - topic_metadata:\n");
            s += &format!("{i}      name: {}\n", quoted(&t.name));
            s += &format!("{i}      type: {}\n", quoted(&t.ros_type));
            s += &format!("{i}      serialization_format: cdr\n");
            if t.qos.is_empty() {
                s += &format!("{i}      offered_qos_profiles: []\n");
            } else {
                s += &format!("{i}      offered_qos_profiles:\n");
                let inner = format!("{i}        ");
                for q in &t.qos {
                    s += &q.yaml_item(&inner);
                }
            }
            s += &format!("{i}      type_description_hash: {}\n", quoted(&t.type_hash));
            s += &format!("{i}    message_count: {}\n", t.count);
        }
    }
    s += &format!("{i}compression_format: \"\"\n{i}compression_mode: \"\"\n");
    s += &format!("{i}relative_file_paths:\n{i}  - {}\n", quoted(&info.file_name));
    s += &format!("{i}files:\n{i}  - path: {}\n", quoted(&info.file_name));
    s += &format!("{i}    starting_time:\n{i}      nanoseconds_since_epoch: {}\n", info.start_ns);
    s += &format!("{i}    duration:\n{i}      nanoseconds: {}\n", info.duration_ns);
    s += &format!("{i}    message_count: {}\n", info.message_count());
    s += &format!("{i}custom_data: ~\n{i}ros_distro: {}\n", quoted(&info.ros_distro));
    s
}

/// The whole `metadata.yaml` text.
pub fn metadata_yaml(info: &BagInfo) -> String {
    format!("rosbag2_bagfile_information:\n{}", bag_info_yaml(info, "  "))
}
