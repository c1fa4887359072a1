//! Our complete `ros2msg` definitions (what the recorder writes into MCAP schemas) against the two
//! independent bag readers: `rosbags` and `mcap_ros2` (mcap-ros2-support) each parse the text,
//! build a decoder from it alone and decode a message we serialized; `mcap_ros2` also encodes the
//! same values from the definition, which must give our bytes. Also checks the texts themselves
//! follow rosbag2's layout and that every embedded text is the `.msg` file on disk.

use acrobot_msgs::*;
use serde_json::{json, Value};
use std::collections::BTreeSet;
use tests::peer::{run_peer, workspace_root};

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

struct Case {
    ty: &'static str,
    definition: &'static str,
    value: Value,
    ours: Vec<u8>,
    deps: BTreeSet<String>,
    constants: Value,
}

fn case<T: RosMessage>(msg: T, deps: &[&str]) -> Case {
    Case {
        ty: T::ROS_TYPE,
        definition: T::DEFINITION,
        value: serde_json::to_value(&msg).expect("json"),
        ours: to_cdr(&msg).expect("encodes"),
        deps: std::iter::once(T::ROS_TYPE.to_string()).chain(deps.iter().map(|s| s.to_string())).collect(),
        constants: json!({}),
    }
}

const TIME: &str = "builtin_interfaces/msg/Time";
const HEADER: &str = "std_msgs/msg/Header";
const TFS: &str = "geometry_msgs/msg/TransformStamped";
const TRANSFORM: &str = "geometry_msgs/msg/Transform";
const V3: &str = "geometry_msgs/msg/Vector3";
const QUAT: &str = "geometry_msgs/msg/Quaternion";

fn cases() -> Vec<Case> {
    // mcap_ros2 reads builtin_interfaces/Time.sec as uint32, so stamps here are non-negative.
    let t = |sec, nanosec| Time { sec, nanosec };
    vec![
        case(t(5, 6), &[]),
        case(Header::new(t(1, 2), "frame"), &[TIME]),
        case(Float64 { data: 2.5e-7 }, &[]),
        case(Clock { clock: t(100, 999_999_999) }, &[TIME]),
        case(
            JointState {
                header: Header::new(t(3, 4), ""),
                name: vec!["shoulder".into(), "elbow".into()],
                position: vec![3.0, -0.25],
                velocity: vec![0.5, 1e10],
                effort: vec![-1.0],
            },
            &[HEADER, TIME],
        ),
        case(
            TFMessage {
                transforms: vec![TransformStamped {
                    header: Header::new(t(1, 20_000_000), "base_link"),
                    child_frame_id: "link1".into(),
                    transform: Transform {
                        translation: Vector3 { x: 0.25, y: 0.0, z: -1.0 },
                        rotation: Quaternion { x: 0.0, y: -0.6, z: 0.0, w: 0.8 },
                    },
                }],
            },
            &[TFS, HEADER, TIME, TRANSFORM, V3, QUAT],
        ),
        case(
            ControllerStatus {
                header: Header::new(t(9, 8), "a"),
                controller: "lqr".into(),
                mode: "balance".into(),
                effort: 0.3,
                state_stamp: t(9, 7),
                seq: 42,
                solve_time: 0.0,
                solver_status: ControllerStatus::SOLVER_NOT_APPLICABLE,
                solver_status_name: "not_applicable".into(),
            },
            &[HEADER, TIME],
        )
        .with_constants(Value::Object(
            ControllerStatus::SOLVER_STATUS_NAMES
                .iter()
                .map(|(code, name)| (format!("SOLVER_{}", name.to_uppercase()), json!(code)))
                .collect(),
        )),
        case(
            HybridStatus {
                header: Header::new(t(2, 0), "abc"),
                mode: "swingup".into(),
                active_candidate: "mpc".into(),
                effort: 4.5,
                state_stamp: t(1, 980_000_000),
                switch_count: 1,
                last_switch_stamp: t(1, 0),
                candidates: vec!["mpc".into(), "lqr".into()],
                candidate_age: vec![0.0, 0.04],
                candidate_stale: vec![false, true],
                fallback: false,
                fallback_reason: HybridStatus::REASON_NONE,
                fallback_detail: "".into(),
            },
            &[HEADER, TIME],
        )
        .with_constants(json!({
            "REASON_NONE": HybridStatus::REASON_NONE,
            "REASON_STALE": HybridStatus::REASON_STALE,
            "REASON_MISSING": HybridStatus::REASON_MISSING,
            "REASON_NON_FINITE": HybridStatus::REASON_NON_FINITE,
            "REASON_SOLVER_FAILED": HybridStatus::REASON_SOLVER_FAILED,
            "REASON_INVALID_STATE": HybridStatus::REASON_INVALID_STATE,
        })),
    ]
}

