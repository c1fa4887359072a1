//! The robust model-based hybrid (`tvlqr-lqr`, issue 13) as ROS 2 nodes over DDS, in lockstep
//! (run inside `scripts/netns-run`):
//!
//! * `shipped_robust_scenario_equals_the_in_process_design`: the shipped
//!   `acrobot_bringup/scenarios/hybrid_tvlqr_lqr.toml` as it is (estimator, `tvlqr`, `lqr`, switcher,
//!   simulator, recorder) holds the study design's defaults (`acrobot_study::design::RobustOptions`),
//!   and its 30 s run equals the in-process run of `RobustDesign::build()` through the study's runner
//!   **bit for bit**: every time, state and applied torque, every decided mode (the switch events),
//!   every applied status; the recorded bag says SUCCESS by the one success definition, like the
//!   in-process metrics, with the same reach and stay times.
//! * `fallback_over_dds_is_counted_and_equal`: the same graph on a plant with m2 10 % heavier than
//!   the model (the robustness protocol's failure case for the nominal MPC hybrid) and a tighter
//!   fallback threshold, so the TVLQR loses the reference and the energy swing-up answers: the run
//!   still equals the in-process one bit for bit, the `tvlqr` node's status and the applied
//!   `/acrobot/status` say `fallback` exactly where the in-process controller does, and the bag's
//!   metrics count those periods (`fallback_steps`).

mod dds_common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use acrobot_control::fallback::FallbackSettings;
use acrobot_ros::controller_node::ControllerNodeSettings;
use acrobot_ros::estimator_node::EstimatorNodeSettings;
use acrobot_ros::launch::{NodeSpec, Scenario};
use acrobot_ros::nodes::{EstimatorNodeParams, HybridNodeParams, NodeKind, TvlqrNodeParams};
use acrobot_ros::simulator::SimulatorSettings;
use acrobot_ros::switcher_node::SwitcherNodeSettings;
use acrobot_sim::{AcrobotParams, SolverStatus, State};
use acrobot_study::design::{Design, RobustOptions, TrackerKind};
use acrobot_study::runner::{run_one, RunResult};
use bags::metrics::{compute, MetricsSettings};
use bags::reader::{ReadRun, RunSeries};
use dds_common::*;

const SCENARIO: &str = "hybrid_tvlqr_lqr";

fn root() -> PathBuf {
    tests::peer::workspace_root()
}

fn node(sc: &Scenario, kind: NodeKind) -> &NodeSpec {
    sc.nodes.iter().find(|n| n.kind == kind).unwrap_or_else(|| panic!("{SCENARIO}.toml has no {kind} node"))
}

/// The scenario's nodes hold the design `o` (the graph is the design, not a look-alike).
fn check_scenario_is_the_design(sc: &Scenario, o: &RobustOptions) {
    let est_topic = "/estimated/joint_states";
    let (es, ep): (EstimatorNodeSettings, EstimatorNodeParams) = typed(node(sc, NodeKind::Estimator));
    let e = o.estimator.expect("the design estimates the state");
    assert_eq!(es.estimate_topic, est_topic);
    assert_eq!(
        (ep.position_gain, ep.position_to_velocity_gain, ep.velocity_gain, ep.delay_s, ep.substeps, ep.u_max),
        (e.position_gain, e.position_to_velocity_gain, e.velocity_gain, e.delay_s, e.substeps, o.u_max),
        "estimator gains"
    );
    let (ts, tp): (ControllerNodeSettings, TvlqrNodeParams) = typed(node(sc, NodeKind::Tvlqr));
    assert_eq!(ts.state_topic, est_topic);
    assert_eq!(Path::new(&tp.trajectory), o.trajectory.as_path());
    assert_eq!((tp.q, tp.r, tp.u_max), (o.q, o.r, o.u_max), "TVLQR weights");
    assert!(tp.energy_fallback);
    assert_eq!(tp.fallback_settings(), o.fallback, "fallback settings");
    assert_eq!(tp.energy_settings(), acrobot_control::energy::EnergySettings { u_max: o.u_max, ..o.energy });
    let (ls, lp): (ControllerNodeSettings, acrobot_ros::nodes::LqrNodeParams) = typed(node(sc, NodeKind::Lqr));
    assert_eq!(ls.state_topic, est_topic);
    assert_eq!((lp.q, lp.r, lp.u_max), (o.lqr_q, o.lqr_r, o.u_max), "LQR weights");
    let (ss, hp): (SwitcherNodeSettings, HybridNodeParams) = typed(node(sc, NodeKind::Hybrid));
    assert_eq!(ss.state_topic, est_topic);
    assert_eq!(ss.candidates, vec!["tvlqr".to_string(), "lqr".to_string()]);
    assert_eq!(ss.u_max, o.u_max);
    assert_eq!((hp.lqr_q, hp.lqr_r), (o.lqr_q, o.lqr_r));
    assert_eq!(o.enter_level, None, "the design estimates c_in");
    assert_eq!(hp.enter_level, 0.0, "the switcher estimates c_in too");
    assert_eq!((hp.basin_samples, hp.seed, hp.basin_grid), (o.basin_samples, o.basin_seed, o.basin_grid));
    assert!(o.plant_spread.is_none(), "the design's basin is the nominal plant's");
    // One model everywhere: the reference's (the design's) is the nodes' default plant.
    let traj = acrobot_control::trajectory::ReferenceTrajectory::load(&root().join(&o.trajectory)).unwrap();
    for p in [ep.params, lp.params, hp.params] {
        assert_eq!(p, traj.params, "the nodes' model is the reference's");
    }
    assert_eq!(sc.period, o.period);
}

