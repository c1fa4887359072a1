//! The RL policy executor node over DDS (issue 8; run inside `scripts/netns-run`).
//!
//! * `lockstep_rl_hybrid_over_dds_equals_in_process`: simulator + two RL
//!   executors (`acrobot node rl`, swing-up and balance policies) + the hybrid
//!   switcher node, in lockstep, as separate processes — every state equals the
//!   in-process RL hybrid (`acrobot_rl::hybrid_rl::RlPolicies::hybrid` on
//!   `simulate_sampled`, same policies, plant, period and c_in) to 1e-9, the
//!   torques too (so the switcher picked the same policy at every step), and the
//!   in-process run switched at least once.
//! * `broken_policies_fail_at_start`: a missing directory, truncated weights,
//!   an unknown activation, a wrong observation size, and a node period that
//!   disagrees with the sidecar each make `acrobot node rl` exit non-zero at
//!   start with a message naming the problem (no panic, no DDS traffic needed).
//! * `shipped_hybrid_rl_scenario_over_dds_equals_in_process`: the shipped
//!   `hybrid_rl.toml` as it is (recorder included) equals the in-process RL hybrid
//!   built from its own parameters.
//! * `standalone_executor_over_dds_equals_in_process`: the balancing policy alone.
//! * `executor_default_topics`: `/rl/<policy>/effort|status` when no topic is given,
//!   and the launcher's recorder topic list agrees.
//! * `launcher_reports_a_broken_policy`: the same failure inside `acrobot run`
//!   fails the run, and the launcher's report names the node and the cause.

mod dds_common;

use bags::reader::ReadRun;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use acrobot_rl::hybrid_rl::{RlHybridSettings, RlPolicies};
use acrobot_sim::{simulate_sampled, SampledOptions, State};
use dds_common::*;

/// The shipped course policies (issue 8): swing-up and balance, course plant, one period.
/// The explicit-level test starts from a perturbed hanging-down state with a generous c_in,
/// so the switcher enters `stabilize` as soon as the swing-up reaches the course region
/// (and may leave it again): both directions of the same `Switcher`, whatever the shipped
/// scenario's c_in does.
const SWINGUP: &str = "policies/swingup_course";
const BALANCE: &str = "policies/balance";
const X0: [f64; 4] = [0.03, -0.02, 0.01, 0.0];
const ENTER_LEVEL: f64 = 1.0e4;
const DURATION: f64 = 12.0;

fn root() -> PathBuf {
    tests::peer::workspace_root()
}

fn toml_list(x: &[f64]) -> String {
    format!("[{}]", x.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(", "))
}

/// The plant parameters as `key = value` lines (f64 Debug formatting round-trips exactly).
fn params_toml(params: &acrobot_sim::AcrobotParams) -> String {
    match serde_json::to_value(params).expect("params as JSON") {
        serde_json::Value::Object(m) => {
            m.iter().map(|(k, v)| format!("{k} = {:?}\n", v.as_f64().expect("numeric parameter"))).collect()
        }
        other => panic!("params serialize as {other}"),
    }
}

