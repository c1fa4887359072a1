//! Faults: a controller killed mid-run, NaN and huge commands, a node that
//! fails at start — the simulator never crashes, applies the safe torque, keeps
//! publishing, and the exit status and logs say what happened.

mod dds_common;

use std::time::{Duration, Instant};

use acrobot_ros::controller_node::ControllerNodeSettings;
use acrobot_ros::launch::{NodeSpec, Scenario};
use acrobot_ros::nodes::{ConstantNodeParams, NodeKind};
use acrobot_ros::simulator::SimulatorSettings;
use acrobot_sim::{simulate_sampled, AcrobotParams, Integrator, Plant, SampledOptions, State, ZeroTorque};
use dds_common::*;

/// A constant-torque node driving the simulator, built as a value from the nodes' typed settings.
fn constant_scenario(value: f64) -> String {
    let node = ControllerNodeSettings {
        effort_topic: "/acrobot/effort".into(),
        status_topic: "/acrobot/status".into(),
        ..Default::default()
    };
    let nodes = vec![
        NodeSpec::new("bad", NodeKind::Constant).with(&node).unwrap().with(&ConstantNodeParams { value }).unwrap(),
        NodeSpec::new("simulator", NodeKind::Simulator)
            .with(&SimulatorSettings { x0: [0.3, 0.4, 0.0, 0.0], u_max: 5.0, ..Default::default() })
            .unwrap(),
    ];
    Scenario::new("fault_test", 1.0, nodes).to_toml().unwrap()
}

fn run_dir(report: &serde_json::Value) -> std::path::PathBuf {
    std::path::PathBuf::from(report["run_dir"].as_str().expect("run_dir"))
}

#[test]
fn nan_commands_are_rejected_counted_and_zero_applied() {
    require_netns();
    let dir = scratch("dds_fault_nan");
    let (status, report, log) = run_scenario(&dir, 21, &constant_scenario(f64::NAN), Duration::from_secs(60));
    assert!(status.success(), "{log}");
    let run = load_run(&run_dir(&report).join("simulator_run.json"));
    assert_eq!(run.stats["steps"], 50);
    assert_eq!(run.stats["rejected_non_finite"], 50, "{}", run.stats);
    assert!(run.u.iter().all(|u| *u == 0.0));
    // Zero torque exactly: the passive in-process run.
    let plant = Plant::new(AcrobotParams::default(), Integrator::default()).unwrap();
    let passive =
        simulate_sampled(&plant, &mut ZeroTorque, &State::new(0.3, 0.4, 0.0, 0.0), &SampledOptions::new(0.02, 1.0))
            .unwrap();
    assert!(max_state_diff(&run.x, &passive.x) <= 1e-12);
    let sim_log = std::fs::read_to_string(run_dir(&report).join("logs/simulator.log")).unwrap();
    assert!(sim_log.contains("rejected non-finite command"), "{sim_log}");
}

#[test]
fn huge_commands_are_clamped_and_counted() {
    require_netns();
    let dir = scratch("dds_fault_huge");
    let (status, report, log) = run_scenario(&dir, 22, &constant_scenario(1e9), Duration::from_secs(60));
    assert!(status.success(), "{log}");
    let run = load_run(&run_dir(&report).join("simulator_run.json"));
    assert_eq!(run.stats["clamped"], 50, "{}", run.stats);
    assert_eq!(run.stats["rejected_non_finite"], 0);
    assert!(run.u.iter().all(|u| *u == 5.0), "{:?}", run.u);
    let inf =
        run_scenario(&scratch("dds_fault_inf"), 22, &constant_scenario(f64::NEG_INFINITY), Duration::from_secs(60));
    assert!(inf.0.success());
    let run = load_run(&run_dir(&inf.1).join("simulator_run.json"));
    assert_eq!(run.stats["rejected_non_finite"], 50, "-inf is rejected, not clamped");
}

