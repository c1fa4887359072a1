//! Real-time runs over DDS on one host (inside `scripts/netns-run`), every node at SCHED_FIFO
//! priority ([`RT_PRIORITY`]).
//!
//! * `mpc_hybrid_succeeds_in_real_time_and_the_timing_is_in_the_metrics`: `acrobot run
//!   hybrid_mpc_lqr --realtime --json` (20 s) succeeds by the one success definition, and the
//!   latency / missed deadlines / stale periods the metrics read from the bag's
//!   `/simulator/status` equal what the simulator itself counted (`simulator_run.json`).
//! * `robust_hybrid_in_real_time_with_the_hop_trace`: `acrobot run hybrid_tvlqr_lqr --realtime
//!   --hop-trace` (estimator → TVLQR / LQR → switcher, the estimator skipping to the newest state)
//!   succeeds; the per-hop breakdown has every segment of the chain for nearly every state, and its
//!   end-to-end segment (the simulator's `due` → `cmd`, on CLOCK_MONOTONIC) agrees with the latency
//!   the bag holds (the simulator's own clock): the trace is aligned with what the metrics measure.
//! * `lost_brain_zero_torque_then_recovery`: the MPC → LQR hybrid in real time; mid-balance every brain
//!   process (controllers, switcher) is SIGKILLed through `acrobot_ros::launch::RunningScenario`;
//!   from the bag: the simulator kept publishing every state, applied zero torque within the
//!   staleness limit of the last answered state and said so (`stale`); the brain is restarted with
//!   no other step and the run ends in success (the study's definition). The acrobot is started near
//!   upright and the outage is short, so it does not fall. The bag is read by the independent
//!   readers (Python `mcap` + `mcap_ros2`, `rosbags`): same counts on every topic as ours, the stale
//!   flags and applied torques they decode agree with the bag-side analysis.
//! * `lost_brain_with_a_fall_then_brake_retime_and_swing_up_again`: the same checks on the robust
//!   hybrid `hybrid_tvlqr_lqr` from hanging down, its brain (estimator, TVLQR, LQR, switcher) killed
//!   1 s into the balance and restarted 3 s later: it falls (leaves the capture region), the new
//!   `tvlqr` node brakes it to rest, re-times its reference and swings up again (the phases of its
//!   `/tvlqr/status` in the bag), and the run ends in success with the final hold after the restart.

mod dds_common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use acrobot_ros::launch::{Group, LaunchOptions, RunningScenario, Scenario, Stop};
use acrobot_ros::settings::Timing;
use bags::reader::ReadRun;
use dds_common::*;

fn root() -> PathBuf {
    tests::peer::workspace_root()
}

/// The two tests run one after the other: two real-time graphs of 5 processes each on 2 cores starve
/// each other (measured in the full suite: a spurious mode switch, a switcher that took > 20 s to start).
static ONE_GRAPH_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The graphs run with SCHED_FIFO (`acrobot run --rt-priority`): on a loaded 2-core machine a
/// real-time graph at normal priority is starved (measured at load 18–22: 1 of 5 `hybrid_mpc_lqr`
/// runs succeeded, latency p99 228 ms; BENCHMARKS.md). Where the priority is not permitted the
/// nodes say so in their logs and run at normal priority.
const RT_PRIORITY: &str = "50";