#[test]
fn lockstep_rl_hybrid_over_dds_equals_in_process() {
    require_netns();
    let (sw, ba) = (root().join(SWINGUP), root().join(BALANCE));
    let pols = RlPolicies::load(&sw, &ba).expect("the shipped policies load and fit together");
    let params = pols.params();
    let period = pols.period();
    let params_toml = params_toml(&params);
    let sc = format!(
        r#"
name = "lockstep_rl_hybrid_test"
duration = {DURATION:?}
period = {period:?}
timing = "lockstep"
[[nodes]]
name = "rl_swingup"
kind = "rl"
[nodes.params]
policy = "{sw}"
mode = "swingup"
effort_topic = "/rl/swingup/effort"
status_topic = "/rl/swingup/status"
[[nodes]]
name = "rl_balance"
kind = "rl"
[nodes.params]
policy = "{ba}"
mode = "stabilize"
effort_topic = "/rl/balance/effort"
status_topic = "/rl/balance/status"
[[nodes]]
name = "hybrid_switcher"
kind = "hybrid"
[nodes.params]
candidates = ["rl_swingup", "rl_balance"]
candidate_status_topics = ["/rl/swingup/status", "/rl/balance/status"]
lqr_q = [10.0, 10.0, 1.0, 1.0]
lqr_r = 1.0
enter_level = {ENTER_LEVEL:?}
u_max = 5.0
[nodes.params.params]
{params_toml}
[[nodes]]
name = "simulator"
kind = "simulator"
[nodes.params]
x0 = {x0}
u_max = 5.0
[nodes.params.params]
{params_toml}
"#,
        sw = sw.display(),
        ba = ba.display(),
        x0 = toml_list(&X0),
    );
    let dir = scratch("dds_rl_lockstep");
    let (status, report, log) = run_scenario(&dir, 41, &sc, Duration::from_secs(60));
    assert!(status.success(), "acrobot run failed ({status}):\n{log}\n{report}");
    assert_eq!(report["ok"], true, "{report}");
    let run_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let dds = load_run(&run_dir.join("simulator_run.json"));

    // In process: the RL hybrid as acrobot_rl builds it.
    let settings = RlHybridSettings { enter_level: ENTER_LEVEL, u_max: 5.0, duration: DURATION, ..Default::default() };
    let mut hybrid = pols.hybrid(&settings).expect("RL hybrid");
    let plant = pols.plant(settings.substeps).expect("plant");
    let reference =
        simulate_sampled(&plant, &mut hybrid, &State::from(X0), &SampledOptions::new(period, DURATION).with_u_max(5.0))
            .expect("in-process run");

    assert_eq!(dds.t.len(), reference.t.len(), "same number of samples");
    for (k, (a, b)) in dds.t.iter().zip(&reference.t).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "t_{k}");
    }
    let dx = max_state_diff(&dds.x, &reference.x);
    assert!(dx <= 1e-9, "max state difference DDS vs in-process RL hybrid = {dx:e}");
    let du = dds.u.iter().zip(&reference.u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(du <= 1e-9, "max torque difference = {du:e}");
    // The run exercised both policies through the switcher.
    let events = hybrid.events();
    assert!(!events.is_empty(), "the in-process hybrid never switched: the test would not exercise the switcher");
    let modes: Vec<&str> = reference.controls.iter().map(|c| c.mode.as_str()).collect();
    assert!(modes.contains(&"stabilize"), "balance policy never applied");
    assert!(dds.u.iter().any(|u| u.abs() > 0.1), "torques all ~0?");
    let node = |n: &str| {
        report["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["name"] == n)
            .unwrap_or_else(|| panic!("node {n} in {report}"))
            .clone()
    };
    let swn = node("hybrid_switcher");
    assert_eq!(swn["summary"]["stats"]["fallbacks"], 0, "{swn}");
    // One decision per published state (the final state is published and answered too).
    assert_eq!(swn["summary"]["stats"]["decisions"].as_u64(), Some(reference.x.len() as u64), "{swn}");
    for n in ["rl_swingup", "rl_balance"] {
        let e = node(n);
        assert_eq!(e["ok"], true, "{e}");
        assert_eq!(
            e["summary"]["stats"]["answered"].as_u64(),
            Some(reference.x.len() as u64),
            "{n} answered every state once: {e}"
        );
        assert_eq!(e["summary"]["stats"]["invalid_states"], 0, "{e}");
    }
    eprintln!(
        "lockstep RL hybrid: max |dx| = {dx:e}, max |du| = {du:e}, {} switch event(s), wall {} s",
        events.len(),
        report["wall_s"]
    );
}

/// A copy of a shipped policy directory in `dir/name`, with `edit` applied to its sidecar JSON.
fn policy_copy(dir: &Path, name: &str, edit: impl Fn(&mut serde_json::Value)) -> PathBuf {
    let src = root().join(BALANCE);
    let dst = dir.join(name);
    std::fs::create_dir_all(&dst).unwrap();
    std::fs::copy(src.join("policy.safetensors"), dst.join("policy.safetensors")).unwrap();
    let mut side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src.join("policy.json")).unwrap()).unwrap();
    edit(&mut side);
    std::fs::write(dst.join("policy.json"), serde_json::to_string_pretty(&side).unwrap()).unwrap();
    dst
}

/// Broken variants of a shipped policy: (label, policy path, node period, expected message part).
fn broken_policies(dir: &Path) -> Vec<(&'static str, PathBuf, f64, &'static str)> {
    let good_period = RlPolicies::load(&root().join(SWINGUP), &root().join(BALANCE)).unwrap().period();
    let truncated = policy_copy(dir, "truncated", |_| {});
    let w = std::fs::read(truncated.join("policy.safetensors")).unwrap();
    std::fs::write(truncated.join("policy.safetensors"), &w[..w.len() / 2]).unwrap();
    vec![
        ("missing", dir.join("no_such_policy"), good_period, "cannot read sidecar"),
        ("truncated", truncated, good_period, "corrupt safetensors"),
        (
            "activation",
            policy_copy(dir, "relu", |s| s["activation"] = "relu".into()),
            good_period,
            "unknown activation",
        ),
        ("obs_size", policy_copy(dir, "obs5", |s| s["obs_dim"] = 5.into()), good_period, "observation size 5"),
        ("period", root().join(BALANCE), good_period / 4.0, "control period"),
    ]
}

