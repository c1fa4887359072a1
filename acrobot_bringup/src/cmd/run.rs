//! `acrobot run SCENARIO [--duration S] [--out DIR] [--secure KEYSTORE]`: launch a scenario's nodes
//! as separate processes (`acrobot node <kind>`), run, stop them cleanly and
//! report every node's exit status (see `acrobot_ros::launch`). Exits non-zero
//! when any node failed. `--secure KEYSTORE` runs every node with DDS Security, node `n` with
//! enclave `/<n>` of the keystore (`acrobot keystore`), `ROS_SECURITY_STRATEGY=Enforce`.
//! `--foxglove [--foxglove-port P]` adds a node of kind `foxglove` (`acrobot_foxglove`): the run
//! served live to Foxglove on `ws://127.0.0.1:P` (default 8765). Not with `--secure`: the Foxglove
//! WebSocket protocol has no authentication, so it would hand the secured graph's data to any
//! local process.
//! `--two-hosts [--delay-ms D] [--jitter-pct J] [--loss-pct P] [--wire-seed S]` runs the nodes on
//! two hosts joined by an emulated wire (see [`crate::two_hosts`]); the JSON adds the recorded
//! run's success by the study's definition and the wire's statistics.
//!
//! Real time: `--realtime` runs the scenario in wall-clock time (the simulator's real-time mode:
//! fine internal step, zero-order hold, zero torque after `--stale-periods` periods without a
//! fresh command, states at `--rate`; lockstep stays the default and the exact mode). After each
//! run the bag is read back and measured by the study (`acrobot_study::recorded`): the JSON
//! (`--json`) and the text carry the run's success by the one definition and, in real time, the
//! latency state → effort (median, p99, max), missed deadlines and stale periods. `--runs N`
//! repeats the run N times and prints the success rate and the latency pooled over every run
//! (the real-time measurement of BENCHMARKS.md). Bad values (a rate of 0, a negative or
//! non-finite staleness) are refused before any process starts (exit 2, the field named).
//! `--hop-trace` (real time) has every node timestamp each state on CLOCK_MONOTONIC
//! (`acrobot_ros::trace`, files under `<out>/hop_trace_<scenario>_<ms>/run<i>/`) and adds the
//! latency per DDS hop and per node (`hops_us` in the JSON). `--rt-priority P` (real time) runs
//! every node with SCHED_FIFO priority P (`acrobot_ros::node::RT_PRIORITY_ENV`; a node that may not
//! says so in its log and runs at normal priority).

use std::path::PathBuf;

use acrobot_ros::launch::{launch_scenario, LaunchOptions, NodeSpec, RunReport, Scenario, SecureLaunch};
use acrobot_ros::nodes::NodeKind;
use acrobot_ros::settings::Timing;
use anyhow::Context;
use bags::reader::ReadRun;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario file, or a name from acrobot_bringup/scenarios/ (e.g. `lqr_balance`).
    pub scenario: String,
    /// Override the scenario's simulated duration [s].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Run secured (DDS Security) with the enclaves of this SROS2 keystore.
    #[arg(long, value_name = "KEYSTORE")]
    pub secure: Option<PathBuf>,
    /// Serve the run live to Foxglove (WebSocket server on 127.0.0.1).
    #[arg(long)]
    pub foxglove: bool,
    /// Port of the Foxglove server (on 127.0.0.1; 0 = any free port).
    #[arg(long, value_name = "P", default_value_t = acrobot_foxglove::DEFAULT_PORT, requires = "foxglove")]
    pub foxglove_port: u16,
    #[command(flatten)]
    pub wire: TwoHostArgs,
    #[command(flatten)]
    pub realtime: RealtimeArgs,
}

/// `--two-hosts` and the wire's impairments (`acrobot_wire`).
#[derive(clap::Args, Debug)]
pub struct TwoHostArgs {
    /// Run on two hosts ("plant": simulator, recorder; "brain": controllers, switcher; or the
    /// scenario's `[placement]`) in network namespaces joined by an emulated wire.
    #[arg(long)]
    pub two_hosts: bool,
    /// One-way delay of the wire [ms].
    #[arg(long, value_name = "D", default_value_t = 0.0, requires = "two_hosts", allow_hyphen_values = true)]
    pub delay_ms: f64,
    /// Jitter: uniform on D ± J, J = this percentage of D (FIFO kept, no reordering).
    #[arg(long, value_name = "J", default_value_t = 10.0, requires = "two_hosts", allow_hyphen_values = true)]
    pub jitter_pct: f64,
    /// Frame loss probability [%] (Bernoulli, each direction).
    #[arg(long, value_name = "P", default_value_t = 0.0, requires = "two_hosts", allow_hyphen_values = true)]
    pub loss_pct: f64,
    /// Seed of the wire's loss and jitter draws.
    #[arg(long, value_name = "S", default_value_t = 0, requires = "two_hosts")]
    pub wire_seed: u64,
}

