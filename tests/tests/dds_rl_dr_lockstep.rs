//! The domain-randomized RL hybrid (`rl-dr`, issue 14) as ROS 2 nodes over DDS, in lockstep (run
//! inside `scripts/netns-run`): the shipped `acrobot_bringup/scenarios/hybrid_rl_dr.toml` as it is
//! (estimator, two RL executors, switcher, simulator, recorder) holds the study design's defaults
//! (`acrobot_study::design::RlOptions::domain_randomized`), and its 30 s run equals the in-process
//! run of that design through the study's runner: every time, state and applied torque to 1e-9,
//! every decided mode and the switch events; the recorded bag says SUCCESS by the one success
//! definition, with the in-process reach and stay times.

mod dds_common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use acrobot_ros::controller_node::ControllerNodeSettings;
use acrobot_ros::estimator_node::EstimatorNodeSettings;
use acrobot_ros::launch::{NodeSpec, Scenario};
use acrobot_ros::nodes::{EstimatorNodeParams, HybridNodeParams, NodeKind, RlNodeParams};
use acrobot_ros::switcher_node::SwitcherNodeSettings;
use acrobot_sim::State;
use acrobot_study::design::{ControllerKind, Design, RlOptions};
use acrobot_study::runner::run_one;
use bags::metrics::{compute, MetricsSettings};
use bags::reader::{ReadRun, RunSeries};
use dds_common::*;

const SCENARIO: &str = "hybrid_rl_dr";
const EST_TOPIC: &str = "/estimated/joint_states";

fn root() -> PathBuf {
    tests::peer::workspace_root()
}

fn nodes(sc: &Scenario, kind: NodeKind) -> Vec<&NodeSpec> {
    sc.nodes.iter().filter(|n| n.kind == kind).collect()
}

/// The scenario's nodes hold the design `o`.
fn check_scenario_is_the_design(sc: &Scenario, o: &RlOptions) {
    let est = nodes(sc, NodeKind::Estimator);
    assert_eq!(est.len(), 1, "one estimator");
    let (es, ep): (EstimatorNodeSettings, EstimatorNodeParams) = typed(est[0]);
    let e = o.estimator.expect("rl-dr estimates the state");
    assert_eq!(es.estimate_topic, EST_TOPIC);
    assert_eq!(
        (ep.position_gain, ep.position_to_velocity_gain, ep.velocity_gain, ep.delay_s, ep.substeps, ep.u_max),
        (e.position_gain, e.position_to_velocity_gain, e.velocity_gain, e.delay_s, e.substeps, o.u_max),
        "estimator gains"
    );
    let rl: BTreeMap<String, (ControllerNodeSettings, RlNodeParams)> =
        nodes(sc, NodeKind::Rl).into_iter().map(|n| (n.name.clone(), typed(n))).collect();
    let policy_of = |mode: &str| {
        let (s, p) = rl.values().find(|(_, p)| p.mode == mode).unwrap_or_else(|| panic!("no {mode} executor"));
        assert_eq!(s.state_topic, EST_TOPIC, "the {mode} executor acts on the estimate");
        PathBuf::from(&p.policy)
    };
    assert_eq!(policy_of("swingup"), o.swingup_policy);
    assert_eq!(policy_of("stabilize"), o.balance_policy);
    let hyb = nodes(sc, NodeKind::Hybrid);
    let (ss, hp): (SwitcherNodeSettings, HybridNodeParams) = typed(hyb[0]);
    assert_eq!(ss.state_topic, EST_TOPIC);
    assert_eq!(ss.u_max, o.u_max);
    assert_eq!((hp.lqr_q, hp.lqr_r, hp.enter_level), (o.lqr_q, o.lqr_r, o.enter_level), "switch set");
    assert_eq!(ep.params, hp.params, "one model in the estimator and the switcher");
}

