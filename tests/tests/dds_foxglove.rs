//! The live Foxglove view (`acrobot run SCENARIO --foxglove --foxglove-port P`, inside
//! scripts/netns-run): `lqr_balance` in real time (so the run lasts while a client connects) is
//! served by the `foxglove` node (Foxglove SDK WebSocket server), and an independent client —
//! `peers/foxglove_ws_client.py`, Python `websockets` speaking the Foxglove WebSocket protocol —
//! connects to 127.0.0.1, decodes the server's channel list (`advertise`), subscribes to every
//! channel and decodes one message of each with rosbags (from the advertised `ros2msg` schema, and
//! for the standard types also with rosbags' bundled Jazzy typestore). Checked:
//!
//! * the server listens on 127.0.0.1 only (its LISTEN socket in `/proc/net/tcp`);
//! * one channel per topic of `acrobot_ros::launch::graph_topics`, encoding `cdr`, schema the
//!   type's name with encoding `ros2msg` and text `acrobot_msgs`' complete definition;
//! * a message on every channel, the latched ones (`/robot_description`, `/tf_static`, `/rosout`)
//!   included although they were published before the client connected;
//! * `/joint_states` (names `shoulder`, `elbow`, finite positions/velocities) and `/tf`
//!   (`base_link → link1 → link2`, unit quaternions) decode the same with the Jazzy typestore;
//!   `/tf_static` is `link2 → tip` at (0, 0, −l2); `/robot_description` is the plant's URDF;
//! * the run itself succeeds and the node reports what it forwarded.

mod dds_common;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dds_common::*;
use serde_json::Value;
use tests::peer::run_peer;

const PORT: u16 = 18765;

/// Local addresses (hex `AABBCCDD:PPPP`, as /proc/net/tcp writes them) of the LISTEN sockets on `port`.
fn listeners(port: u16) -> Vec<String> {
    let mut out = Vec::new();
    for file in ["/proc/net/tcp", "/proc/net/tcp6"] {
        for line in std::fs::read_to_string(file).unwrap_or_default().lines().skip(1) {
            let cols: Vec<&str> = line.split_whitespace().collect();
            if cols.len() > 3 && cols[3] == "0A" && cols[1].ends_with(&format!(":{port:04X}")) {
                out.push(cols[1].to_string());
            }
        }
    }
    out
}

fn finite(v: &Value) -> bool {
    v.as_array().is_some_and(|a| !a.is_empty() && a.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)))
}

fn check_tf_edge(e: &Value) -> (String, String) {
    let q = &e["transform"]["rotation"];
    let n: f64 = ["x", "y", "z", "w"].iter().map(|k| q[*k].as_f64().expect("quaternion").powi(2)).sum();
    assert!((n - 1.0).abs() < 1e-12, "not a unit quaternion: {e}");
    let t = &e["transform"]["translation"];
    assert!(["x", "y", "z"].iter().all(|k| t[*k].as_f64().is_some_and(f64::is_finite)), "{e}");
    (e["header"]["frame_id"].as_str().unwrap().into(), e["child_frame_id"].as_str().unwrap().into())
}