/// Real-time options of `acrobot run` (grouped).
#[derive(clap::Args, Debug)]
pub struct RealtimeArgs {
    /// Run in wall-clock time (the simulator's real-time mode) instead of lockstep.
    #[arg(long)]
    pub realtime: bool,
    /// Real time: publish rate of /joint_states [Hz] (default 1/period).
    #[arg(long, value_name = "HZ", requires = "realtime")]
    pub rate: Option<f64>,
    /// Real time: zero torque after this many control periods without a fresh command (default 3).
    #[arg(long, value_name = "P", requires = "realtime", allow_negative_numbers = true)]
    pub stale_periods: Option<f64>,
    /// Run the scenario this many times and summarize (success rate, pooled latency).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub runs: usize,
    /// Real time: every node timestamps each state on CLOCK_MONOTONIC (`acrobot_ros::trace`); the
    /// output adds the latency broken down per DDS hop and per node, pooled over the runs.
    #[arg(long, requires = "realtime")]
    pub hop_trace: bool,
    /// Real time: run every node with SCHED_FIFO priority P (1–99; `acrobot_ros::node`), so the
    /// graph preempts the machine's other work. Default: normal scheduling.
    #[arg(long, value_name = "P", requires = "realtime", allow_negative_numbers = true)]
    pub rt_priority: Option<i64>,
}

/// The segments of the chain sim → (estimator →) candidates → switcher → sim, as pairs of trace
/// events `node.event` ([`acrobot_ros::trace`]).
fn hop_pairs(sc: &Scenario) -> Vec<(String, String)> {
    let sim = sc.nodes.iter().find(|n| n.kind == NodeKind::Simulator).map(|n| n.name.clone()).unwrap_or_default();
    let est = sc.nodes.iter().find(|n| n.kind == NodeKind::Estimator).map(|n| n.name.clone());
    let sw = sc.nodes.iter().find(|n| n.kind == NodeKind::Hybrid);
    let e = |n: &str, ev: &str| format!("{n}.{ev}");
    let mut v = vec![(e(&sim, "due"), e(&sim, "pub")), (e(&sim, "pub"), e(&sim, "pubbed"))];
    let upstream = match &est {
        Some(es) => {
            v.push((e(&sim, "pub"), e(es, "recv")));
            v.push((e(es, "recv"), e(es, "sent")));
            e(es, "sent")
        }
        None => e(&sim, "pub"),
    };
    let cands: Vec<String> = sw
        .and_then(|s| s.params.get("candidates"))
        .and_then(|c| c.as_array())
        .map(|a| a.iter().filter_map(|x| x.as_str().map(String::from)).collect())
        .unwrap_or_default();
    let brains = sc.nodes.iter().filter(|n| acrobot_ros::launch::group_of(n.kind) == acrobot_ros::launch::Group::Brain);
    for c in brains.filter(|n| !matches!(n.kind, NodeKind::Hybrid | NodeKind::Estimator)) {
        v.push((upstream.clone(), e(&c.name, "recv")));
        v.push((e(&c.name, "recv"), e(&c.name, "sent")));
        match (sw, cands.iter().position(|x| *x == c.name)) {
            (Some(s), Some(i)) => v.push((e(&c.name, "sent"), e(&s.name, &format!("cand{i}")))),
            _ => v.push((e(&c.name, "sent"), e(&sim, "cmd"))),
        }
    }
    if let Some(s) = sw {
        v.push((upstream.clone(), e(&s.name, "recv")));
        v.push((e(&s.name, "recv"), e(&s.name, "decided")));
        v.push((e(&s.name, "decided"), e(&s.name, "sent")));
        v.push((e(&s.name, "sent"), e(&sim, "cmd")));
    }
    v.push((e(&sim, "due"), e(&sim, "cmd")));
    v
}

