//! acrobot_msgs against ROS 2 Jazzy's own interface tooling (`peers/msgdef_rosidl.py`):
//! * every embedded standard `.msg` text equals the file the Jazzy packages install (what rosbag2
//!   reads when it writes a schema), byte for byte;
//! * every Rust struct has exactly rosidl's fields, in rosidl's order (the CDR order);
//! * our own `msg/*.msg` go through rosidl's front end (msg → IDL → parsed) with the same members and
//!   constants as the Rust side, and no field name collides with an IDL keyword.

use acrobot_msgs::*;
use serde_json::{json, Value};
use tests::peer::run_peer;

/// Top-level keys of a JSON object text, in the order written (serde writes struct fields in
/// declaration order).
fn top_level_keys(s: &str) -> Vec<String> {
    let (mut depth, mut keys, mut in_str, mut esc, mut cur) = (0i32, Vec::new(), false, false, String::new());
    let mut expecting_key = false;
    for c in s.chars() {
        if in_str {
            if esc {
                esc = false;
            } else if c == '\\' {
                esc = true;
            } else if c == '"' {
                in_str = false;
                if depth == 1 && expecting_key {
                    keys.push(std::mem::take(&mut cur));
                    expecting_key = false;
                }
                continue;
            }
            if depth == 1 && expecting_key {
                cur.push(c);
            }
            continue;
        }
        match c {
            '"' => in_str = true,
            '{' | '[' => {
                depth += 1;
                if depth == 1 {
                    expecting_key = true;
                }
            }
            '}' | ']' => depth -= 1,
            ',' if depth == 1 => expecting_key = true,
            _ => {}
        }
    }
    keys
}

fn fields_of<T: RosMessage + Default>() -> (&'static str, Vec<String>, &'static str) {
    (T::ROS_TYPE, top_level_keys(&serde_json::to_string(&T::default()).unwrap()), T::MSG_TEXT)
}

#[test]
fn field_order_texts_and_constants_match_rosidl() {
    let ours = [
        fields_of::<Time>(),
        fields_of::<Header>(),
        fields_of::<Float64>(),
        fields_of::<JointState>(),
        fields_of::<Clock>(),
        fields_of::<Vector3>(),
        fields_of::<Quaternion>(),
        fields_of::<Transform>(),
        fields_of::<TransformStamped>(),
        fields_of::<TFMessage>(),
        fields_of::<ControllerStatus>(),
        fields_of::<HybridStatus>(),
        fields_of::<SimulatorStatus>(),
    ];
    let req = json!({"types": ours.iter().map(|(t, _, _)| *t).collect::<Vec<_>>()});
    let out = run_peer("msgdef_rosidl.py", &[], Some(&req.to_string()));
    let mut failures = Vec::new();
    for (ty, fields, text) in &ours {
        let r = &out["types"][*ty];
        let theirs: Vec<String> =
            r["fields"].as_array().unwrap().iter().map(|f| f[0].as_str().unwrap().to_string()).collect();
        if &theirs != fields {
            failures.push(format!("{ty}: rosidl fields {theirs:?}, Rust struct {fields:?}"));
        }
        if let Some(jazzy) = r["text"].as_str() {
            if jazzy != *text {
                failures.push(format!(
                    "{ty}: embedded .msg text differs from Jazzy's installed file:\n{text:?}\nvs\n{jazzy:?}"
                ));
            }
        }
        if r["idl_keyword_collisions"] != json!([]) {
            failures.push(format!("{ty}: fields named like IDL keywords: {}", r["idl_keyword_collisions"]));
        }
        if ty.starts_with("acrobot_msgs/") {
            if r["idl_members"] != json!(fields) {
                failures.push(format!("{ty}: IDL members {} vs {fields:?}", r["idl_members"]));
            }
            if r["idl_constants"] != r["constants"] {
                failures
                    .push(format!("{ty}: IDL constants {} vs msg constants {}", r["idl_constants"], r["constants"]));
            }
        }
    }
    let status: Value = ControllerStatus::SOLVER_STATUS_NAMES
        .iter()
        .map(|(c, n)| (format!("SOLVER_{}", n.to_uppercase()), json!(c)))
        .collect::<serde_json::Map<_, _>>()
        .into();
    if out["types"][ControllerStatus::ROS_TYPE]["constants"] != status {
        failures.push(format!(
            "ControllerStatus constants {} vs Rust {status}",
            out["types"][ControllerStatus::ROS_TYPE]["constants"]
        ));
    }
    let reasons = json!({
        "REASON_NONE": HybridStatus::REASON_NONE, "REASON_STALE": HybridStatus::REASON_STALE,
        "REASON_MISSING": HybridStatus::REASON_MISSING, "REASON_NON_FINITE": HybridStatus::REASON_NON_FINITE,
        "REASON_SOLVER_FAILED": HybridStatus::REASON_SOLVER_FAILED, "REASON_INVALID_STATE": HybridStatus::REASON_INVALID_STATE,
    });
    if out["types"][HybridStatus::ROS_TYPE]["constants"] != reasons {
        failures.push(format!(
            "HybridStatus constants {} vs Rust {reasons}",
            out["types"][HybridStatus::ROS_TYPE]["constants"]
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn key_scanner_reads_nested_json() {
    assert_eq!(top_level_keys(r#"{"a":{"x":1,"y":[1,{"z":2}]},"b\"q":"s,t","c":[]}"#), ["a", "b\\\"q", "c"]);
}
