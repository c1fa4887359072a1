//! The recorder node over DDS (run inside `scripts/netns-run`).
//!
//! * `recorder_keeps_up_with_10k_joint_states_per_second`: a publisher in this
//!   process sends 20 000 JointState messages paced at 10 kHz (Reliable, the
//!   simulator's state QoS) to `acrobot node recorder`; after SIGINT the bag
//!   holds every one of them, in order, with the values sent, and the
//!   recorder saw no DDS sequence gap.
//! * `recorded_lqr_run_matches_the_simulator`: `acrobot run` of the
//!   `lqr_balance` scenario with a recorder node; the Python `mcap` +
//!   `mcap_ros2` reader decodes every `/joint_states` message of the bag with
//!   the states the simulator wrote to its own trajectory file, and `rosbags`
//!   opens the bag directory with the same counts.

#[path = "dds_common/mod.rs"]
mod dds_common;

use bags::reader::ReadRun;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use acrobot_msgs::{Header, JointState, Time};
use dds_common::{acrobot_exe, require_netns, scratch, stop_child};

/// The two tests share the loopback DDS domain: run them one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Kills the child if the test fails before stopping it (no stray recorder).
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

#[test]
fn recorder_keeps_up_with_10k_joint_states_per_second() {
    require_netns();
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("bags_throughput");
    let params = dir.join("recorder.toml");
    std::fs::write(
        &params,
        format!(
            "run_dir = {:?}\nbag_name = \"throughput\"\n[[topics]]\nname = \"/joint_states\"\ntype = \"sensor_msgs/msg/JointState\"\nqos = \"state\"\n",
            dir.display().to_string()
        ),
    )
    .unwrap();
    let mut rec = KillOnDrop(
        Command::new(acrobot_exe())
            .args(["--json", "node", "recorder", "--name", "recorder", "--params"])
            .arg(&params)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(dir.join("recorder.json")).unwrap())
            .stderr(std::fs::File::create(dir.join("recorder.log")).unwrap())
            .spawn()
            .expect("start recorder"),
    );
    let mut node = acrobot_ros::node::RosNode::new("bags_test_publisher", "/", vec![]).expect("node");
    // Exactly the simulator's state QoS (Reliable, TransientLocal, KeepLast(10)).
    let publisher = node.publisher::<JointState>("/joint_states", acrobot_ros::qos::state()).expect("publisher");
    let t0 = Instant::now();
    while node.subscriber_count("/joint_states") == 0 {
        assert!(t0.elapsed() < Duration::from_secs(20), "recorder never matched");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    const N: u64 = 20_000;
    const RATE: f64 = 10_000.0;
    let start = Instant::now();
    for k in 0..N {
        let target = start + Duration::from_secs_f64(k as f64 / RATE);
        while Instant::now() < target {
            std::hint::spin_loop();
        }
        let m = JointState {
            header: Header::new(Time { sec: (k / 10_000) as i32, nanosec: ((k % 10_000) * 100_000) as u32 }, "k"),
            name: vec!["shoulder".into(), "elbow".into()],
            position: vec![k as f64, -(k as f64)],
            velocity: vec![0.5 * k as f64, 1.0],
            effort: vec![0.0, 1e-3 * k as f64],
        };
        publisher.publish(m).expect("publish");
    }
    let wall = start.elapsed().as_secs_f64();
    eprintln!("published {N} JointState in {wall:.3} s = {:.0} msg/s", N as f64 / wall);
    std::thread::sleep(Duration::from_millis(500));
    let status = stop_child(&mut rec.0);
    assert!(
        status.success(),
        "recorder failed: {}",
        std::fs::read_to_string(dir.join("recorder.log")).unwrap_or_default()
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("recorder.json")).unwrap()).unwrap();
    assert_eq!(report["report"]["sequence_gaps"]["/joint_states"], 0, "{report}");
    let bag = dir.join("throughput");
    assert!(bag.join("metadata.yaml").exists());
    let scan = bags::scan::read_strict(&bag.join("throughput_0.mcap")).unwrap();
    assert_eq!(scan.messages.len() as u64, N, "every published message is in the bag");
    for (k, m) in scan.messages.iter().enumerate() {
        let js: JointState = acrobot_msgs::from_cdr(&m.data).unwrap();
        assert_eq!(js.position[0], k as f64, "message {k} in order");
        assert_eq!(js.effort[1], 1e-3 * k as f64);
        assert!(m.publish_time <= m.log_time + 1_000_000, "publish time is the source stamp");
    }
}