/// The per-hop breakdown of the trace directories `dirs` (pooled).
fn hop_breakdown(sc: &Scenario, dirs: &[PathBuf]) -> anyhow::Result<Vec<acrobot_ros::trace::Segment>> {
    let mut pooled: acrobot_ros::trace::Events = Default::default();
    for (i, d) in dirs.iter().enumerate() {
        // Stamps repeat across runs: offset each run's stamps by i·10⁶ s.
        let off = i as i64 * 1_000_000_000_000_000;
        for (k, m) in acrobot_ros::trace::read_dir(d).with_context(|| format!("hop trace {}", d.display()))? {
            pooled.entry(k).or_default().extend(m.into_iter().map(|(s, t)| (s + off, t)));
        }
    }
    Ok(hop_pairs(sc).into_iter().flat_map(|(a, b)| acrobot_ros::trace::breakdown(&pooled, &[a, b])).collect())
}

fn describe_hops(segs: &[acrobot_ros::trace::Segment]) -> String {
    let mut s = String::from("  per hop (µs): median / p99 / max over n states\n");
    for g in segs {
        s.push_str(&format!(
            "    {:<28} → {:<28} {:>8.1} / {:>8.1} / {:>9.1}  n = {}\n",
            g.from, g.to, g.us.median, g.us.p99, g.us.max, g.us.n
        ));
    }
    s
}

/// The `foxglove` node of `acrobot run --foxglove`.
pub fn foxglove_node(port: u16) -> NodeSpec {
    NodeSpec::new("foxglove", NodeKind::Foxglove).set("port", i64::from(port))
}

/// Resolve a scenario name to a file.
pub fn scenario_path(s: &str) -> PathBuf {
    let p = PathBuf::from(s);
    if p.exists() {
        return p;
    }
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{s}.toml"));
    if here.exists() {
        return here;
    }
    PathBuf::from("acrobot_bringup/scenarios").join(format!("{s}.toml"))
}

/// The scenario as this command runs it (real-time options applied to it and its simulator).
fn scenario_for(file: &std::path::Path, rt: &RealtimeArgs) -> anyhow::Result<Scenario> {
    let mut sc = Scenario::load(file).with_context(|| format!("scenario {}", file.display()))?;
    if rt.runs == 0 {
        return Err(
            acrobot_study::StudyError::BadField { field: "--runs".into(), reason: "must be >= 1".into() }.into()
        );
    }
    if rt.realtime {
        sc.timing = Timing::Realtime;
        for n in sc.nodes.iter_mut() {
            n.params.remove("timing");
            if n.kind == NodeKind::Simulator {
                if let Some(r) = rt.rate {
                    n.params.insert("rate".into(), toml::Value::Float(r));
                }
                if let Some(p) = rt.stale_periods {
                    n.params.insert("stale_periods".into(), toml::Value::Float(p));
                }
            }
        }
    }
    sc.validate().with_context(|| format!("scenario {}", file.display()))?;
    Ok(sc)
}

/// One run: the launcher's report, and the study's metrics of its bag (when it has one).
#[derive(serde::Serialize)]
struct Measured {
    #[serde(flatten)]
    report: RunReport,
    metrics: Option<bags::metrics::RunMetrics>,
    /// Why there are no metrics.
    metrics_error: Option<String>,
    #[serde(skip)]
    latencies: Vec<f64>,
}

fn measure(report: RunReport) -> Measured {
    let bag = std::path::Path::new(&report.run_dir).join(&report.scenario);
    let read = bags::reader::RunSeries::read(&bag)
        .map_err(|e| e.to_string())
        .and_then(|r| bags::metrics::compute(&r, &Default::default()).map(|m| (r, m)).map_err(|e| e.to_string()));
    match read {
        Ok((run, m)) => {
            let latencies = run.sim_status.iter().flat_map(|s| s.latency.iter().copied()).collect();
            Measured { report, metrics: Some(m), metrics_error: None, latencies }
        }
        Err(e) => Measured { report, metrics: None, metrics_error: Some(e), latencies: Vec::new() },
    }
}

