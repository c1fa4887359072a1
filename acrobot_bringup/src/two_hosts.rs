//! `acrobot run SCENARIO --two-hosts`: the scenario's nodes on two hosts, "plant" (simulator,
//! recorder) and "brain" (controllers, switcher), joined by the emulated wire of `acrobot_wire`
//! (one-way delay, uniform jitter, seeded Bernoulli loss; see `acrobot_wire::wire`).
//!
//! Order: every input is checked first (wire values, the scenario and its `[placement]`, flags
//! that cannot go with two hosts) → outside a private network namespace the command re-runs itself
//! in one ([`crate::netns::ensure_private_netns_always`]) → the two host namespaces and the wire
//! are made → the launcher starts each node inside its host's namespace (`setns` before exec)
//! with `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` (the nodes' netns guard still applies: they see
//! `ACROBOT_NETNS=1`) → the run → the wire stops → the recorder's bag is measured by the study's
//! one success definition (`bags::metrics`). The timing (`lockstep` or `realtime`) is the
//! scenario's, passed through untouched: lockstep stays exact over the wire (only slower).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use acrobot_ros::launch::{launch_scenario, LaunchOptions, RunReport, Scenario, SecureLaunch};
use acrobot_wire::{Host, TwoHosts, WireConfig, WireStats};
use bags::metrics::{MetricsSettings, RunMetrics};
use bags::reader::{resolve_mcap, ReadRun, RunSeries};
use serde::Serialize;

/// What a two-host run reports (`--json`).
#[derive(Debug, Serialize)]
pub struct TwoHostReport {
    /// Every node ran and stopped cleanly, and the recorded run succeeded by the study's definition.
    pub success: bool,
    /// The launcher's report (nodes, exit codes, run folder).
    pub run: RunReport,
    /// The recorded run's metrics (None: no readable bag; `problem` says why).
    pub metrics: Option<RunMetrics>,
    pub problem: Option<String>,
    /// Node name → host.
    pub placement: BTreeMap<String, Host>,
    /// The wire: configuration, frames forwarded / dropped per direction, the achieved delay.
    pub wire: WireStats,
}

/// A wire configuration from the CLI values, or a `BadField` naming the flag.
pub fn wire_config(delay_ms: f64, jitter_pct: f64, loss_pct: f64, seed: u64) -> anyhow::Result<WireConfig> {
    let cfg = WireConfig { delay_ms, jitter_pct, loss_pct, seed, rt_priority: None };
    cfg.validate().map_err(|e| {
        let (field, reason) = match e {
            acrobot_wire::WireError::BadField { field, reason } => (field, reason),
            other => ("wire".into(), other.to_string()),
        };
        acrobot_study::StudyError::BadField { field: format!("--{}", field.replace('_', "-")), reason }
    })?;
    Ok(cfg)
}

/// The host of every node (placement checked by `Scenario::validate`).
pub fn placement(sc: &Scenario) -> anyhow::Result<BTreeMap<String, Host>> {
    sc.validate()?;
    sc.nodes
        .iter()
        .map(|n| {
            let h = sc.host_of(n);
            Host::parse(h).map(|h| (n.name.clone(), h)).ok_or_else(|| {
                acrobot_study::StudyError::BadField { field: format!("placement.{}", n.name), reason: h.into() }.into()
            })
        })
        .collect()
}

/// Run `sc` (overrides already applied, validated) on two hosts; `source` is the scenario file
/// copied into the run when `sc` is that file unchanged (else `sc` itself is written).
pub fn run(
    sc: &Scenario,
    source: Option<&Path>,
    mut opts: LaunchOptions,
    security: Option<&SecureLaunch>,
    cfg: WireConfig,
) -> anyhow::Result<TwoHostReport> {
    let placement = placement(sc)?;
    let hosts = TwoHosts::create(cfg)?;
    for (node, host) in &placement {
        opts.node_netns.insert(node.clone(), hosts.ns(*host).fd());
    }
    opts.env.push(("ROS_AUTOMATIC_DISCOVERY_RANGE".into(), "SUBNET".into()));
    let report = launch_scenario(sc, source, &opts, security);
    let wire = hosts.stop();
    let report = report?;
    let (metrics, problem) = match measure(&report) {
        Ok(m) => (Some(m), None),
        Err(e) => (None, Some(format!("{e:#}"))),
    };
    let success = report.ok && metrics.as_ref().is_some_and(|m| m.success);
    Ok(TwoHostReport { success, run: report, metrics, problem, placement, wire })
}

/// The recorder's bag (`<run>/<scenario>/`) measured by the study.
fn measure(report: &RunReport) -> anyhow::Result<RunMetrics> {
    let run_dir = PathBuf::from(&report.run_dir);
    let bag_dir = run_dir.join(&report.scenario);
    let bag = if bag_dir.is_dir() { bag_dir } else { run_dir };
    let mut series = RunSeries::read(&resolve_mcap(&bag)?)?;
    series.label = report.scenario.clone();
    Ok(bags::metrics::compute(&series, &MetricsSettings::default())?)
}

/// The human-readable summary.
pub fn summary(r: &TwoHostReport) -> String {
    let c = &r.wire.config;
    let mut s = format!(
        "scenario {} on two hosts → {} ({:.2} s wall): {}\n  wire: delay {} ms ± {} %, loss {} %, seed {}\n",
        r.run.scenario,
        r.run.run_dir,
        r.run.wall_s,
        if r.success { "SUCCESS" } else { "not a success" },
        c.delay_ms,
        c.jitter_pct,
        c.loss_pct,
        c.seed
    );
    for (name, d) in [("plant → brain", &r.wire.a_to_b), ("brain → plant", &r.wire.b_to_a)] {
        s.push_str(&format!(
            "  {name}: {} frames in, {} forwarded, {} dropped, delay median {} ms, p99 {} ms\n",
            d.frames_in,
            d.forwarded,
            d.dropped,
            d.delay_median_ms.map_or("-".into(), |v| format!("{v:.3}")),
            d.delay_p99_ms.map_or("-".into(), |v| format!("{v:.3}")),
        ));
    }
    for n in &r.run.nodes {
        let host = r.placement.get(&n.name).map_or("?", |h| h.as_str());
        let kind = n.kind.to_string();
        s.push_str(&format!("  {:<18} {kind:<10} {host:<6} {}\n", n.name, n.problem.as_deref().unwrap_or("ok")));
    }
    match (&r.metrics, &r.problem) {
        (Some(m), _) => s.push_str(&format!(
            "  recorded: {} samples, success {}, ∫u² dt = {:.2} N²m²s",
            m.samples, m.success, m.int_u2
        )),
        (None, Some(p)) => s.push_str(&format!("  no metrics: {p}")),
        _ => {}
    }
    s
}
