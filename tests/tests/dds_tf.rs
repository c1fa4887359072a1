//! `/tf` and `/tf_static`, recorded: the shipped `lqr_balance` scenario (lockstep) runs through
//! `acrobot run` inside scripts/netns-run, and the recorder's bag is read back by the independent
//! readers of `peers/mcap_read.py` (Python `mcap` + `mcap-ros2-support`, `rosbags` on the `.mcap`
//! and on the bag directory, whose `AnyReader` also checks each topic's RIHS01 hash against its
//! own). Then, with yourdfpy (`peers/urdf_yourdfpy.py`) posing the *recorded* URDF at every
//! recorded `/joint_states` position:
//!
//! * every `/tf` message has the stamp of one `/joint_states` message, frames `base_link → link1`,
//!   `link1 → link2`, and `/tf_static` holds `link2 → tip` (the URDF's links and joints);
//! * each recorded edge equals yourdfpy's transform of that joint at that position, and the
//!   composition `T(base_link→link1)·T(link1→link2)·T(link2→tip)` of the recorded transforms
//!   equals yourdfpy's pose of `tip`, to 1e-9 in every matrix entry;
//! * its z equals `acrobot_sim::model::tip_height` of the recorded positions to 1e-9.

mod dds_common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use dds_common::*;
use nalgebra::{Matrix4, Quaternion, Translation3, UnitQuaternion};
use serde_json::{json, Value};
use tests::peer::run_peer;

/// A recorded `geometry_msgs/TransformStamped` as a 4×4 homogeneous matrix.
fn matrix(t: &Value) -> Matrix4<f64> {
    let f = |v: &Value| v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"));
    let (tr, q) = (&t["transform"]["translation"], &t["transform"]["rotation"]);
    let q = Quaternion::new(f(&q["w"]), f(&q["x"]), f(&q["y"]), f(&q["z"]));
    assert!((q.norm() - 1.0).abs() < 1e-12, "rotation is not a unit quaternion: {t}");
    let rot = UnitQuaternion::new_unchecked(q);
    (Translation3::new(f(&tr["x"]), f(&tr["y"]), f(&tr["z"])).to_homogeneous()) * rot.to_homogeneous()
}

fn from_rows(v: &Value) -> Matrix4<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).expect("4x4 rows");
    Matrix4::from_fn(|i, j| rows[i][j])
}

fn max_abs(a: &Matrix4<f64>, b: &Matrix4<f64>) -> f64 {
    (a - b).abs().max()
}

fn stamp_key(m: &Value) -> (i64, i64) {
    let s = &m["header"]["stamp"];
    (s["sec"].as_i64().expect("sec"), s["nanosec"].as_i64().expect("nanosec"))
}