fn describe(m: &Measured) -> String {
    let r = &m.report;
    let mut s = format!(
        "scenario {} → {} ({:.2} s wall): {}\n",
        r.scenario,
        r.run_dir,
        r.wall_s,
        if r.ok { "ok" } else { "FAILED" }
    );
    for n in &r.nodes {
        s.push_str(&format!("  {:<18} {:<10} {}\n", n.name, n.kind, n.problem.as_deref().unwrap_or("ok")));
    }
    if let Some(mt) = &m.metrics {
        s.push_str(&format!(
            "  success {} ({}), ∫u² dt = {:.3}\n",
            mt.success,
            mt.failure.as_ref().map(|f| format!("{f:?}")).unwrap_or_else(|| "all conditions met".into()),
            mt.int_u2
        ));
        if let Some(t) = &mt.timing {
            s.push_str(&format!(
                "  latency median {:.3} ms, p99 {:.3} ms, max {:.3} ms over {} states; {} missed deadlines, {} stale \
                 periods\n",
                t.latency_median_s * 1e3,
                t.latency_p99_s * 1e3,
                t.latency_max_s * 1e3,
                t.answered,
                t.missed_deadlines,
                t.stale_periods
            ));
        }
    }
    s
}

/// The summary of `--runs N`: success rate and the latency pooled over every run.
fn summary(runs: &[Measured]) -> serde_json::Value {
    let n = runs.len();
    let successes = runs.iter().filter(|m| m.report.ok && m.metrics.as_ref().is_some_and(|x| x.success)).count();
    let pooled =
        acrobot_ros::simulator::RoundTrip::of(runs.iter().flat_map(|m| m.latencies.iter().map(|l| l * 1e3)).collect());
    let timing = |f: fn(&acrobot_study::recorded::TimingMetrics) -> usize| -> usize {
        runs.iter().filter_map(|m| m.metrics.as_ref().and_then(|x| x.timing.as_ref())).map(f).sum()
    };
    serde_json::json!({
        "runs": n,
        "successes": successes,
        "success_rate": successes as f64 / n as f64,
        "failed_launches": runs.iter().filter(|m| !m.report.ok).count(),
        "latency_ms": pooled,
        "missed_deadlines": timing(|t| t.missed_deadlines),
        "stale_periods": timing(|t| t.stale_periods),
    })
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let file = scenario_path(&args.scenario);
    let exe = std::env::current_exe().context("cannot locate the acrobot executable")?;
    // The global `--out DIR` names the run folder (runs go to DIR/<scenario>_<time>/); left at
    // its default (`out`) the scenario's own `out` (normally `bags`) is used.
    let out = if common.out == std::path::Path::new("out") { None } else { Some(common.out.clone()) };
    let sec = args.secure.as_ref().map(|k| SecureLaunch { keystore: k.clone(), strategy: "Enforce".into() });
    if args.foxglove && sec.is_some() {
        return Err(acrobot_study::StudyError::BadField {
            field: "--foxglove".into(),
            reason: "not with --secure: the Foxglove WebSocket server has no authentication and would serve the \
                     secured graph's data to any local process"
                .into(),
        }
        .into());
    }
    if args.wire.two_hosts {
        return run_two_hosts(args, common, &file, exe, out, sec);
    }
    let sc = scenario_for(&file, &args.realtime)?;
    let extra_nodes = if args.foxglove { vec![foxglove_node(args.foxglove_port)] } else { Vec::new() };
    let trace_root = args.realtime.hop_trace.then(|| {
        let base = out.clone().unwrap_or_else(|| PathBuf::from(&sc.out));
        let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis()).unwrap_or(0);
        base.join(format!("hop_trace_{}_{t}", sc.name))
    });
    let mut opts = LaunchOptions { exe, duration: args.duration, out, extra_nodes, ..Default::default() };
    opts.env.extend(rt_priority_env(&args.realtime)?);
    // The file is copied into the run as it is, unless the real-time options changed the scenario.
    let source = (!args.realtime.realtime).then_some(file.as_path());
    let rt = &args.realtime;
    let mut runs = Vec::new();
    let mut trace_dirs = Vec::new();
    for i in 0..rt.runs {
        if let Some(root) = &trace_root {
            let d = std::path::absolute(root.join(format!("run{i}")))?;
            std::fs::create_dir_all(&d).with_context(|| format!("hop trace {}", d.display()))?;
            opts.env.retain(|(k, _)| k != acrobot_ros::trace::ENV);
            opts.env.push((acrobot_ros::trace::ENV.into(), d.display().to_string()));
            trace_dirs.push(d);
        }
        let report = launch_scenario(&sc, source, &opts, sec.as_ref())
            .with_context(|| format!("scenario {}", file.display()))?;
        let m = measure(report);
        if rt.runs > 1 {
            eprintln!("[run {}/{}] {}", i + 1, rt.runs, describe(&m).trim_end());
        }
        runs.push(m);
    }
    let hops = if trace_dirs.is_empty() { None } else { Some(hop_breakdown(&sc, &trace_dirs)?) };
    let hop_text = hops.as_deref().map(describe_hops).unwrap_or_default();
    if rt.runs == 1 {
        let m = &runs[0];
        let mut v = serde_json::to_value(m)?;
        if let Some(h) = &hops {
            v["hops_us"] = serde_json::to_value(h)?;
        }
        common.emit(&v, || describe(m) + &hop_text);
    } else {
        let sum = summary(&runs);
        let mut value = serde_json::json!({ "summary": sum, "runs": runs });
        if let Some(h) = &hops {
            value["hops_us"] = serde_json::to_value(h)?;
        }
        common.emit(&value, || {
            let l = &sum["latency_ms"];
            format!(
                "{}: {} / {} runs succeeded ({:.0} %); latency median {} ms, p99 {} ms, max {} ms over {} states; \
                 {} missed deadlines, {} stale periods\n",
                sc.name,
                sum["successes"],
                sum["runs"],
                100.0 * sum["success_rate"].as_f64().unwrap_or(0.0),
                l["median"],
                l["p99"],
                l["max"],
                l["n"],
                sum["missed_deadlines"],
                sum["stale_periods"]
            ) + &hop_text
        });
    }
    let failed: Vec<String> = runs
        .iter()
        .filter(|m| !m.report.ok)
        .flat_map(|m| m.report.nodes.iter().filter(|n| !n.ok))
        .map(|n| format!("{}: {}", n.name, n.problem.as_deref().unwrap_or("?")))
        .collect();
    if !failed.is_empty() {
        anyhow::bail!("scenario {} failed: {}", sc.name, failed.join("; "));
    }
    Ok(())
}