#[test]
fn live_foxglove_server_serves_every_topic_to_a_websocket_client() {
    require_netns();
    let dir = scratch("dds_foxglove");
    let root = tests::peer::workspace_root();
    let text = std::fs::read_to_string(root.join("acrobot_bringup/scenarios/lqr_balance.toml")).unwrap();
    let text = text.replace("timing = \"lockstep\"", "timing = \"realtime\"");
    assert!(text.contains("timing = \"realtime\""));
    let scenario = dir.join("lqr_balance_realtime.toml");
    std::fs::write(&scenario, text).unwrap();
    let mut child = Command::new(acrobot_exe())
        .args(["--json", "--out"])
        .arg(dir.join("runs"))
        .arg("run")
        .arg(&scenario)
        .args(["--duration", "6", "--foxglove", "--foxglove-port", &PORT.to_string()])
        .env("ROS_DOMAIN_ID", "85")
        .current_dir(&root)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join("run.json")).unwrap())
        .stderr(std::fs::File::create(dir.join("run.log")).unwrap())
        .spawn()
        .expect("start acrobot run --foxglove");

    // The server's socket: bound to 127.0.0.1 (0100007F), nothing else.
    let t0 = Instant::now();
    let mut socks = Vec::new();
    while socks.is_empty() && t0.elapsed() < Duration::from_secs(30) {
        socks = listeners(PORT);
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(socks, [format!("0100007F:{PORT:04X}")], "listening sockets on port {PORT}");

    let out = run_peer("foxglove_ws_client.py", &[PORT.to_string(), "20".into()], None);
    let status = wait_child(&mut child, Duration::from_secs(120), "acrobot run --foxglove");
    let report = read_json(&dir.join("run.json"));
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap_or_default();
    assert!(status.success() && report["ok"] == true, "{status}\n{log}\n{report}");
    eprintln!(
        "subprotocol {}, {} channels, versions {}",
        out["subprotocol"],
        out["channels"].as_array().map_or(0, Vec::len),
        out["versions"]
    );

    // The channel list: one per graph topic, CDR with the embedded ros2msg definitions.
    let sc = acrobot_ros::launch::Scenario::load(&scenario).unwrap();
    let expected: BTreeSet<String> = acrobot_ros::launch::graph_topics(&sc).into_iter().map(|t| t.name).collect();
    let channels = out["channels"].as_array().expect("advertised channels");
    let got: BTreeSet<String> = channels.iter().map(|c| c["topic"].as_str().unwrap().to_string()).collect();
    assert_eq!(got, expected);
    for topic in ["/tf", "/tf_static", "/robot_description", "/joint_states", "/acrobot/effort", "/rosout"] {
        assert!(got.contains(topic), "{topic} not advertised");
    }
    for c in channels {
        let info = acrobot_msgs::type_info(c["schemaName"].as_str().unwrap()).expect("an embedded type");
        assert_eq!(c["schemaName"], info.ros_type, "{c}");
        assert_eq!((c["encoding"].as_str(), c["schemaEncoding"].as_str()), (Some("cdr"), Some("ros2msg")), "{c}");
        assert_eq!(c["schema"].as_str(), Some(info.definition), "{}", c["topic"]);
    }
    assert_eq!(out["missing"], serde_json::json!([]), "channels without a message");

    let msgs = &out["messages"];
    let js = &msgs["/joint_states"];
    assert_eq!(js["name"], serde_json::json!(["shoulder", "elbow"]), "{js}");
    assert!(finite(&js["position"]) && finite(&js["velocity"]) && finite(&js["effort"]), "{js}");
    let tf = msgs["/tf"]["transforms"].as_array().expect("/tf transforms");
    let frames: Vec<(String, String)> = tf.iter().map(check_tf_edge).collect();
    assert_eq!(frames, [("base_link".into(), "link1".into()), ("link1".into(), "link2".into())]);
    for topic in ["/joint_states", "/tf"] {
        assert_eq!(&out["jazzy"][topic], &msgs[topic], "{topic}: Jazzy typestore vs advertised schema");
    }
    let st = &msgs["/tf_static"]["transforms"][0];
    assert_eq!(check_tf_edge(st), ("link2".into(), "tip".into()));
    let l2 = acrobot_sim::AcrobotParams::default().l2;
    let t = &st["transform"]["translation"];
    assert_eq!((t["x"].as_f64(), t["y"].as_f64(), t["z"].as_f64()), (Some(0.0), Some(0.0), Some(-l2)));
    let urdf = acrobot_sim::urdf::urdf(&acrobot_sim::AcrobotParams::default(), &Default::default()).unwrap();
    assert_eq!(msgs["/robot_description"]["data"].as_str(), Some(urdf.as_str()));
    assert!(msgs["/rosout"]["msg"].as_str().is_some_and(|s| !s.is_empty()), "{}", msgs["/rosout"]);

    // The node's own account.
    let node = report["nodes"].as_array().unwrap().iter().find(|n| n["kind"] == "foxglove").expect("foxglove node");
    let r = &node["summary"]["report"];
    assert_eq!((r["host"].as_str(), r["port"].as_u64()), (Some("127.0.0.1"), Some(u64::from(PORT))), "{r}");
    assert!(r["max_clients"].as_u64() >= Some(1) && r["latched_sent"].as_u64() >= Some(3), "{r}");
    let fwd = r["channels"].as_array().unwrap();
    assert!(fwd.iter().all(|c| c["forwarded"].as_u64() >= Some(1)), "{r}");
    assert!(Path::new(report["run_dir"].as_str().unwrap()).join("params/foxglove.toml").exists());
}
