//! Bags read back by independent readers: Python `mcap` + `mcap-ros2-support`
//! (`read_ros2_messages`) and `rosbags` (`AnyReader`, on the bare `.mcap` and
//! on the rosbag2 directory). A closed-loop run simulated in-process is
//! recorded as the node graph publishes it; every decoded message must carry
//! the values that were written, counts must match on all readers, and the
//! ROS 2 profile details (schemas, encodings, QoS metadata, metadata records)
//! must be what rosbag2 writes. Each topic's RIHS01 type hash (channel metadata `topic_type_hash`,
//! `metadata.yaml` / `serialized_metadata` `type_description_hash`) must equal the hash rosbags and
//! rosidl compute independently (`peers/type_hash_rosbags.py`); rosbags' `AnyReader` on the bag
//! directory also re-hashes every schema itself and refuses a bag whose hash differs.

use acrobot_msgs::{ControllerStatus, Float64, HybridStatus, JointState, RosMessage};
use acrobot_sim::{AcrobotParams, Control, Controller, Integrator, Plant, SampledOptions, SolverStatus, State};
use bags::reader::ReadRun;
use bags::synth::{record_trajectory, RunMeta};
use bags::{BagWriter, WriterSettings};
use serde_json::Value;
use tests::peer::run_peer;

/// A deterministic controller with two modes and non-trivial solve times.
struct TwoMode {
    k: u64,
}

impl Controller for TwoMode {
    fn control(&mut self, t: f64, x: &State) -> Control {
        self.k += 1;
        let (u, mode) = if t < 1.0 {
            (2.0 * (3.0 * t).sin(), acrobot_sim::Mode::Swingup)
        } else {
            (-3.0 * x[1] - 0.5 * x[3], acrobot_sim::Mode::Stabilize)
        };
        Control::new(u, mode).with_status(SolverStatus::Solved, 1e-4 * (self.k % 7) as f64)
    }
    fn name(&self) -> &str {
        "twomode"
    }
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d =
        tests::peer::workspace_root().join("target").join("bags-tests").join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.parent().unwrap()).unwrap();
    d
}