#[test]
fn killed_controller_means_zero_torque_and_the_states_keep_flowing() {
    require_netns();
    let dir = scratch("dds_fault_kill");
    let traj = dir.join("sim.json");
    let mut ctrl = spawn_node(
        &dir,
        23,
        "constant",
        "pusher",
        &[
            "value=1.0".into(),
            "timing=\"realtime\"".into(),
            "effort_topic=\"/acrobot/effort\"".into(),
            "status_topic=\"/acrobot/status\"".into(),
        ],
    );
    let mut sim = spawn_node(
        &dir,
        23,
        "simulator",
        "simulator",
        &[
            "timing=\"realtime\"".into(),
            "duration=3.0".into(),
            "stale_periods=5".into(),
            "wait_subscribers=1".into(),
            "wait_command=true".into(),
            format!("trajectory_out=\"{}\"", traj.display()),
        ],
    );
    // Kill the controller about 1 s into the run (the simulator logs when it starts stepping).
    let start = Instant::now();
    while !read_log(&dir, "simulator").contains("running") {
        assert!(start.elapsed() < Duration::from_secs(30), "simulator never started: {}", read_log(&dir, "simulator"));
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(1000));
    ctrl.kill().expect("SIGKILL the controller");
    let _ = ctrl.wait();
    let status = wait_child(&mut sim, Duration::from_secs(30), "simulator");
    assert!(status.success(), "the simulator must survive its controller: {}", read_log(&dir, "simulator"));
    let run = load_run(&traj);
    assert_eq!(run.stats["steps"], 150, "kept stepping and publishing to the end");
    assert_eq!(run.stats["timeouts"], 1, "{}", run.stats);
    let first = run.u.iter().position(|u| *u == 1.0).expect("the controller drove the plant at first");
    let last = run.u.iter().rposition(|u| *u == 1.0).unwrap();
    assert!(first < 20, "first command applied at step {first}");
    assert!((40..110).contains(&last), "last command at step {last} (killed ~1 s in)");
    // After the kill and the 0.1 s staleness limit (5 periods), zero torque to the end; u[k] is the mean
    // torque over a period (1 ms zero-order-hold steps), so the period in which the command goes stale is
    // partly driven.
    assert!(run.u[last + 1] < 1.0 && run.u[last + 2..].iter().all(|u| *u == 0.0), "{:?}", &run.u[last..]);
    assert!(run.u.len() - last > 30);
    let log = read_log(&dir, "simulator");
    assert!(log.contains("command timeout"), "{log}");
}

#[test]
fn a_failing_node_fails_the_run_and_the_report_names_it() {
    require_netns();
    let dir = scratch("dds_fault_badnode");
    // r = -1 is not a valid LQR weight: the lqr node exits with an error at start.
    let sc = r#"
name = "bad_lqr"
duration = 0.5
startup_timeout = 3.0
[[nodes]]
name = "lqr"
kind = "lqr"
[nodes.params]
r = -1.0
effort_topic = "/acrobot/effort"
status_topic = "/acrobot/status"
[[nodes]]
name = "simulator"
kind = "simulator"
[nodes.params]
discovery_timeout = 2.0
"#;
    let (status, report, log) = run_scenario(&dir, 24, sc, Duration::from_secs(60));
    assert!(!status.success(), "the run must fail");
    assert_eq!(report["ok"], false, "{report}");
    let nodes = report["nodes"].as_array().unwrap();
    let lqr = nodes.iter().find(|n| n["name"] == "lqr").unwrap();
    assert_eq!(lqr["ok"], false);
    assert_ne!(lqr["exit_code"], 0);
    let sim = nodes.iter().find(|n| n["name"] == "simulator").unwrap();
    assert_eq!(sim["ok"], false, "no command writer: the simulator's discovery times out");
    assert!(sim["problem"].as_str().unwrap().contains("discovery timed out"), "{sim}");
    assert!(log.contains("lqr"), "{log}");
}

#[test]
fn nodes_refuse_to_open_a_participant_outside_the_netns() {
    // Only a range wider than LOCALHOST is refused (LOCALHOST stays on loopback: tests/tests/dds_loopback.rs).
    require_netns();
    let out = std::process::Command::new(acrobot_exe())
        .args(["node", "simulator", "--set", "duration=0.1"])
        .env_remove("ACROBOT_NETNS")
        .env_remove("ACROBOT_ALLOW_HOST_NETWORK")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("scripts/netns-run"), "{err}");
}

#[test]
fn switcher_falls_back_to_zero_when_its_candidate_is_missing_and_says_so() {
    require_netns();
    let dir = scratch("dds_fault_missing_candidate");
    // The swing-up candidate "mpc" is never started: from hanging down the switcher is in
    // swing-up mode, so every step must be the safe fallback (zero torque), counted.
    let sc = r#"
name = "missing_candidate"
duration = 1.0
[[nodes]]
name = "lqr"
kind = "lqr"
[[nodes]]
name = "hybrid_switcher"
kind = "hybrid"
[nodes.params]
candidates = ["mpc", "lqr"]
candidate_wait = 0.05
# "mpc" never comes: do not wait the default 10 s for its writer before starting.
candidate_discovery_timeout = 1.0
enter_level = 1.0
[[nodes]]
name = "simulator"
kind = "simulator"
[nodes.params]
x0 = [0.2, 0.0, 0.0, 0.0]
"#;
    let (status, report, log) = run_scenario(&dir, 25, sc, Duration::from_secs(60));
    assert!(status.success(), "{log}\n{report}");
    let run = load_run(&run_dir(&report).join("simulator_run.json"));
    assert!(run.u.iter().all(|u| *u == 0.0), "{:?}", run.u);
    let sw = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "hybrid_switcher").unwrap();
    // 50 control steps + the final state the simulator publishes at t = 1 s.
    assert_eq!(sw["summary"]["stats"]["fallbacks"], 51, "{sw}");
    let sw_log = std::fs::read_to_string(run_dir(&report).join("logs/hybrid_switcher.log")).unwrap();
    assert!(sw_log.contains("fallback to zero torque (no answer yet)"), "{sw_log}");
}
