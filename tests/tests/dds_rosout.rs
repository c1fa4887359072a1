//! Node log lines on `/rosout`, recorded: the shipped `lqr_balance` scenario runs through
//! `acrobot run` (inside scripts/netns-run); every node logs through `RosNode::log`, i.e. on stderr
//! and as `rcl_interfaces/msg/Log` on `/rosout`, and the recorder writes `/rosout` into the bag.
//! The bag is read back by the independent readers of `peers/mcap_read.py` (Python `mcap` +
//! `mcap-ros2-support`, and `rosbags` on the `.mcap` and on the bag directory): each must decode
//! the simulator's and the LQR node's log lines (logger name, level INFO, text, file, line), and
//! the `/rosout` channel's type hash must be the one rosbags and rosidl compute for
//! `rcl_interfaces/msg/Log` (`peers/type_hash_rosbags.py`, which reads Jazzy's installed
//! `rcl_interfaces`).
//!
//! The same run also checks `/robot_description` (the simulator publishes the URDF of its plant,
//! `acrobot_sim::urdf`, as std_msgs/msg/String, transient local): the recorded text is the URDF, and
//! yourdfpy (`peers/urdf_yourdfpy.py`) parsing the *recorded* text and posing it at every recorded
//! `/joint_states` position puts the tip at `acrobot_sim::model::tip_height` to 1e-9.

mod dds_common;

use std::path::PathBuf;
use std::time::Duration;

use dds_common::*;
use serde_json::{json, Value};
use tests::peer::run_peer;

#[test]
fn rosout_and_robot_description_are_recorded() {
    require_netns();
    let dir = scratch("dds_rosout");
    let (status, report, _log) = run_shipped(&dir, 81, "lqr_balance", 2.0, Duration::from_secs(120));
    assert!(
        status.success() && report["ok"] == true,
        "{status}\n{}\n{report}",
        std::fs::read_to_string(dir.join("run.log")).unwrap_or_default()
    );
    let run_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let bag_dir = run_dir.join("lqr_balance");
    let mcap = bags::reader::resolve_mcap(&bag_dir).expect("the recorder's MCAP");

    let out = run_peer("mcap_read.py", &[mcap.display().to_string(), bag_dir.display().to_string()], None);
    let hash = acrobot_msgs::type_hash("rcl_interfaces/msg/Log").unwrap();
    let chan = out["mcap"]["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/rosout")
        .unwrap_or_else(|| panic!("no /rosout channel: {}", out["mcap"]["channels"]));
    assert_eq!(chan["schema"], "rcl_interfaces/msg/Log");
    assert_eq!(chan["topic_type_hash"].as_str(), Some(hash.as_str()));
    assert_eq!(out["rosbags_dir"]["types"]["/rosout"], "rcl_interfaces/msg/Log");
    let indep =
        run_peer("type_hash_rosbags.py", &[], Some(&json!({ "types": ["rcl_interfaces/msg/Log"] }).to_string()));
    for source in ["rosbags", "rosidl", "jazzy"] {
        assert_eq!(
            indep["types"]["rcl_interfaces/msg/Log"][source].as_str(),
            Some(hash.as_str()),
            "{source}: {}",
            indep["types"]
        );
    }

    for reader in [&out["mcap"], &out["rosbags_mcap"], &out["rosbags_dir"]] {
        let msgs = reader["messages"]["/rosout"]
            .as_array()
            .unwrap_or_else(|| panic!("no /rosout messages: {}", reader["counts"]));
        let find = |name: &str, text: &str| -> &Value {
            msgs.iter()
                .find(|m| m["name"] == name && m["msg"].as_str().is_some_and(|s| s.contains(text)))
                .unwrap_or_else(|| panic!("no /rosout line from {name} containing {text:?}: {msgs:?}"))
        };
        let sim = find("simulator", "discovered");
        let lqr = find("lqr", "controller `");
        for m in [sim, lqr] {
            assert_eq!(m["level"], 20, "{m}");
            assert!(m["file"].as_str().is_some_and(|f| f.ends_with(".rs")), "{m}");
            assert!(m["line"].as_u64().is_some_and(|l| l > 0), "{m}");
            assert!(m["stamp"]["sec"].as_i64().is_some_and(|s| s > 1_600_000_000), "wall-clock stamp: {m}");
        }
        eprintln!("/rosout: {} lines, e.g. [{}] {}", msgs.len(), sim["name"], sim["msg"]);
    }
    // /robot_description: one message, the URDF, on all three readers.
    let params = acrobot_sim::AcrobotParams::default();
    let expected = acrobot_sim::urdf::urdf(&params, &acrobot_sim::urdf::UrdfOptions::default()).unwrap();
    for reader in [&out["mcap"], &out["rosbags_mcap"], &out["rosbags_dir"]] {
        let d = reader["messages"]["/robot_description"]
            .as_array()
            .unwrap_or_else(|| panic!("no /robot_description: {}", reader["counts"]));
        assert_eq!(d.len(), 1, "{}", reader["counts"]);
        assert_eq!(d[0]["data"].as_str(), Some(expected.as_str()));
    }
    let js = out["mcap"]["messages"]["/joint_states"].as_array().expect("/joint_states");
    let configs: Vec<Vec<f64>> =
        js.iter().map(|m| m["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()).collect();
    assert!(configs.len() > 50, "{} joint states", configs.len());
    let fk = run_peer(
        "urdf_yourdfpy.py",
        &[],
        Some(
            &json!({ "urdf": out["mcap"]["messages"]["/robot_description"][0]["data"], "configs": configs })
                .to_string(),
        ),
    );
    assert_eq!(fk["valid"], true);
    let mut worst = 0.0f64;
    for (c, r) in configs.iter().zip(fk["configs"].as_array().unwrap()) {
        let x = acrobot_sim::State::new(c[0], c[1], 0.0, 0.0);
        let z = r["poses"]["tip"][2][3].as_f64().unwrap();
        worst = worst.max((z - acrobot_sim::model::tip_height(&params, &x)).abs());
    }
    eprintln!(
        "yourdfpy on the recorded URDF: max |tip z - tip_height| = {worst:e} over {} recorded joint states",
        configs.len()
    );
    assert!(worst < 1e-9, "{worst}");

    // The same lines are on the nodes' stderr.
    let sim_log = std::fs::read_to_string(run_dir.join("logs/simulator.log")).unwrap_or_default();
    assert!(sim_log.contains("[simulator] discovered"), "{sim_log}");
}