fn as_f64s(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

#[test]
fn python_readers_decode_every_message_with_written_values() {
    let params = AcrobotParams::default();
    let plant = Plant::new(params, Integrator::default()).unwrap();
    let x0 = State::new(0.3, 0.4, 0.0, 0.0);
    let traj =
        acrobot_sim::simulate_sampled(&plant, &mut TwoMode { k: 0 }, &x0, &SampledOptions::new(0.02, 3.0)).unwrap();
    let dir = temp_dir("interop").join("interop_run");
    let w = BagWriter::create_bag_dir(&dir, WriterSettings::default()).unwrap();
    let meta = RunMeta {
        scenario: "interop".into(),
        scenario_text: "[run]\nduration = 3.0\n".into(),
        params,
        ..Default::default()
    };
    let base_ns = 1_700_000_000_000_000_000u64;
    let summary = record_trajectory(w, &traj, "twomode", &meta, base_ns).unwrap();
    let mcap = summary.mcap_path.clone();
    assert!(dir.join("metadata.yaml").exists());

    let out = run_peer("mcap_read.py", &[mcap.display().to_string(), dir.display().to_string()], None);
    let m = &out["mcap"];
    assert_eq!(m["profile"], "ros2");
    // Schemas: pkg/msg/Type, ros2msg, the full definition with dependencies.
    for s in m["schemas"].as_array().unwrap() {
        assert_eq!(s["encoding"], "ros2msg");
        let name = s["name"].as_str().unwrap();
        let info = acrobot_msgs::type_info(name).unwrap_or_else(|| panic!("unknown schema {name}"));
        assert_eq!(s["data"].as_str().unwrap(), info.definition);
    }
    for c in m["channels"].as_array().unwrap() {
        assert_eq!(c["message_encoding"], "cdr");
        let q = &c["qos"][0];
        assert_eq!(q["reliability"], "reliable", "{c}");
        assert_eq!(q["history"], "keep_last");
        assert_eq!(q["durability"], "volatile");
        assert_eq!(q["depth"], 10);
        assert!(c["metadata_keys"].as_array().unwrap().iter().any(|k| k == "offered_qos_profiles"));
    }
    for name in ["run", "scenario", "plant_parameters", "node_parameters", "controller_settings", "rosbag2"] {
        assert!(m["metadata"].get(name).is_some(), "metadata record {name} missing: {}", m["metadata"]);
    }
    assert_eq!(m["metadata"]["scenario"]["toml"], "[run]\nduration = 3.0\n");
    assert_eq!(m["metadata"]["plant_parameters"]["g"].as_str().unwrap().parse::<f64>().unwrap(), params.g);

    // Counts: what we wrote, on all three readers.
    let n = traj.t.len() as u64;
    let nu = traj.u.len() as u64;
    let expected =
        [("/joint_states", n), ("/clock", n), ("/acrobot/effort", nu), ("/twomode/status", nu), ("/hybrid/status", nu)];
    for (topic, count) in expected {
        assert_eq!(summary.counts[topic], count, "{topic}");
        assert_eq!(m["counts"][topic].as_u64(), Some(count), "mcap_ros2 count of {topic}");
        assert_eq!(out["rosbags_mcap"]["counts"][topic].as_u64(), Some(count), "rosbags .mcap count of {topic}");
        assert_eq!(out["rosbags_dir"]["counts"][topic].as_u64(), Some(count), "rosbags dir count of {topic}");
        let seq: Vec<u64> = m["sequences"][topic].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        assert_eq!(seq, (0..count).collect::<Vec<_>>(), "sequence of {topic}");
    }
    assert_eq!(out["rosbags_dir"]["types"]["/joint_states"], JointState::ROS_TYPE);
    assert_eq!(out["rosbags_dir"]["qos"]["/joint_states"][0]["reliability"], "reliable");
    assert_eq!(out["rosbags_mcap"]["qos"]["/joint_states"][0]["reliability"], "reliable");

    // Type hashes: channel metadata, the serialized_metadata record, metadata.yaml and rosbags'
    // connection digests all carry the independently computed RIHS01 hash of the topic's type.
    let channels = m["channels"].as_array().unwrap();
    let types: Vec<&str> = channels.iter().map(|c| c["schema"].as_str().unwrap()).collect();
    let peer = run_peer("type_hash_rosbags.py", &[], Some(&serde_json::json!({ "types": types }).to_string()));
    let mut hash_failures = Vec::new();
    for c in channels {
        let (topic, ty) = (c["topic"].as_str().unwrap(), c["schema"].as_str().unwrap());
        let independent = &peer["types"][ty]["rosbags"];
        assert_eq!(independent, &peer["types"][ty]["rosidl"], "{ty}: the two peers agree");
        let ours = acrobot_msgs::type_hash(ty).unwrap();
        let found = [
            ("ours", Value::from(ours)),
            ("channel topic_type_hash", c["topic_type_hash"].clone()),
            ("serialized_metadata", m["serialized_type_hashes"][topic].clone()),
            ("metadata.yaml", out["metadata_yaml"][topic].clone()),
            ("rosbags dir digest", out["rosbags_dir"]["digests"][topic].clone()),
        ];
        for (what, h) in found {
            if &h != independent {
                hash_failures.push(format!("{topic} ({ty}): {what} {h}, rosbags/rosidl {independent}"));
            }
        }
    }
    assert!(hash_failures.is_empty(), "{}", hash_failures.join("\n"));

    // Values: every joint state, command and status as written.
    for reader in [&m["messages"], &out["rosbags_mcap"]["messages"], &out["rosbags_dir"]["messages"]] {
        let js = reader["/joint_states"].as_array().unwrap();
        for (k, msg) in js.iter().enumerate() {
            let x = traj.x[k];
            assert_eq!(as_f64s(&msg["position"]), vec![x[0], x[1]], "position {k}");
            assert_eq!(as_f64s(&msg["velocity"]), vec![x[2], x[3]], "velocity {k}");
            let u = traj.u.get(k).or(traj.u.last()).copied().unwrap();
            assert_eq!(as_f64s(&msg["effort"]), vec![0.0, u], "effort {k}");
            assert_eq!(msg["name"], serde_json::json!(["shoulder", "elbow"]));
            let st = &msg["header"]["stamp"];
            let t = st["sec"].as_f64().unwrap() + st["nanosec"].as_f64().unwrap() * 1e-9;
            assert!((t - traj.t[k]).abs() < 1e-9, "stamp {k}: {t} vs {}", traj.t[k]);
        }
        let eff = reader["/acrobot/effort"].as_array().unwrap();
        for (k, msg) in eff.iter().enumerate() {
            assert_eq!(msg["data"].as_f64().unwrap(), traj.u[k]);
        }
        let status = reader["/twomode/status"].as_array().unwrap();
        for (k, msg) in status.iter().enumerate() {
            assert_eq!(msg["mode"], traj.controls[k].mode.as_str());
            assert_eq!(msg["solve_time"].as_f64().unwrap(), traj.controls[k].solve_time_s);
            assert_eq!(msg["solver_status_name"], "solved");
            assert_eq!(msg["solver_status"].as_u64(), Some(ControllerStatus::SOLVER_SOLVED as u64));
        }
        let hybrid = reader["/hybrid/status"].as_array().unwrap();
        assert_eq!(hybrid.last().unwrap()["switch_count"].as_u64(), Some(1));
    }
    // Log and publish times as written.
    let lt: Vec<u64> =
        m["log_times"]["/joint_states"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    for (k, l) in lt.iter().enumerate() {
        assert_eq!(*l, base_ns + (traj.t[k] * 1e9).round() as u64);
    }
    assert_eq!(m["publish_times"]["/joint_states"], m["log_times"]["/joint_states"]);

    // Our own reader agrees with what was written too.
    let run = bags::reader::RunSeries::read(&dir).unwrap();
    assert_eq!(run.t.len(), traj.t.len());
    assert_eq!(run.x, traj.x);
    assert_eq!(run.label, "interop");
    assert_eq!(run.params, params);
    let metrics = bags::metrics::compute(&run, &Default::default()).unwrap();
    assert_eq!(metrics.mode_switches, 1);
    let int_u2: f64 = traj.control_energy();
    assert!((metrics.int_u2 - int_u2).abs() < 1e-12 * (1.0 + int_u2), "{} vs {int_u2}", metrics.int_u2);
    assert_eq!(metrics.peak_abs_u, traj.peak_abs_u());
    // Types other readers agree on.
    let _ = (Float64::ROS_TYPE, HybridStatus::ROS_TYPE);
}