/// What one lockstep run of the graph produced.
struct DdsRun {
    t: Vec<f64>,
    x: Vec<[f64; 4]>,
    u: Vec<f64>,
    /// Per state index k: the switcher's mode and the applied status (`/acrobot/status`).
    modes: BTreeMap<usize, String>,
    applied_status: BTreeMap<usize, String>,
    /// Per state index k: the `tvlqr` node's status.
    tvlqr_status: BTreeMap<usize, String>,
    bag: RunSeries,
    report: serde_json::Value,
}

fn run_graph(dir: &Path, scenario_toml: &str, domain: u16) -> DdsRun {
    // The scenario's relative paths (the trajectory) are taken from the workspace root.
    let file = dir.join("scenario.toml");
    std::fs::write(&file, scenario_toml).unwrap();
    let out = std::process::Command::new(acrobot_exe())
        .current_dir(root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["--json", "--out"])
        .arg(dir.join("runs"))
        .arg("run")
        .arg(&file)
        .output()
        .expect("acrobot run");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "acrobot run failed: {}\n{text}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(text.lines().last().unwrap_or("null")).expect("run report");
    let run_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let sim = load_run(&run_dir.join("simulator_run.json"));
    let name = report["scenario"].as_str().expect("scenario name").to_string();
    let bag = RunSeries::read(&run_dir.join(&name)).expect("the recorded bag");
    let period = 0.02;
    let k_of = |t: f64| (t / period).round() as usize;
    let mut modes = BTreeMap::new();
    for h in &bag.hybrid {
        let prev = modes.insert(k_of(h.t), h.mode.clone());
        assert!(prev.is_none_or(|p| p == h.mode), "a re-sent decision differs at t = {}", h.t);
    }
    let (mut applied_status, mut tvlqr_status) = (BTreeMap::new(), BTreeMap::new());
    for s in &bag.status {
        let map = match s.topic.as_str() {
            "/acrobot/status" => &mut applied_status,
            "/tvlqr/status" => &mut tvlqr_status,
            _ => continue,
        };
        let prev = map.insert(k_of(s.t), s.solver_status.clone());
        assert!(prev.is_none_or(|p| p == s.solver_status), "{}: a re-sent answer differs at t = {}", s.topic, s.t);
    }
    DdsRun { t: sim.t, x: sim.x, u: sim.u, modes, applied_status, tvlqr_status, bag, report }
}

