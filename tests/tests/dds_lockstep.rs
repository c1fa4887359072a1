//! Lockstep over DDS reproduces the in-process closed loop.
//!
//! The scenario runs as separate processes (`acrobot run`: simulator + LQR node
//! over rustdds); the in-process reference is `acrobot_sim::simulate_sampled`
//! with the same plant, the same `LqrController` and t_k = k·period. Every
//! state must agree to 1e-9 (the protocol makes it bit-exact).

mod dds_common;

use std::time::Duration;

use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_ros::controller_node::ControllerNodeSettings;
use acrobot_ros::launch::{NodeSpec, Scenario};
use acrobot_ros::nodes::{HybridNodeParams, LqrNodeParams, MpcNodeParams, NodeKind};
use acrobot_ros::simulator::SimulatorSettings;
use acrobot_ros::switcher_node::SwitcherNodeSettings;
use acrobot_sim::{simulate_sampled, AcrobotParams, Integrator, Plant, SampledOptions, State};
use dds_common::*;

const X0: [f64; 4] = [std::f64::consts::PI - 0.05, 0.05, 0.0, 0.0];

/// Simulator + LQR node, built as a value from the nodes' typed settings.
fn lqr_scenario(duration: f64) -> Scenario {
    let lqr = ControllerNodeSettings {
        effort_topic: "/acrobot/effort".into(),
        status_topic: "/acrobot/status".into(),
        ..Default::default()
    };
    let nodes = vec![
        NodeSpec::new("lqr", NodeKind::Lqr).with(&lqr).unwrap().with(&lqr_params()).unwrap(),
        NodeSpec::new("simulator", NodeKind::Simulator)
            .with(&SimulatorSettings { x0: X0, u_max: 5.0, ..Default::default() })
            .unwrap(),
    ];
    Scenario::new("lockstep_lqr_test", duration, nodes)
}

fn lqr_params() -> LqrNodeParams {
    LqrNodeParams { q: [10.0, 10.0, 1.0, 1.0], r: 1.0, u_max: 5.0, ..Default::default() }
}

#[test]
fn lockstep_lqr_over_dds_equals_in_process() {
    require_netns();
    let dir = scratch("dds_lockstep_lqr");
    let (status, report, log) = run_scenario(&dir, 11, &lqr_scenario(5.0).to_toml().unwrap(), Duration::from_secs(60));
    assert!(status.success(), "acrobot run failed ({status}):\n{log}\n{report}");
    assert_eq!(report["ok"], true, "{report}");
    let run_dir = std::path::PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let dds = load_run(&run_dir.join("simulator_run.json"));

    let params = AcrobotParams::default();
    let plant = Plant::new(params, Integrator::default()).unwrap();
    let mut lqr = lqr_params().build("lqr").unwrap();
    let x0 = State::from(X0);
    let reference = simulate_sampled(&plant, &mut lqr, &x0, &SampledOptions::new(0.02, 5.0).with_u_max(5.0)).unwrap();

    assert_eq!(dds.t.len(), reference.t.len(), "same number of samples");
    for (k, (a, b)) in dds.t.iter().zip(&reference.t).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "t_{k}");
    }
    let dx = max_state_diff(&dds.x, &reference.x);
    assert!(dx <= 1e-9, "max state difference DDS vs in-process = {dx:e}");
    let du = dds.u.iter().zip(&reference.u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(du <= 1e-9, "max torque difference = {du:e}");
    // The run did something (the LQR pushed back from the perturbation) and balanced.
    assert!(dds.u.iter().any(|u| u.abs() > 0.1), "LQR torques all ~0?");
    let xf = dds.x.last().unwrap();
    assert!((xf[0] - std::f64::consts::PI).abs() < 1e-2 && xf[1].abs() < 1e-2, "not balanced: {xf:?}");
    assert_eq!(dds.stats["steps"], 250);
    assert_eq!(dds.stats["rejected_non_finite"], 0);
    eprintln!("lockstep LQR: max |dx| = {dx:e}, wall {} s", report["wall_s"]);
}