impl Case {
    /// The `.msg` constants rosbags must find, as our Rust constants give them.
    fn with_constants(mut self, constants: Value) -> Self {
        self.constants = constants;
        self
    }
}

#[test]
fn definitions_parse_and_decode_with_rosbags_and_mcap_ros2() {
    let cases = cases();
    let req = json!({"cases": cases.iter().map(|c| json!({
        "type": c.ty, "definition": c.definition, "hex": hex(&c.ours), "value": c.value
    })).collect::<Vec<_>>()});
    let out = run_peer("msgdef_check.py", &[], Some(&req.to_string()));
    let got = out["cases"].as_array().expect("cases");
    assert_eq!(got.len(), cases.len());
    let mut failures = Vec::new();
    for (c, g) in cases.iter().zip(got) {
        let types: BTreeSet<String> =
            g["rosbags_types"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
        if types != c.deps {
            failures.push(format!("{}: rosbags found types {types:?}, expected {:?}", c.ty, c.deps));
        }
        if g["rosbags_constants"] != c.constants {
            failures.push(format!("{}: rosbags constants {} ours {}", c.ty, g["rosbags_constants"], c.constants));
        }
        for reader in ["rosbags", "mcap_ros2"] {
            if g[reader] != c.value {
                failures.push(format!("{}: {reader} decoded {} expected {}", c.ty, g[reader], c.value));
            }
        }
        if g["mcap_ros2_hex"].as_str() != Some(hex(&c.ours).as_str()) {
            failures.push(format!("{}: mcap_ros2 encodes {} we encode {}", c.ty, g["mcap_ros2_hex"], hex(&c.ours)));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn definition_texts_are_the_msg_files_in_rosbag2_layout() {
    let root = workspace_root().join("acrobot_msgs");
    let read = |rel: &str| std::fs::read_to_string(root.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
    let time = read("upstream/builtin_interfaces/msg/Time.msg");
    let header = read("upstream/std_msgs/msg/Header.msg");
    let bar = "=".repeat(80);
    // JointState -> {std_msgs/Header} -> {builtin_interfaces/Time}, depth first.
    let expected = format!(
        "{}\n{bar}\nMSG: std_msgs/Header\n{header}\n{bar}\nMSG: builtin_interfaces/Time\n{time}",
        read("upstream/sensor_msgs/msg/JointState.msg")
    );
    assert_eq!(JointState::DEFINITION, expected);
    // ControllerStatus uses Time and Header directly: sorted, Time first, then Header (whose Time is
    // already seen).
    let expected = format!(
        "{}\n{bar}\nMSG: builtin_interfaces/Time\n{time}\n{bar}\nMSG: std_msgs/Header\n{header}",
        read("msg/ControllerStatus.msg")
    );
    assert_eq!(ControllerStatus::DEFINITION, expected);
    assert_eq!(HybridStatus::MSG_TEXT, read("msg/HybridStatus.msg"));
    assert_eq!(Float64::DEFINITION, read("upstream/std_msgs/msg/Float64.msg"));
    assert_eq!(
        Clock::DEFINITION,
        format!("{}\n{bar}\nMSG: builtin_interfaces/Time\n{time}", read("upstream/rosgraph_msgs/msg/Clock.msg"))
    );
    for info in all_types() {
        assert_eq!(type_info(info.ros_type), Some(info));
        assert_eq!(type_info(info.dds_type), Some(info));
    }
}