/// The DDS run equals the in-process one bit for bit: times, states, torques, modes, statuses.
fn assert_bit_equal(dds: &DdsRun, r: &RunResult) {
    let traj = &r.traj;
    assert_eq!(dds.t.len(), traj.t.len(), "same number of samples");
    for k in 0..traj.t.len() {
        assert_eq!(dds.t[k].to_bits(), traj.t[k].to_bits(), "t_{k}");
        for i in 0..4 {
            assert_eq!(dds.x[k][i].to_bits(), traj.x[k][i].to_bits(), "x_{k}[{i}]: {:?} vs {:?}", dds.x[k], traj.x[k]);
        }
    }
    assert_eq!(dds.u.len(), traj.u.len(), "same number of torques");
    for (k, (a, b)) in dds.u.iter().zip(&traj.u).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "u_{k}: {a} vs {b}");
    }
    // Every decision and every applied status, state by state (the final state is answered over DDS
    // only, so the in-process controls are the first N).
    for (k, c) in traj.controls.iter().enumerate() {
        assert_eq!(dds.modes.get(&k).map(String::as_str), Some(c.mode.as_str()), "mode at step {k}");
        let st = dds.applied_status.get(&k).map(String::as_str);
        assert_eq!(st, Some(c.status.as_str()), "applied status at step {k}");
    }
    // The switch events (time and mode) as the study's metrics see them, from both sides.
    let bag_modes: Vec<(f64, acrobot_sim::Mode)> = traj
        .t
        .iter()
        .enumerate()
        .take(traj.controls.len())
        .map(|(k, t)| (*t, acrobot_sim::Mode::parse(&dds.modes[&k]).expect("a mode name")))
        .collect();
    let dds_events = acrobot_study::metrics::RunRecord { modes: bag_modes, ..Default::default() }.events();
    assert_eq!(dds_events, r.metrics.events, "switch events");
}

fn shipped() -> (Scenario, String) {
    let file = root().join("acrobot_bringup/scenarios").join(format!("{SCENARIO}.toml"));
    (Scenario::load(&file).expect("the shipped scenario parses"), std::fs::read_to_string(&file).unwrap())
}

fn node_stats<'a>(report: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    let n = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == name).expect("node in the report");
    assert_eq!(n["ok"], true, "{n}");
    &n["summary"]["stats"]
}

#[test]
fn shipped_robust_scenario_equals_the_in_process_design() {
    require_netns();
    let o = RobustOptions::with_tracker(TrackerKind::Tvlqr);
    let (sc, text) = shipped();
    check_scenario_is_the_design(&sc, &o);
    assert!(sc.nodes.iter().any(|n| n.kind == NodeKind::Recorder), "the scenario is recorded");
    let design = Design::robust(o.clone()).expect("the tvlqr-lqr design");
    let study = acrobot_study::scenario::Scenario { duration: sc.duration, ..Default::default() };
    let reference = run_one(&design, &study, &State::zeros(), 0, 0).expect("in-process run");

    let dir = scratch("dds_robust_shipped");
    let dds = run_graph(&dir, &text, 96);
    assert_bit_equal(&dds, &reference);
    assert!(!reference.metrics.events.is_empty(), "the hybrid switched to stabilize");
    // The one success definition, in process and on the recording.
    let m = compute(&dds.bag, &MetricsSettings::default()).expect("bag metrics");
    assert!(reference.metrics.success, "in process: {:?}", reference.metrics.verdict);
    assert!(m.success, "recorded: {:?}", m.failure);
    assert_eq!(m.time_to_reach_s, reference.metrics.verdict.reached_s, "first reach");
    assert_eq!(m.stayed_from_s, reference.metrics.verdict.stayed_from_s, "stayed from");
    let in_process_fallbacks = reference.traj.controls.iter().filter(|c| c.status == SolverStatus::Fallback).count();
    assert_eq!(m.fallback_steps.get("/acrobot/status").copied().unwrap_or(0), in_process_fallbacks);
    assert_eq!(m.switcher_fallbacks, 0);
    let states = reference.traj.x.len() as u64;
    let est = node_stats(&dds.report, "estimator");
    assert_eq!(est["answered"].as_u64(), Some(states), "the estimator answered every state once: {est}");
    assert_eq!((est["invalid_states"].as_u64(), est["rejected"].as_u64()), (Some(0), Some(0)), "{est}");
    for n in ["tvlqr", "lqr"] {
        assert_eq!(node_stats(&dds.report, n)["answered"].as_u64(), Some(states), "{n} answered every state once");
    }
    assert_eq!(node_stats(&dds.report, "hybrid_switcher")["fallbacks"], 0);
    eprintln!(
        "shipped {SCENARIO}: {} steps bit-equal, events {:?}, fallback periods {in_process_fallbacks}, \
         reached {:?} stayed from {:?}, wall {} s",
        reference.traj.u.len(),
        reference.metrics.events,
        m.time_to_reach_s,
        m.stayed_from_s,
        dds.report["wall_s"]
    );
}