#[test]
fn recorded_tf_is_yourdfpy_forward_kinematics_and_the_tip_height() {
    require_netns();
    let dir = scratch("dds_tf");
    let (status, report, log) = run_shipped(&dir, 83, "lqr_balance", 2.0, Duration::from_secs(120));
    assert!(status.success() && report["ok"] == true, "{status}\n{log}\n{report}");
    let bag_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir")).join("lqr_balance");
    let mcap = bags::reader::resolve_mcap(&bag_dir).expect("the recorder's MCAP");
    let out = run_peer("mcap_read.py", &[mcap.display().to_string(), bag_dir.display().to_string()], None);

    let hash = acrobot_msgs::type_hash("tf2_msgs/msg/TFMessage").unwrap();
    for topic in ["/tf", "/tf_static"] {
        let chan = out["mcap"]["channels"].as_array().unwrap().iter().find(|c| c["topic"] == topic);
        let chan = chan.unwrap_or_else(|| panic!("no {topic} channel: {}", out["mcap"]["channels"]));
        assert_eq!(chan["schema"], "tf2_msgs/msg/TFMessage");
        assert_eq!(chan["topic_type_hash"].as_str(), Some(hash.as_str()));
        assert_eq!(out["rosbags_dir"]["types"][topic], "tf2_msgs/msg/TFMessage");
    }
    // The three readers decode the same /tf and /tf_static.
    for topic in ["/tf", "/tf_static", "/joint_states"] {
        let m = &out["mcap"]["messages"][topic];
        assert!(m.as_array().is_some_and(|a| !a.is_empty()), "no {topic}: {}", out["mcap"]["counts"]);
        for other in ["rosbags_mcap", "rosbags_dir"] {
            assert_eq!(&out[other]["messages"][topic], m, "{topic}: {other} decodes differently from mcap_ros2");
        }
    }
    let statics = out["mcap"]["messages"]["/tf_static"].as_array().unwrap();
    assert_eq!(statics.len(), 1, "one /tf_static message (keep last 1, published once)");
    let tip_edge = &statics[0]["transforms"][0];
    assert_eq!(
        (tip_edge["header"]["frame_id"].as_str(), tip_edge["child_frame_id"].as_str()),
        (Some("link2"), Some("tip"))
    );

    // Joint positions by stamp (a lockstep resend repeats a stamp with the same state).
    let mut positions: BTreeMap<(i64, i64), Vec<f64>> = BTreeMap::new();
    for m in out["mcap"]["messages"]["/joint_states"].as_array().unwrap() {
        let p: Vec<f64> = serde_json::from_value(m["position"].clone()).expect("positions");
        positions.insert(stamp_key(m), p);
    }
    let tfs = out["mcap"]["messages"]["/tf"].as_array().unwrap();
    assert!(tfs.len() > 50, "{} /tf messages", tfs.len());
    let mut pairs = Vec::new();
    for m in tfs {
        let edges = m["transforms"].as_array().expect("transforms");
        let frames: Vec<(&str, &str)> = edges
            .iter()
            .map(|e| (e["header"]["frame_id"].as_str().unwrap(), e["child_frame_id"].as_str().unwrap()))
            .collect();
        assert_eq!(frames, [("base_link", "link1"), ("link1", "link2")], "{m}");
        let key = stamp_key(&edges[0]);
        assert_eq!(stamp_key(&edges[1]), key);
        let q = positions.get(&key).unwrap_or_else(|| panic!("/tf stamp {key:?} has no /joint_states"));
        pairs.push((q.clone(), [matrix(&edges[0]), matrix(&edges[1])]));
    }
    let urdf = &out["mcap"]["messages"]["/robot_description"][0]["data"];
    let configs: Vec<&Vec<f64>> = pairs.iter().map(|(q, _)| q).collect();
    let fk = run_peer("urdf_yourdfpy.py", &[], Some(&json!({ "urdf": urdf, "configs": configs }).to_string()));
    assert_eq!(fk["valid"], true);
    assert_eq!(fk["actuated"], json!(["shoulder", "elbow"]));
    let params = acrobot_sim::AcrobotParams::default();
    let fixed = matrix(tip_edge);
    let (mut worst_edge, mut worst_tip, mut worst_height) = (0.0f64, 0.0f64, 0.0f64);
    for ((q, [a, b]), r) in pairs.iter().zip(fk["configs"].as_array().unwrap()) {
        worst_edge = worst_edge.max(max_abs(a, &from_rows(&r["edges"]["base_link->link1"])));
        worst_edge = worst_edge.max(max_abs(b, &from_rows(&r["edges"]["link1->link2"])));
        worst_edge = worst_edge.max(max_abs(&fixed, &from_rows(&r["edges"]["link2->tip"])));
        let tip = a * b * fixed;
        worst_tip = worst_tip.max(max_abs(&tip, &from_rows(&r["poses"]["tip"])));
        let x = acrobot_sim::State::new(q[0], q[1], 0.0, 0.0);
        worst_height = worst_height.max((tip[(2, 3)] - acrobot_sim::model::tip_height(&params, &x)).abs());
    }
    eprintln!(
        "{} /tf messages: max |edge - yourdfpy| = {worst_edge:.3e}, max |composed tip - yourdfpy tip| = \
         {worst_tip:.3e}, max |tip z - tip_height| = {worst_height:.3e} (yourdfpy {})",
        pairs.len(),
        fk["version"]
    );
    assert!(worst_edge <= 1e-9 && worst_tip <= 1e-9 && worst_height <= 1e-9);
}
