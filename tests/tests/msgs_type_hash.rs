//! Our RIHS01 type hashes (`acrobot_msgs::type_hash`, REP-2011) against three independent
//! computations (`peers/type_hash_rosbags.py`): rosbags' `Typestore.hash_rihs01` on the `.msg`
//! texts, ROS 2's own `rosidl_generator_type_description` on the IDL, and — for the standard
//! types — the hash the Jazzy interface packages ship in `share/<pkg>/msg/<Type>.json`.
//! Every type is compared and every mismatch listed; on a rosidl mismatch the two canonical JSON
//! texts are printed.

use acrobot_msgs::{all_types, type_description, type_hash};
use serde_json::json;
use tests::peer::run_peer;

#[test]
fn type_hashes_match_rosbags_rosidl_and_jazzy() {
    let types: Vec<&str> = all_types().iter().map(|t| t.ros_type).collect();
    let out = run_peer("type_hash_rosbags.py", &[], Some(&json!({ "types": types }).to_string()));
    let mut failures = Vec::new();
    let mut lines = Vec::new();
    for ty in &types {
        let ours = type_hash(ty).unwrap_or_else(|e| panic!("{ty}: {e}"));
        let r = &out["types"][*ty];
        lines.push(format!("{ty:36} {ours}"));
        for source in ["rosbags", "rosidl"] {
            if r[source].as_str() != Some(ours.as_str()) {
                failures.push(format!("{ty}: ours {ours}, {source} {}", r[source]));
            }
        }
        let our_json = type_description(ty).unwrap().hashable_json();
        if r["rosidl_json"].as_str() != Some(our_json.as_str()) {
            failures.push(format!("{ty}: hashed JSON differs\n ours:   {our_json}\n rosidl: {}", r["rosidl_json"]));
        }
        if ty.starts_with("acrobot_msgs/") {
            continue;
        }
        // Standard types: rosbags' own copy of the Jazzy types, and Jazzy's shipped hash (for the
        // type and every type its JSON lists) where its package is installed.
        if r["rosbags_jazzy"].as_str() != Some(ours.as_str()) {
            failures.push(format!("{ty}: ours {ours}, rosbags' Jazzy typestore {}", r["rosbags_jazzy"]));
        }
        match (r["jazzy"].as_str(), r["installed"].as_bool()) {
            (Some(j), _) if j == ours => {}
            (None, Some(false)) => {}
            other => failures.push(format!("{ty}: ours {ours}, Jazzy's share/*.json {other:?}")),
        }
        for (name, h) in r["jazzy_all"].as_object().into_iter().flatten() {
            match type_hash(name) {
                Ok(o) if Some(o.as_str()) == h.as_str() => {}
                other => failures.push(format!("{ty}: referenced {name}: Jazzy {h}, ours {other:?}")),
            }
        }
    }
    eprintln!("{}\npeer versions: {}", lines.join("\n"), out["versions"]);
    assert!(failures.is_empty(), "{} mismatches:\n{}", failures.len(), failures.join("\n"));
}