#[test]
fn broken_policies_fail_at_start() {
    require_netns();
    let dir = scratch("dds_rl_broken");
    for (label, policy, period, expect) in broken_policies(&dir) {
        let out = Command::new(acrobot_exe())
            .env("ROS_DOMAIN_ID", "42")
            .args(["--json", "node", "rl", "--name", "rl_bad", "--set"])
            .arg(format!("policy=\"{}\"", policy.display()))
            .arg("--set")
            .arg(format!("period={period:?}"))
            .arg("--set")
            .arg("idle_exit=2.0")
            .output()
            .expect("start acrobot node rl");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{label}: a broken policy must fail the node at start; stderr:\n{err}");
        assert_eq!(
            out.status.code(),
            Some(1),
            "{label}: exit status {} (a panic or signal is not a clear error): {err}",
            out.status
        );
        assert!(!err.contains("panicked"), "{label}: panicked: {err}");
        assert!(err.contains(expect), "{label}: the error should say `{expect}`:\n{err}");
        assert!(!err.contains("controller `"), "{label}: the node started its DDS loop before failing:\n{err}");
        eprintln!("{label}: {}", err.lines().last().unwrap_or(""));
    }
}

#[test]
fn launcher_reports_a_broken_policy() {
    require_netns();
    let dir = scratch("dds_rl_launch_broken");
    let (_, relu, period, _) = broken_policies(&dir).into_iter().find(|b| b.0 == "activation").unwrap();
    let sc = format!(
        r#"
name = "rl_broken_test"
duration = 1.0
period = {period:?}
timing = "lockstep"
[[nodes]]
name = "rl_bad"
kind = "rl"
[nodes.params]
policy = "{}"
effort_topic = "/acrobot/effort"
status_topic = "/acrobot/status"
[[nodes]]
name = "simulator"
kind = "simulator"
[nodes.params]
discovery_timeout = 3.0
"#,
        relu.display()
    );
    let (status, report, log) = run_scenario(&dir, 43, &sc, Duration::from_secs(60));
    assert!(!status.success(), "the run must fail:\n{log}\n{report}");
    assert_eq!(report["ok"], false, "{report}");
    let bad = report["nodes"]
        .as_array()
        .expect("nodes")
        .iter()
        .find(|n| n["name"] == "rl_bad")
        .expect("rl_bad in the report")
        .clone();
    assert_eq!(bad["ok"], false, "{bad}");
    assert_eq!(bad["exit_code"], 1, "{bad}");
    let problem = bad["problem"].as_str().unwrap_or("");
    assert!(problem.contains("unknown activation"), "the launcher's report names the cause: {bad}");
    let node_log = std::fs::read_to_string(bad["log"].as_str().unwrap()).unwrap_or_default();
    assert!(node_log.contains("unknown activation") && !node_log.contains("panicked"), "node log: {node_log}");
}

