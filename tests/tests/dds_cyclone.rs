//! Interop with an independent DDS implementation: Python Cyclone DDS
//! (`peers/dds_cyclone_node.py`) as `ros2 topic echo` / `ros2 topic pub` would
//! be under rmw_cyclonedds.
//!
//! One run, three checks: a Cyclone subscriber on `rt/joint_states` receives
//! the simulator's states with the values the simulator integrated (compared
//! with its own trajectory file, bit for bit), the Cyclone publisher on
//! `rt/acrobot/effort` drives the simulator (the applied torque is the value it
//! sent), and the simulator node is announced in `ros_discovery_info`. A raw
//! rustdds reader in this process (the recorder's `RawSubscription`) receives
//! the same samples as bytes that decode to the same messages. Cyclone's builtin topics
//! (DCPSPublication / DCPSSubscription) list our endpoints with their DDS type names and USER_DATA,
//! each with `typehash=RIHS01_<hex>;` as an rmw puts it (check 5).

mod dds_common;

use std::time::Duration;

use acrobot_msgs::JointState;
use acrobot_ros::raw::RawSubscription;
use dds_common::*;

#[test]
fn cyclone_echo_and_pub_drive_the_simulator() {
    require_netns();
    let dir = scratch("dds_cyclone");
    let traj = dir.join("sim.json");
    let effort = 1.25;
    // Real time, 2 s at 50 Hz; waits for 2 readers (Cyclone + our raw reader) and the Cyclone writer.
    let mut sim = spawn_node(
        &dir,
        0,
        "simulator",
        "simulator",
        &[
            "timing=\"realtime\"".into(),
            "duration=2.0".into(),
            "wait_subscribers=2".into(),
            "wait_command=true".into(),
            "x0=[0.3, 0.4, 0.0, 0.0]".into(),
            format!("trajectory_out=\"{}\"", traj.display()),
        ],
    );
    // Raw reader in a thread (this test process is a DDS participant too).
    let raw = std::thread::spawn(|| {
        let ctx = acrobot_ros::env::context(&acrobot_ros::env::DdsEnv::from_env().unwrap()).unwrap();
        let sub = RawSubscription::new(
            &ctx,
            "/joint_states",
            "sensor_msgs/msg/JointState",
            &acrobot_ros::qos::state_reader(),
        )
        .unwrap();
        let mut got = Vec::new();
        let start = std::time::Instant::now();
        while start.elapsed() < Duration::from_secs(12) && got.len() < 101 {
            match sub.take().unwrap() {
                Some(s) => got.push(s),
                None => std::thread::sleep(Duration::from_millis(2)),
            }
        }
        got
    });
    let peer = tests::peer::run_peer(
        "dds_cyclone_node.py",
        &[
            "--seconds".into(),
            "15".into(),
            "--effort".into(),
            effort.to_string(),
            "--min-samples".into(),
            "101".into(),
            "--after".into(),
            "0.3".into(),
        ],
        None,
    );
    let status = wait_child(&mut sim, Duration::from_secs(30), "simulator");
    assert!(status.success(), "simulator failed: {}", read_log(&dir, "simulator"));
    let run = load_run(&traj);
    assert_eq!(run.t.len(), 101);

    // 1. Cyclone's samples carry exactly the simulator's states.
    let states = peer["joint_states"].as_array().expect("joint_states");
    assert!(states.len() >= 101, "Cyclone received {} of 101 states", states.len());
    let mut matched = 0;
    for s in states {
        let t = s["sec"].as_f64().unwrap() + s["nanosec"].as_f64().unwrap() * 1e-9;
        let k = (t / 0.02).round() as usize;
        assert!(k < run.x.len(), "stamp {t} beyond the run");
        assert_eq!(s["name"], serde_json::json!(["shoulder", "elbow"]));
        let pos: Vec<f64> = s["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let vel: Vec<f64> = s["velocity"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let eff: Vec<f64> = s["effort"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(pos, vec![run.x[k][0], run.x[k][1]], "position at k = {k}");
        assert_eq!(vel, vec![run.x[k][2], run.x[k][3]], "velocity at k = {k}");
        let applied_before = if k == 0 { 0.0 } else { run.u[k - 1] };
        assert_eq!(eff, vec![0.0, applied_before], "effort at k = {k}");
        matched += 1;
    }
    assert!(matched >= 101);
    // The initial state is the configured one (not a default).
    assert_eq!(run.x[0], [0.3, 0.4, 0.0, 0.0]);

    // 2. Cyclone's Float64 drove the plant: every step after the first command applied it.
    let driven = run.u.iter().filter(|u| **u == effort).count();
    assert!(driven >= 95, "only {driven}/100 steps applied the Cyclone command; u = {:?}", run.u);
    assert!(peer["published"].as_u64().unwrap() > 100);

    // 3. The simulator announced itself in ros_discovery_info.
    let nodes = peer["nodes"].as_array().unwrap();
    assert!(nodes.iter().any(|n| n[1] == "simulator" && n[0] == "/"), "nodes seen by Cyclone: {nodes:?}");

    // 5. Endpoint discovery data as Cyclone sees it: like rmw_cyclonedds / rmw_fastrtps, every endpoint of
    // our types announces `typehash=RIHS01_<hex>;` in its USER_DATA (rustdds patched to send it,
    // vendor/rustdds/ACROBOT_PATCH.md; the hash from acrobot_msgs::type_hash, itself checked against
    // rosbags in msgs_type_hash). Cyclone decodes PID_USER_DATA itself, so this is the wire format.
    let eps = peer["endpoints"].as_array().expect("endpoints");
    let on = |topic: &str, kind: &str| eps.iter().any(|e| e["topic"] == topic && e["kind"] == kind);
    assert!(on("rt/joint_states", "publication") && on("rt/joint_states", "subscription"), "{eps:?}");
    assert!(on("rt/acrobot/effort", "subscription"), "the simulator's command reader: {eps:?}");
    let mut ours = 0;
    for e in eps {
        let ty = e["type"].as_str().unwrap();
        // ros2-client's own endpoints (rt/parameter_events: rcl_interfaces) are not our types. (Its
        // spinner also subscribes rt/clock as builtin_interfaces/Time, not rosgraph_msgs/Clock:
        // ros2-client 0.12.1 src/node.rs `clock_topic`; same CDR layout, different type name.)
        if acrobot_msgs::type_info(ty).is_none() {
            assert!(e["topic"] == "rt/parameter_events", "unexpected endpoint {e}");
            continue;
        }
        ours += 1;
        let hash = acrobot_msgs::type_hash(ty).expect("embedded types hash");
        let ud = e["user_data"].as_str().unwrap();
        assert_eq!(ud, format!("typehash={hash};"), "USER_DATA of {} {} ({ty})", e["kind"], e["topic"]);
    }
    assert!(ours >= 3);
    let list: Vec<String> = eps.iter().map(|e| format!("{} {} {}", e["kind"], e["topic"], e["type"])).collect();
    eprintln!("{ours} endpoints of our types seen by Cyclone, each with its type hash in USER_DATA:");
    eprintln!("  {}", list.join("\n  "));

    // 4. Raw payloads: what the recorder gets decodes to the same states.
    let raw = raw.join().expect("raw reader thread");
    assert!(raw.len() >= 101, "raw reader got {}", raw.len());
    for r in &raw {
        assert_eq!(&r.bytes[..4], &[0, 1, 0, 0], "CDR_LE encapsulation header");
        let js: JointState = acrobot_msgs::from_cdr(&r.bytes).expect("raw bytes decode");
        let k = (js.header.stamp.as_secs_f64() / 0.02).round() as usize;
        assert_eq!(js.position, vec![run.x[k][0], run.x[k][1]]);
        // Re-encoding gives the received bytes back (byte-exact pass-through).
        assert_eq!(acrobot_msgs::to_cdr(&js).unwrap(), r.bytes);
    }
    let seqs: Vec<i64> = raw.iter().map(|r| r.sequence_number).collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "sequence numbers contiguous: {seqs:?}");
}