#[test]
fn shipped_rl_dr_scenario_equals_the_in_process_design() {
    require_netns();
    let file = root().join("acrobot_bringup/scenarios").join(format!("{SCENARIO}.toml"));
    let sc = Scenario::load(&file).expect("the shipped scenario parses");
    let o = RlOptions::domain_randomized();
    check_scenario_is_the_design(&sc, &o);
    assert!(sc.nodes.iter().any(|n| n.kind == NodeKind::Recorder), "the scenario is recorded");
    let design = Design::default_for(ControllerKind::RlDr).expect("the rl-dr design");
    let Design::Rl(d) = &design else { panic!("rl-dr is an RL design") };
    assert!((d.policies.period() - sc.period).abs() < 1e-12, "the scenario runs at the policies' period");
    let study = acrobot_study::scenario::Scenario { duration: sc.duration, ..Default::default() };
    let reference = run_one(&design, &study, &State::zeros(), 0, 0).expect("in-process run");
    assert!(reference.metrics.success, "in process: {:?}", reference.metrics.verdict);

    let dir = scratch("dds_rl_dr_shipped");
    let (status, report, log) = run_shipped(&dir, 88, SCENARIO, sc.duration, Duration::from_secs(120));
    assert!(status.success(), "acrobot run {SCENARIO} failed: {log}\n{report}");
    let run_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let dds = load_run(&run_dir.join("simulator_run.json"));
    let traj = &reference.traj;
    assert_eq!(dds.t.len(), traj.t.len(), "same number of samples");
    let dx = max_state_diff(&dds.x, &traj.x);
    assert!(dx <= 1e-9, "{SCENARIO} over DDS vs in process: max state difference {dx:e}");
    let du = dds.u.iter().zip(&traj.u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(du <= 1e-9, "max torque difference {du:e}");

    // Every decision, and the switch events as the study's metrics see them.
    let bag = RunSeries::read(&run_dir.join(SCENARIO)).expect("the recorded bag");
    let k_of = |t: f64| (t / sc.period).round() as usize;
    let modes: BTreeMap<usize, String> = bag.hybrid.iter().map(|h| (k_of(h.t), h.mode.clone())).collect();
    for (k, c) in traj.controls.iter().enumerate() {
        assert_eq!(modes.get(&k).map(String::as_str), Some(c.mode.as_str()), "mode at step {k}");
    }
    let bag_modes: Vec<(f64, acrobot_sim::Mode)> = traj
        .t
        .iter()
        .enumerate()
        .take(traj.controls.len())
        .map(|(k, t)| (*t, acrobot_sim::Mode::parse(&modes[&k]).expect("a mode name")))
        .collect();
    let events = acrobot_study::metrics::RunRecord { modes: bag_modes, ..Default::default() }.events();
    assert_eq!(events, reference.metrics.events, "switch events");
    assert!(!events.is_empty(), "the hybrid switched to the balancer");

    // The one success definition on the recording.
    let m = compute(&bag, &MetricsSettings::default()).expect("bag metrics");
    assert!(m.success, "recorded: {:?}", m.failure);
    // The bag's times are the stamps (integer nanoseconds), the in-process ones k·h.
    let near = |a: Option<f64>, b: Option<f64>| matches!((a, b), (Some(a), Some(b)) if (a - b).abs() < 1e-9);
    assert!(near(m.time_to_reach_s, reference.metrics.verdict.reached_s), "first reach {m:?}");
    assert!(near(m.stayed_from_s, reference.metrics.verdict.stayed_from_s), "stayed from {m:?}");
    let est = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "estimator").expect("estimator");
    assert_eq!(est["summary"]["stats"]["answered"].as_u64(), Some(traj.x.len() as u64), "{est}");
    eprintln!(
        "shipped {SCENARIO}: {} steps, max |dx| = {dx:e}, events {:?}, reached {:?}, wall {} s",
        traj.u.len(),
        events,
        m.time_to_reach_s,
        report["wall_s"]
    );
}