#[test]
fn recorded_lqr_run_matches_the_simulator() {
    require_netns();
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("bags_lqr_run");
    let src = tests::peer::workspace_root().join("acrobot_bringup/scenarios/lqr_balance.toml");
    let mut text = std::fs::read_to_string(&src).unwrap();
    text = text.replace("duration = 10.0", "duration = 2.0");
    if !text.contains("kind = \"recorder\"") {
        text.push_str("\n[[nodes]]\nname = \"recorder\"\nkind = \"recorder\"\n");
    }
    let scen = dir.join("lqr_balance.toml");
    std::fs::write(&scen, &text).unwrap();
    // A domain of its own, so nothing else on loopback can reach this run.
    let out = Command::new(acrobot_exe())
        .env("ROS_DOMAIN_ID", "41")
        .arg("--json")
        .arg("--out")
        .arg(&dir)
        .arg("run")
        .arg(&scen)
        .stdin(Stdio::null())
        .output()
        .expect("acrobot run");
    assert!(out.status.success(), "acrobot run failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).expect("run JSON");
    let run_dir = std::path::PathBuf::from(rep["run_dir"].as_str().unwrap());
    let sim: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("simulator_run.json")).unwrap()).unwrap();
    let bag_dir = run_dir.join("lqr_balance");
    let mcap = bag_dir.join("lqr_balance_0.mcap");
    assert!(bag_dir.join("metadata.yaml").exists());
    let py = tests::peer::run_peer("mcap_read.py", &[mcap.display().to_string(), bag_dir.display().to_string()], None);
    let msgs = py["mcap"]["messages"]["/joint_states"].as_array().unwrap();
    let ts: Vec<f64> = sim["t"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let xs: Vec<Vec<f64>> = sim["x"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect())
        .collect();
    let mut seen = vec![false; ts.len()];
    for m in msgs {
        let st = &m["header"]["stamp"];
        let t = st["sec"].as_f64().unwrap() + st["nanosec"].as_f64().unwrap() * 1e-9;
        let k =
            ts.iter().position(|tk| (tk - t).abs() < 1e-6).unwrap_or_else(|| panic!("stamp {t} not a simulator step"));
        let pos: Vec<f64> = m["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let vel: Vec<f64> = m["velocity"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(pos, xs[k][..2].to_vec(), "position at t = {t}");
        assert_eq!(vel, xs[k][2..].to_vec(), "velocity at t = {t}");
        seen[k] = true;
    }
    assert!(seen.iter().all(|&s| s), "every simulator state is in the bag");
    for topic in ["/joint_states", "/acrobot/effort"] {
        let c = py["mcap"]["counts"][topic].as_u64().unwrap();
        assert!(c > 0);
        assert_eq!(py["rosbags_dir"]["counts"][topic].as_u64(), Some(c));
        assert_eq!(py["rosbags_mcap"]["counts"][topic].as_u64(), Some(c));
    }
    assert!(py["mcap"]["metadata"]["scenario"]["toml"].as_str().unwrap().contains("lqr_balance"));
    // The recorder node stores each topic's RIHS01 type hash (channel metadata and metadata.yaml),
    // equal to the hash rosbags computes independently (rosbags' AnyReader re-checks the dir's).
    let channels = py["mcap"]["channels"].as_array().unwrap();
    let types: Vec<&str> = channels.iter().map(|c| c["schema"].as_str().unwrap()).collect();
    let req = serde_json::json!({ "types": types }).to_string();
    let hashes = tests::peer::run_peer("type_hash_rosbags.py", &[], Some(&req));
    for c in channels {
        let (topic, ty) = (c["topic"].as_str().unwrap(), c["schema"].as_str().unwrap());
        let independent = &hashes["types"][ty]["rosbags"];
        assert!(independent.as_str().is_some_and(|h| h.starts_with("RIHS01_")), "{ty}: {independent}");
        assert_eq!(&c["topic_type_hash"], independent, "{topic}: channel topic_type_hash");
        assert_eq!(&py["metadata_yaml"][topic], independent, "{topic}: metadata.yaml type_description_hash");
    }
    // Our reader gives one sample per simulator step.
    let run = bags::reader::RunSeries::read(&bag_dir).unwrap();
    assert_eq!(run.t.len(), ts.len());
}