/// The fallback case: m2 10 % heavier than the model, threshold lowered so the TVLQR is declared
/// lost during the swing-up.
const HEAVY_M2: f64 = 1.1;
const TIGHT_THRESHOLD: f64 = 0.3;

#[test]
fn fallback_over_dds_is_counted_and_equal() {
    require_netns();
    let fallback = FallbackSettings { threshold: TIGHT_THRESHOLD, ..RobustOptions::default().fallback };
    let o = RobustOptions { fallback, ..RobustOptions::with_tracker(TrackerKind::Tvlqr) };
    let plant = AcrobotParams { m2: HEAVY_M2, ..AcrobotParams::default() };
    let (mut sc, _) = shipped();
    sc.name = "hybrid_tvlqr_lqr_heavy".into();
    for n in sc.nodes.iter_mut() {
        match n.kind {
            NodeKind::Tvlqr => {
                n.params.insert("threshold".into(), TIGHT_THRESHOLD.into());
            }
            NodeKind::Simulator => {
                let s = SimulatorSettings { params: plant, ..Default::default() };
                let x0 = n.params.get("x0").cloned().expect("the shipped simulator states x0");
                *n = NodeSpec::new(&n.name, NodeKind::Simulator).with(&s).unwrap().set("x0", x0);
            }
            _ => {}
        }
    }
    check_scenario_is_the_design(&sc, &o);
    let design = Design::robust(o).expect("the design with the tight threshold");
    let study = acrobot_study::scenario::Scenario { plant: Some(plant), duration: sc.duration, ..Default::default() };
    let reference = run_one(&design, &study, &State::zeros(), 0, 0).expect("in-process run");
    let fallbacks: Vec<usize> = reference
        .traj
        .controls
        .iter()
        .enumerate()
        .filter(|(_, c)| c.status == SolverStatus::Fallback)
        .map(|(k, _)| k)
        .collect();
    assert!(!fallbacks.is_empty(), "the energy fallback never answered: the test would not exercise it");

    let dir = scratch("dds_robust_fallback");
    let dds = run_graph(&dir, &sc.to_toml().unwrap(), 97);
    assert_bit_equal(&dds, &reference);
    // The candidate's own status says `fallback` wherever the in-process swing-up half answered with
    // the energy law (while swinging up; in `stabilize` the in-process hybrid does not call it).
    for (k, c) in reference.traj.controls.iter().enumerate() {
        if c.mode == acrobot_sim::Mode::Swingup {
            assert_eq!(dds.tvlqr_status.get(&k).map(String::as_str), Some(c.status.as_str()), "tvlqr status at {k}");
        }
    }
    let m = compute(&dds.bag, &MetricsSettings::default()).expect("bag metrics");
    assert_eq!(m.fallback_steps.get("/acrobot/status").copied(), Some(fallbacks.len()), "{:?}", m.fallback_steps);
    assert!(m.fallback_steps.get("/tvlqr/status").copied().unwrap_or(0) >= fallbacks.len());
    assert_eq!(m.switcher_fallbacks, 0, "the switcher itself never fell back");
    assert_eq!(
        m.success, reference.metrics.success,
        "same verdict: {:?} vs {:?}",
        m.failure, reference.metrics.verdict
    );
    eprintln!(
        "heavy m2, threshold {TIGHT_THRESHOLD}: {} steps bit-equal, fallback from t = {:.2} s for {} period(s), \
         events {:?}, success {} (recorded {}), wall {} s",
        reference.traj.u.len(),
        fallbacks[0] as f64 * 0.02,
        fallbacks.len(),
        reference.metrics.events,
        reference.metrics.success,
        m.success,
        dds.report["wall_s"]
    );
}