/// The shipped scenario `acrobot_bringup/scenarios/hybrid_rl.toml` as it is (recorder
/// included, run from the workspace root like `acrobot run hybrid_rl`): its plant agrees
/// with the policies', and its lockstep run equals the in-process RL hybrid built from the
/// scenario's own parameters (policies, c_in, LQR shape, x0, period, duration) to 1e-9.
#[test]
fn shipped_hybrid_rl_scenario_over_dds_equals_in_process() {
    use acrobot_ros::launch::Scenario;
    require_netns();
    let file = root().join("acrobot_bringup/scenarios/hybrid_rl.toml");
    let sc = Scenario::load(&file).expect("shipped scenario parses");
    let node = |kind: &str, mode: Option<&str>| {
        sc.nodes
            .iter()
            .find(|n| {
                n.kind.as_str() == kind && mode.is_none_or(|m| n.params.get("mode").and_then(|v| v.as_str()) == Some(m))
            })
            .unwrap_or_else(|| panic!("hybrid_rl.toml has no {kind} node {mode:?}"))
    };
    let f = |n: &acrobot_ros::launch::NodeSpec, k: &str, default: f64| {
        n.params.get(k).map(|v| v.as_float().or(v.as_integer().map(|i| i as f64)).expect("number")).unwrap_or(default)
    };
    let list = |n: &acrobot_ros::launch::NodeSpec, k: &str, default: [f64; 4]| -> [f64; 4] {
        match n.params.get(k).and_then(|v| v.as_array()) {
            Some(a) => {
                let v: Vec<f64> =
                    a.iter().map(|x| x.as_float().or(x.as_integer().map(|i| i as f64)).expect("number")).collect();
                [v[0], v[1], v[2], v[3]]
            }
            None => default,
        }
    };
    let (swn, ban, hyb, sim) =
        (node("rl", Some("swingup")), node("rl", Some("stabilize")), node("hybrid", None), node("simulator", None));
    assert!(sc.nodes.iter().any(|n| n.kind == acrobot_ros::nodes::NodeKind::Recorder), "the scenario is recorded");
    let policy = |n: &acrobot_ros::launch::NodeSpec| root().join(n.params["policy"].as_str().expect("policy path"));
    let pols = RlPolicies::load(&policy(swn), &policy(ban)).expect("the scenario's policies load and fit together");
    assert!(
        (pols.period() - sc.period).abs() < 1e-12,
        "scenario period {} vs the policies' {}",
        sc.period,
        pols.period()
    );
    // The hybrid node's and the simulator's plant (course defaults unless given) must be the policies'.
    for n in [hyb, sim] {
        let p: acrobot_sim::AcrobotParams = match n.params.get("params") {
            Some(v) => v.clone().try_into().expect("params table"),
            None => Default::default(),
        };
        assert_eq!(p, pols.params(), "node {} plant differs from the policies' plant", n.name);
    }
    assert!(sim.params.get("integrator").is_none(), "the comparison assumes the simulator's default RK4 (10 substeps)");
    let level = f(hyb, "enter_level", 0.0);
    assert!(level > 0.0, "hybrid_rl.toml should state c_in (enter_level > 0; 0 would estimate it from the LQR's basin, not the policy's)");
    let q = list(hyb, "lqr_q", [10.0, 10.0, 1.0, 1.0]);
    let u_max = f(hyb, "u_max", 5.0);
    assert_eq!(f(sim, "u_max", 5.0), u_max, "simulator and switcher clamp alike");
    let x0 = list(sim, "x0", [0.0; 4]);

    let dir = scratch("dds_rl_shipped");
    let out = Command::new(acrobot_exe())
        .current_dir(root())
        .env("ROS_DOMAIN_ID", "44")
        .arg("--json")
        .arg("--out")
        .arg(dir.join("runs"))
        .arg("run")
        .arg(&file)
        .output()
        .expect("start acrobot run");
    let log = String::from_utf8_lossy(&out.stderr);
    let report: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap_or("null")).unwrap_or_default();
    assert!(out.status.success(), "acrobot run hybrid_rl failed ({}):\n{log}\n{report}", out.status);
    let run_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let dds = load_run(&run_dir.join("simulator_run.json"));

    let settings = RlHybridSettings {
        lqr_q: q,
        lqr_r: f(hyb, "lqr_r", 1.0),
        enter_level: level,
        u_max,
        duration: sc.duration,
        ..Default::default()
    };
    let mut hybrid = pols.hybrid(&settings).expect("RL hybrid");
    let plant = pols.plant(settings.substeps).expect("plant");
    let reference = simulate_sampled(
        &plant,
        &mut hybrid,
        &State::from(x0),
        &SampledOptions::new(sc.period, sc.duration).with_u_max(u_max),
    )
    .expect("in-process run");
    let dx = max_state_diff(&dds.x, &reference.x);
    assert!(dx <= 1e-9, "shipped hybrid_rl over DDS vs in process: max state difference {dx:e}");
    let du = dds.u.iter().zip(&reference.u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(du <= 1e-9, "max torque difference = {du:e}");
    let rec =
        report["nodes"].as_array().unwrap().iter().find(|n| n["kind"] == "recorder").expect("recorder in the report");
    assert_eq!(rec["ok"], true, "{rec}");
    // Every state recorded: the bag's distinct joint-state stamps (a lockstep simulator may
    // re-send a pending state while it waits, which the recorder counts twice).
    let recorded = rec["summary"]["report"]["bag"]["counts"]["/joint_states"].as_u64().unwrap_or(0);
    assert!(recorded >= reference.x.len() as u64, "every state recorded: {rec}");
    let bag = bags::reader::RunSeries::read(&run_dir.join("hybrid_rl")).expect("the recorded bag");
    assert_eq!(bag.t.len(), reference.x.len(), "distinct recorded states");
    eprintln!(
        "shipped hybrid_rl: {} steps, max |dx| = {dx:e}, {} switch event(s), final state {:?}, wall {} s",
        reference.u.len(),
        hybrid.events().len(),
        reference.x.last().unwrap().as_slice(),
        report["wall_s"]
    );
}