/// `acrobot --json --out DIR/runs ARGS` on domain `domain` from the repo root (bounded by `timeout`),
/// asserting success (its log on failure); its JSON.
fn run_to_json(dir: &Path, args: &[&str], domain: &str, timeout: Duration) -> serde_json::Value {
    let mut child = std::process::Command::new(acrobot_exe())
        .args(["--json", "--out"])
        .arg(dir.join("runs"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain)
        .current_dir(root())
        .stdin(std::process::Stdio::null())
        .stdout(std::fs::File::create(dir.join("run.json")).unwrap())
        .stderr(std::fs::File::create(dir.join("run.log")).unwrap())
        .spawn()
        .unwrap();
    let status = wait_child(&mut child, timeout, &format!("acrobot {}", args.join(" ")));
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap_or_default();
    assert!(status.success(), "{log}");
    read_json(&dir.join("run.json"))
}

#[test]
fn mpc_hybrid_succeeds_in_real_time_and_the_timing_is_in_the_metrics() {
    require_netns();
    let _one = ONE_GRAPH_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("dds_realtime_mpc");
    let args = ["run", "hybrid_mpc_lqr", "--realtime", "--duration", "20", "--rt-priority", RT_PRIORITY];
    let out = run_to_json(&dir, &args, "41", Duration::from_secs(120));
    let m = &out["metrics"];
    assert_eq!(m["success"], true, "{m}");
    let timing = &m["timing"];
    let sim = read_json(&Path::new(out["run_dir"].as_str().unwrap()).join("simulator_run.json"));
    assert_eq!(sim["timing"], "realtime");
    let lat = &sim["latency_us"];
    assert_eq!(timing["answered"], lat["n"], "{timing} vs {lat}");
    assert!(lat["n"].as_u64().unwrap() >= 900, "most of the 1000 states answered: {lat}");
    for (bag_key, sim_key) in [("latency_median_s", "median"), ("latency_p99_s", "p99"), ("latency_max_s", "max")] {
        let (b, s) = (timing[bag_key].as_f64().unwrap(), lat[sim_key].as_f64().unwrap() * 1e-6);
        assert!((b - s).abs() <= 1e-9 * s.max(1e-3), "{bag_key}: bag {b} vs simulator {s}");
        // No bound on the value: timing goals live in BENCHMARKS.md, not in tests.
        assert!(b > 0.0 && b.is_finite(), "{bag_key} = {b} s");
    }
    assert_eq!(timing["missed_deadlines"], sim["stats"]["missed_deadlines"]);
    assert_eq!(timing["stale_periods"], sim["stats"]["stale_periods"]);
    eprintln!("real-time hybrid_mpc_lqr (20 s): {timing}");
}

#[test]
fn robust_hybrid_in_real_time_with_the_hop_trace() {
    require_netns();
    let _one = ONE_GRAPH_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("dds_realtime_robust");
    let args =
        ["run", "hybrid_tvlqr_lqr", "--realtime", "--duration", "20", "--hop-trace", "--rt-priority", RT_PRIORITY];
    let out = run_to_json(&dir, &args, "43", Duration::from_secs(150));
    let m = &out["metrics"];
    assert_eq!(m["success"], true, "{m}");
    let hops = out["hops_us"].as_array().expect("hops_us");
    let seg = |a: &str, b: &str| {
        hops.iter().find(|h| h["from"] == a && h["to"] == b).unwrap_or_else(|| panic!("no segment {a} → {b}: {hops:?}"))
    };
    for (a, b) in [
        ("simulator.pub", "estimator.recv"),
        ("estimator.recv", "estimator.sent"),
        ("estimator.sent", "tvlqr.recv"),
        ("estimator.sent", "lqr.recv"),
        ("estimator.sent", "hybrid_switcher.recv"),
        ("hybrid_switcher.recv", "hybrid_switcher.decided"),
        ("hybrid_switcher.sent", "simulator.cmd"),
    ] {
        let n = seg(a, b)["us"]["n"].as_u64().unwrap();
        assert!(n >= 900, "{a} → {b}: {n} of 1000 states");
    }
    let total = &seg("simulator.due", "simulator.cmd")["us"];
    let timing = &m["timing"];
    let (trace_ms, bag_ms) =
        (total["median"].as_f64().unwrap() * 1e-3, timing["latency_median_s"].as_f64().unwrap() * 1e3);
    assert!((trace_ms - bag_ms).abs() < 0.1, "trace due → cmd median {trace_ms} ms vs the bag's {bag_ms} ms");
    assert_eq!(total["n"], timing["answered"], "{total} vs {timing}");
    eprintln!("real-time hybrid_tvlqr_lqr (20 s): {timing}; hops {}", serde_json::to_string(hops).unwrap());
}

/// Poll `file` until it contains `needle` (bounded).
fn wait_for_text(file: &Path, needle: &str, timeout: Duration) {
    let start = Instant::now();
    while !std::fs::read_to_string(file).unwrap_or_default().contains(needle) {
        assert!(start.elapsed() < timeout, "{} never said `{needle}`", file.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// One lost-brain run: the shipped `scenario` in real time (from `x0`, or the scenario's start),
/// every brain process SIGKILLed `kill_at` s after the simulator runs and restarted `outage` s later.
struct LostBrain {
    scenario: &'static str,
    domain: &'static str,
    x0: Option<[f64; 4]>,
    kill_at: f64,
    outage: f64,
    duration: f64,
    /// Brain processes (controllers, estimator, switcher).
    brain: usize,
}

/// What a lost-brain run left: the bag's series and metrics, and the outage as the bag shows it.
struct LostBrainRun {
    series: bags::reader::RunSeries,
    metrics: bags::metrics::RunMetrics,
    stale_from: f64,
    fresh_again: f64,
    /// Outside the capture region at some state between `stale_from` and the end of the run.
    fell: bool,
}

/// Run `case` and check what every lost-brain run must show: every state published, zero torque within
/// the staleness limit until the new brain answers, success by the study's definition (from the bag),
/// and the bag read alike by the independent readers.
fn lost_brain(dir: &Path, case: &LostBrain) -> LostBrainRun {
    let mut sc = Scenario::load(&root().join(format!("acrobot_bringup/scenarios/{}.toml", case.scenario))).unwrap();
    sc.timing = Timing::Realtime;
    sc.duration = case.duration;
    sc.out = dir.join("runs").display().to_string();
    for n in sc.nodes.iter_mut() {
        // Node processes run in this test's working directory: shipped files by absolute path.
        if let Some(toml::Value::String(t)) = n.params.get("trajectory").cloned() {
            n.params.insert("trajectory".into(), toml::Value::String(root().join(t).display().to_string()));
        }
        if let (Some(x0), acrobot_ros::nodes::NodeKind::Simulator) = (case.x0, n.kind) {
            // Every other setting at the scenario's / the default (stale_periods = 3).
            n.params.insert("x0".into(), toml::Value::Array(x0.map(toml::Value::Float).to_vec()));
        }
    }
    // One DDS domain for this test's children (the other tests pass their own to their child).
    std::env::set_var("ROS_DOMAIN_ID", case.domain);
    let env = vec![(acrobot_ros::node::RT_PRIORITY_ENV.to_string(), RT_PRIORITY.to_string())];
    let opts = LaunchOptions { exe: acrobot_exe(), env, ..Default::default() };
    let mut run = RunningScenario::start(&sc, None, &opts, None).unwrap();
    let sim_log = run.run_dir().join("logs/simulator.log");
    wait_for_text(&sim_log, "running", Duration::from_secs(120));
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(case.kill_at));
    let brain = run.pids(Group::Brain);
    assert_eq!(brain.len(), case.brain, "{brain:?}");
    let killed = run.stop_group(Group::Brain, Stop::Kill);
    let killed_at = t0.elapsed().as_secs_f64();
    assert!(killed.iter().all(|o| o.signal == Some(9)), "{killed:?}");
    std::thread::sleep(Duration::from_secs_f64(case.outage));
    run.start_group(Group::Brain).unwrap();
    let restarted_at = t0.elapsed().as_secs_f64();
    assert!(!run.simulator_done(), "the simulator ran on without its brain");
    let report = run.finish();
    let names = |v: &[acrobot_ros::launch::NodeOutcome]| v.iter().map(|o| o.name.clone()).collect::<Vec<_>>();
    assert!(report.ok, "{:#?}", report.nodes);
    assert_eq!(report.stopped.len(), case.brain, "{:?}", names(&report.stopped));
    eprintln!(
        "{}: brain killed at ~{killed_at:.2} s, restarted at ~{restarted_at:.2} s (wall, from the simulator's start)",
        case.scenario
    );

    // The bag, by our reader and the study's metrics.
    let bag = Path::new(&report.run_dir).join(&sc.name);
    let series = bags::reader::RunSeries::read(&bag).unwrap();
    let metrics = bags::metrics::compute(&series, &Default::default()).unwrap();
    let h = sc.period;
    let steps = (case.duration / h).round() as usize;
    assert_eq!(series.t.len(), steps + 1, "a state for every period, none lost: {}", series.t.len());
    for (k, t) in series.t.iter().enumerate() {
        assert!((t - k as f64 * h).abs() < 1e-6, "state {k} at {t}: the simulator kept publishing");
    }
    // The last state answered before the outage, and the first fresh answer after it.
    let stale_from = series.sim_status.iter().find(|s| s.stale).map(|s| s.t).expect("the simulator said `stale`");
    let last_before: f64 = series
        .sim_status
        .iter()
        .filter(|s| s.t <= stale_from && !s.latency.is_empty())
        .map(|s| s.t)
        .fold(0.0, f64::max);
    // Statuses list answers of the interval that ended at t; the newest answered state is ≤ that t.
    let limit = 3.0 * h; // the default stale_periods
    assert!(
        stale_from - last_before <= limit + 2.0 * h + 1e-9,
        "stale at {stale_from} s, last answer in the interval ending {last_before} s (limit {limit} s)"
    );
    let fresh_again = series
        .sim_status
        .iter()
        .find(|s| s.t > stale_from && !s.stale && !s.latency.is_empty())
        .map(|s| s.t)
        .expect("fresh commands after the restart");
    // Zero torque (the mean over each period) from one period after `stale` until the restart.
    for (k, t) in series.t.iter().enumerate() {
        if *t > stale_from + h + 1e-9 && *t < fresh_again - 1e-9 {
            assert_eq!(series.u_applied[k], 0.0, "torque at t = {t} during the outage");
        }
    }
    let outage_s = fresh_again - stale_from;
    assert!(outage_s >= case.outage && outage_s < case.outage + 10.0, "stale for {outage_s} s");
    let region = acrobot_study::success::SuccessCriterion::default().region;
    let fell = series.t.iter().zip(&series.x).any(|(t, x)| *t > stale_from && !region.contains(x));
    assert!(metrics.success, "{metrics:#?}");
    let timing = metrics.timing.expect("timing in a real-time bag");
    assert!(timing.stale_periods >= 1 && timing.stale_time_s >= outage_s - 2.0 * h, "{timing:?}");
    eprintln!(
        "lost brain: stale from {stale_from:.2} s to {fresh_again:.2} s (left the region: {fell}), stayed from {:?}; \
         {timing:?}",
        metrics.stayed_from_s
    );

    // The independent readers: the same counts as ours on every topic, and the stale flags and
    // torques they decode.
    let mcap = bags::reader::resolve_mcap(&bag).unwrap();
    let py = tests::peer::run_peer("mcap_read.py", &[mcap.display().to_string(), bag.display().to_string()], None);
    for (topic, n) in &series.counts {
        for reader in ["mcap", "rosbags_mcap", "rosbags_dir"] {
            assert_eq!(py[reader]["counts"][topic].as_u64(), Some(*n), "{reader} {topic}");
        }
    }
    let statuses = py["mcap"]["messages"]["/simulator/status"].as_array().unwrap();
    assert_eq!(statuses.len(), series.sim_status.len());
    for (m, s) in statuses.iter().zip(&series.sim_status) {
        assert_eq!(m["stale"].as_bool(), Some(s.stale));
        assert_eq!(m["latency"].as_array().map(|a| a.len()), Some(s.latency.len()));
    }
    let js = py["mcap"]["messages"]["/joint_states"].as_array().unwrap();
    assert_eq!(js.len(), series.t.len());
    for (m, u) in js.iter().zip(&series.u_applied) {
        assert_eq!(m["effort"][1].as_f64(), Some(*u));
    }
    LostBrainRun { series, metrics, stale_from, fresh_again, fell }
}

#[test]
fn lost_brain_zero_torque_then_recovery() {
    require_netns();
    let _one = ONE_GRAPH_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("dds_realtime_brain");
    // Started near upright (the swing-up in real time is the other tests'), balanced by the LQR; the brain
    // is lost at 4 s and restarted at once: with the staleness limit (3 periods, 0.06 s) and the new
    // processes' start and discovery (~1 s here) the plant runs about 1 s at zero torque, drifting from
    // upright, and the new switcher hands it to the new LQR. (The MPC node tracks a time-indexed
    // reference with no recovery path; the fall is the next test's, on the robust hybrid.)
    let case = LostBrain {
        scenario: "hybrid_mpc_lqr",
        domain: "42",
        x0: Some([std::f64::consts::PI - 0.02, 0.02, 0.0, 0.0]),
        kill_at: 4.0,
        outage: 0.0,
        duration: 20.0,
        brain: 3,
    };
    lost_brain(&dir, &case);
}

/// The bag's `/tvlqr/status` phases (the candidate's `mode` field) from `t0` on, consecutive
/// repeats merged.
fn phases_from(series: &bags::reader::RunSeries, topic: &str, t0: f64) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for s in series.status.iter().filter(|s| s.topic == topic && s.t >= t0) {
        if v.last() != Some(&s.mode) {
            v.push(s.mode.clone());
        }
    }
    v
}

#[test]
fn lost_brain_with_a_fall_then_brake_retime_and_swing_up_again() {
    require_netns();
    let _one = ONE_GRAPH_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("dds_realtime_brain_fall");
    // The robust hybrid from hanging down: it is balancing from ~5.4 s; every brain process (estimator,
    // tvlqr, lqr, switcher) is killed 1 s into the balance and restarted 3 s later. At zero torque the
    // acrobot falls; the new `tvlqr` node is past its reference's end (T + grace = 9 s), so it brakes the
    // arm to rest hanging down, restarts the reference's clock there and swings up again; the new LQR
    // catches it and the run ends in success (10 s hold). Braking took 2–11 s from 12 starts ±1.5 in
    // process (BENCHMARKS.md), so 45 s leave the 10 s hold after the worst of them.
    let case = LostBrain {
        scenario: "hybrid_tvlqr_lqr",
        domain: "44",
        x0: None,
        kill_at: 6.5,
        outage: 3.0,
        duration: 45.0,
        brain: 4,
    };
    let r = lost_brain(&dir, &case);
    assert!(r.fell, "the acrobot did not leave the capture region: the test would not exercise a fall");
    let stayed = r.metrics.stayed_from_s.expect("success has a hold");
    assert!(stayed > r.fresh_again, "the final hold began at {stayed} s, after the restart at {} s", r.fresh_again);
    // The new candidate braked, re-timed its reference and tracked it (its status' phases, from the bag).
    let phases = phases_from(&r.series, "/tvlqr/status", r.fresh_again);
    let braking = phases.iter().position(|p| p == "braking").unwrap_or_else(|| panic!("no braking: {phases:?}"));
    assert!(phases[braking..].iter().any(|p| p == "retimed"), "no re-time after braking: {phases:?}");
    eprintln!("lost brain with a fall: stale from {:.2} s, phases after the restart {phases:?}", r.stale_from);
}