/// `--two-hosts`: every input checked before anything starts, then the run on two hosts.
/// `--rt-priority P` as the nodes' environment (`SCHED_FIFO` priority P in every node), checked.
fn rt_priority_env(rt: &RealtimeArgs) -> anyhow::Result<Option<(String, String)>> {
    let Some(p) = rt.rt_priority else { return Ok(None) };
    if !(1..=99).contains(&p) {
        return Err(acrobot_study::StudyError::BadField {
            field: "--rt-priority".into(),
            reason: format!("{p} must be in 1..=99"),
        }
        .into());
    }
    Ok(Some((acrobot_ros::node::RT_PRIORITY_ENV.into(), p.to_string())))
}

fn run_two_hosts(
    args: &Args,
    common: &Common,
    file: &std::path::Path,
    exe: PathBuf,
    out: Option<PathBuf>,
    sec: Option<SecureLaunch>,
) -> anyhow::Result<()> {
    let w = &args.wire;
    let mut cfg = crate::two_hosts::wire_config(w.delay_ms, w.jitter_pct, w.loss_pct, w.wire_seed)?;
    let rt_env = rt_priority_env(&args.realtime)?;
    // The wire is on every real-time node's path: at the nodes' priority, or they would starve it.
    cfg.rt_priority = args.realtime.rt_priority.map(|p| p as i32);
    if args.foxglove {
        return Err(acrobot_study::StudyError::BadField {
            field: "--foxglove".into(),
            reason: "not with --two-hosts: the Foxglove server would listen inside the plant's namespace".into(),
        }
        .into());
    }
    // The real-time options (`--realtime`, `--rate`, `--stale-periods`) apply here too.
    let mut sc = scenario_for(file, &args.realtime)?;
    if let Some(d) = args.duration {
        sc.duration = d;
    }
    if let Some(o) = &out {
        sc.out = o.display().to_string();
    }
    crate::two_hosts::placement(&sc).with_context(|| format!("scenario {}", file.display()))?;
    crate::netns::ensure_private_netns_always()?;
    let mut opts = LaunchOptions { exe, ..Default::default() };
    opts.env.extend(rt_env);
    let source = (!args.realtime.realtime).then_some(file);
    let r = crate::two_hosts::run(&sc, source, opts, sec.as_ref(), cfg)?;
    common.emit(&serde_json::to_value(&r)?, || crate::two_hosts::summary(&r));
    if !r.run.ok {
        let bad: Vec<String> = r
            .run
            .nodes
            .iter()
            .filter(|n| !n.ok)
            .map(|n| format!("{}: {}", n.name, n.problem.as_deref().unwrap_or("?")))
            .collect();
        anyhow::bail!("scenario {} on two hosts failed: {}", r.run.scenario, bad.join("; "));
    }
    Ok(())
}
