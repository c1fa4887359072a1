//! Issue 5 speed goals, over real DDS (run inside `scripts/netns-run`):
//!
//! 1. round trip simulator → controller → simulator: the bench publishes a
//!    `sensor_msgs/JointState` on `/joint_states` and waits for the
//!    `acrobot_msgs/ControllerStatus` answering its stamp from a controller
//!    node (`acrobot node lqr` as a separate process when the release binary
//!    exists, else the same node loop on a thread); criterion times it, then a
//!    2000-trip loop gives median and p99; `peers/dds_roundtrip_cyclone.py`
//!    times the same exchange on Cyclone DDS (Python) in the same run;
//! 2. `acrobot run hybrid_mpc_lqr` (lockstep, 15 s at 0.02 s) end to end,
//!    node start and discovery included, wall time (3 runs).
//!
//! Results as one JSON line on stdout (and in BENCHMARKS.md, "Issue 5").

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use acrobot_msgs::{ControllerStatus, Header, JointState};
use acrobot_ros::node::RosNode;
use acrobot_ros::qos;
use acrobot_ros::stamp::stamp;
use criterion::Criterion;

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn acrobot_exe() -> Option<PathBuf> {
    let target = std::env::var("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|_| workspace().join("target"));
    Some(target.join("release/acrobot")).filter(|p| p.exists())
}

fn js(k: u64) -> JointState {
    JointState {
        header: Header { stamp: stamp(k as f64 * 0.02), frame_id: String::new() },
        name: vec!["shoulder".into(), "elbow".into()],
        position: vec![std::f64::consts::PI - 0.01, 0.01],
        velocity: vec![0.0, 0.0],
        effort: vec![0.0, 0.0],
    }
}

fn main() {
    assert_eq!(std::env::var("ACROBOT_NETNS").as_deref(), Ok("1"), "run the DDS benchmark inside scripts/netns-run");
    std::env::set_var("ROS_DOMAIN_ID", "41");
    let mut sim = RosNode::new("bench_sim", "/", Vec::new()).expect("node");
    let js_pub = sim.publisher::<JointState>("/joint_states", qos::state()).unwrap();
    let st_sub = sim.subscription::<ControllerStatus>("/acrobot/status", qos::command()).unwrap();
    let mut child = acrobot_exe().map(|exe| {
        Command::new(exe)
            .args(["node", "lqr", "--set", "effort_topic=\"/acrobot/effort\"", "--set", "status_topic=\"/acrobot/status\"", "--set", "timing=\"realtime\""])
            .env("ROS_DOMAIN_ID", "41")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start acrobot node lqr")
    });
    let controller = if child.is_some() { "acrobot node lqr (separate process)" } else { "thread" };
    if child.is_none() {
        std::thread::spawn(|| {
            let mut c = acrobot_sim::FnController::new("pd", |_t, x: &acrobot_sim::State| -(10.0 * (x[0] - std::f64::consts::PI) + 2.0 * x[2]));
            let s = acrobot_ros::controller_node::ControllerNodeSettings {
                effort_topic: "/acrobot/effort".into(),
                status_topic: "/acrobot/status".into(),
                timing: acrobot_ros::settings::Timing::Realtime,
                ..Default::default()
            };
            let _ = acrobot_ros::controller_node::run_controller_node("bench_ctrl", &mut c, &s);
        });
    }
    sim.wait_until(Duration::from_secs(20), "controller", |n| n.publisher_count("/acrobot/status") >= 1 && n.subscriber_count("/joint_states") >= 1).unwrap();
    let mut k: u64 = 0;
    let trip = |k: &mut u64| -> Duration {
        *k += 1;
        let want = stamp(*k as f64 * 0.02);
        let t0 = Instant::now();
        js_pub.publish(js(*k)).unwrap();
        let mut last_send = t0;
        loop {
            match st_sub.recv_timeout(Duration::from_millis(200)).unwrap() {
                Some(st) if st.state_stamp == want => return t0.elapsed(),
                Some(_) => {}
                None => {
                    // Not matched yet: re-send (same stamp).
                    if last_send.elapsed() > Duration::from_millis(200) {
                        js_pub.publish(js(*k)).unwrap();
                        last_send = Instant::now();
                    }
                }
            }
        }
    };
    eprintln!("[bench] controller discovered ({controller}); warming up");
    // Warm up (discovery finishing both ways).
    for _ in 0..200 {
        trip(&mut k);
    }
    eprintln!("[bench] warm-up done");
    let mut c = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3)).configure_from_args();
    c.bench_function("dds_roundtrip_sim_controller_sim", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| trip(&mut k)).sum())
    });
    let mut v: Vec<f64> = (0..2000).map(|_| trip(&mut k).as_secs_f64() * 1e6).collect();
    v.sort_by(f64::total_cmp);
    let median = v[v.len() / 2];
    let p99 = v[(0.99 * (v.len() - 1) as f64) as usize];
    if let Some(ch) = child.as_mut() {
        unsafe_sigint(ch.id());
        let _ = ch.wait();
    }
    // Cyclone DDS (Python) doing the same exchange, timed in the same run.
    let py = workspace().join(".venv-peers/bin/python");
    let cy = Command::new(&py)
        .arg(workspace().join("peers/dds_roundtrip_cyclone.py"))
        .args(["--n", "2000"])
        .env("ROS_DOMAIN_ID", "42")
        .output()
        .ok()
        .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok())
        .unwrap_or(serde_json::Value::Null);
    // End to end: the lockstep hybrid scenario, node start and discovery included.
    let mut e2e = Vec::new();
    if let Some(exe) = acrobot_exe() {
        for _ in 0..3 {
            let t0 = Instant::now();
            let st = Command::new(&exe)
                .args(["--json", "--out", "/tmp/acrobot_bench_runs", "run", "hybrid_mpc_lqr"])
                .current_dir(workspace())
                .env("ROS_DOMAIN_ID", "43")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .expect("acrobot run");
            assert!(st.success(), "hybrid_mpc_lqr failed");
            e2e.push(t0.elapsed().as_secs_f64());
        }
    }
    let out = serde_json::json!({
        "roundtrip": {"controller": controller, "n": v.len(), "median_us": median, "p99_us": p99, "goal_median_us": 500.0},
        "cyclone_python": cy,
        "ratio_median_ours_over_cyclone_python": cy["median_us"].as_f64().map(|c| median / c),
        "hybrid_mpc_lqr_lockstep_15s_wall_s": e2e,
        "goal_wall_s": 5.0,
    });
    println!("{out}");
}

fn unsafe_sigint(pid: u32) {
    let _ = Command::new("kill").args(["-2", &pid.to_string()]).status();
}