/// The course's Task 4 hybrid (MPC swing-up → LQR balance) as four processes —
/// simulator, mpc, lqr, hybrid switcher — equals the in-process
/// `HybridController` run to 1e-9 in every state, from hanging down, 15 s.
#[test]
fn lockstep_hybrid_over_dds_equals_in_process() {
    use acrobot_control::hybrid::{estimate_basin, BasinSettings, HybridController, Switcher, SwitcherSettings};
    use acrobot_control::mpc::{MpcSettings, MpcTracker, Terminal};
    use acrobot_control::reference::Reference;
    use acrobot_control::trajectory::ReferenceTrajectory;
    use acrobot_sim::metrics::UprightRegion;
    use acrobot_sim::model::upright;

    require_netns();
    let root = tests::peer::workspace_root();
    let traj_file = root.join("trajectories/swingup_T5_N100.json");
    // A QP time cap far above any solve, so a busy CPU cannot change an answer (same in both runs).
    let max_time = 2.0;
    let mpc_params =
        MpcNodeParams { trajectory: traj_file.display().to_string(), max_time_s: max_time, ..Default::default() };
    let switcher = SwitcherNodeSettings { candidates: vec!["mpc".into(), "lqr".into()], ..Default::default() };
    let hybrid_params = HybridNodeParams { enter_level: 0.0, basin_samples: 400, seed: 0, ..Default::default() };
    let nodes = vec![
        NodeSpec::new("mpc", NodeKind::Mpc).with(&mpc_params).unwrap(),
        NodeSpec::new("lqr", NodeKind::Lqr),
        NodeSpec::new("hybrid_switcher", NodeKind::Hybrid).with(&switcher).unwrap().with(&hybrid_params).unwrap(),
        NodeSpec::new("simulator", NodeKind::Simulator),
    ];
    let sc = Scenario::new("lockstep_hybrid_test", 15.0, nodes).to_toml().unwrap();
    let dir = scratch("dds_lockstep_hybrid");
    let (status, report, log) = run_scenario(&dir, 12, &sc, Duration::from_secs(120));
    assert!(status.success(), "acrobot run failed ({status}):\n{log}\n{report}");
    let run_dir = std::path::PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let dds = load_run(&run_dir.join("simulator_run.json"));

    // In process: the same design, built from the library calls.
    let params = AcrobotParams::default();
    let q = diag_q(&[10.0, 10.0, 1.0, 1.0]).unwrap();
    let (mut lqr, sol) = LqrController::upright_with_solution(&params, &q, 1.0, Some(5.0)).unwrap();
    let plant = Plant::new(params, Integrator::Rk4 { substeps: 10 }).unwrap();
    let basin = estimate_basin(
        &plant,
        &mut lqr,
        &UprightRegion::default(),
        &upright(),
        &sol.s,
        400,
        0,
        &BasinSettings { period: 0.02, u_max: 5.0, ..Default::default() },
    )
    .unwrap();
    let switcher = Switcher::new(SwitcherSettings::new(sol.s, basin.level)).unwrap();
    let reference = Reference::new(&ReferenceTrajectory::load(&traj_file).unwrap()).unwrap();
    let ms = MpcSettings {
        horizon: 20,
        period: 0.02,
        q,
        r: 0.1,
        terminal: Terminal::RiccatiSweep { extension_s: 10.0 },
        u_max: 5.0,
        max_time_s: max_time,
        ..Default::default()
    };
    let mpc = MpcTracker::new(reference, ms).unwrap();
    let mut hybrid = HybridController::new(switcher, mpc, lqr, 5.0).unwrap();
    let plant = Plant::new(params, Integrator::default()).unwrap();
    let reference_run =
        simulate_sampled(&plant, &mut hybrid, &State::zeros(), &SampledOptions::new(0.02, 15.0).with_u_max(5.0))
            .unwrap();

    let dx = max_state_diff(&dds.x, &reference_run.x);
    assert!(dx <= 1e-9, "max state difference DDS vs in-process hybrid = {dx:e}");
    assert!(!hybrid.events().is_empty(), "the hybrid switched to stabilize");
    let xf = dds.x.last().unwrap();
    assert!((xf[0] - std::f64::consts::PI).abs() < 1e-3 && xf[1].abs() < 1e-3, "balanced at the end: {xf:?}");
    let sw = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "hybrid_switcher").unwrap();
    assert_eq!(sw["summary"]["stats"]["fallbacks"], 0, "{sw}");
    eprintln!(
        "lockstep hybrid: max |dx| = {dx:e}, {} switch event(s), wall {} s",
        hybrid.events().len(),
        report["wall_s"]
    );
}