/// The executor stand-alone (no switcher): `acrobot node rl` with the balancing policy
/// publishing straight to `/acrobot/effort` + `/acrobot/status`, from a state near upright,
/// equals `simulate_sampled` with the same `PolicyController` to 1e-9.
#[test]
fn standalone_executor_over_dds_equals_in_process() {
    use acrobot_rl::PolicyController;
    require_netns();
    let ba = root().join(BALANCE);
    let mut ctl = PolicyController::load(&ba, acrobot_sim::Mode::Stabilize).expect("balance policy");
    let params = ctl.policy().task.acrobot.params;
    let period = ctl.policy().task.acrobot.dt;
    let x0 = [std::f64::consts::PI - 0.05, 0.05, 0.0, 0.0];
    let duration = 5.0;
    let params_toml = params_toml(&params);
    let sc = format!(
        r#"
name = "rl_standalone_test"
duration = {duration:?}
period = {period:?}
timing = "lockstep"
[[nodes]]
name = "rl_balance"
kind = "rl"
[nodes.params]
policy = "{}"
mode = "stabilize"
effort_topic = "/acrobot/effort"
status_topic = "/acrobot/status"
[[nodes]]
name = "simulator"
kind = "simulator"
[nodes.params]
x0 = {}
u_max = 5.0
[nodes.params.params]
{params_toml}
"#,
        ba.display(),
        toml_list(&x0)
    );
    let dir = scratch("dds_rl_standalone");
    let (status, report, log) = run_scenario(&dir, 45, &sc, Duration::from_secs(60));
    assert!(status.success(), "acrobot run failed ({status}):\n{log}\n{report}");
    let run_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    let dds = load_run(&run_dir.join("simulator_run.json"));
    let plant = acrobot_sim::Plant::new(params, acrobot_sim::Integrator::default()).unwrap();
    let reference =
        simulate_sampled(&plant, &mut ctl, &State::from(x0), &SampledOptions::new(period, duration).with_u_max(5.0))
            .unwrap();
    let dx = max_state_diff(&dds.x, &reference.x);
    assert!(dx <= 1e-9, "stand-alone executor over DDS vs in process: max state difference {dx:e}");
    assert!(dds.u.iter().any(|u| u.abs() > 0.05), "the policy did something");
    let ex = report["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "rl_balance").unwrap();
    assert_eq!(ex["summary"]["stats"]["answered"].as_u64(), Some(reference.x.len() as u64), "{ex}");
    eprintln!("stand-alone executor: max |dx| = {dx:e}, final {:?}", dds.x.last().unwrap());
}

/// Without topic parameters an executor publishes on `/rl/<policy>/effort|status`, and the
/// launcher lists the same topics for the recorder.
#[test]
fn executor_default_topics() {
    use acrobot_ros::launch::{graph_topics, Scenario};
    require_netns();
    let ba = root().join(BALANCE);
    let period = acrobot_rl::Policy::load(&ba).expect("policy").0.task.acrobot.dt;
    let dir = scratch("dds_rl_default_topics");
    let mut child = spawn_node(
        &dir,
        46,
        "rl",
        "rl_default",
        &[format!("policy=\"{}\"", ba.display()), format!("period={period:?}"), "idle_exit=1.0".into()],
    );
    let status = wait_child(&mut child, Duration::from_secs(30), "acrobot node rl (idle exit)");
    let log = read_log(&dir, "rl_default");
    assert!(status.success(), "{status}: {log}");
    assert!(log.contains("-> /rl/balance/effort, /rl/balance/status"), "default topics: {log}");
    let summary = read_json(&dir.join("rl_default.json"));
    assert_eq!(summary["kind"], "rl", "{summary}");

    let file = dir.join("sc.toml");
    std::fs::write(&file, format!("name = \"t\"\nduration = 1.0\n[[nodes]]\nname = \"rl_default\"\nkind = \"rl\"\n[nodes.params]\npolicy = \"{}\"\n[[nodes]]\nname = \"simulator\"\nkind = \"simulator\"\n", ba.display())).unwrap();
    let topics: Vec<String> = graph_topics(&Scenario::load(&file).unwrap()).into_iter().map(|t| t.name).collect();
    assert!(
        topics.contains(&"/rl/balance/effort".to_string()) && topics.contains(&"/rl/balance/status".to_string()),
        "{topics:?}"
    );
}
