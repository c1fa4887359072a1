//! `acrobot demo`: the main job. Runs the model-based hybrid (`hybrid_mpc_lqr`:
//! MPC tracking of the shipped swing-up trajectory → saturated LQR), the RL
//! hybrid (`hybrid_rl`: swing-up policy → balancing policy) and the robust
//! model-based hybrid (`hybrid_tvlqr_lqr`: state estimator, TVLQR of the 4.25 N·m
//! reference with the energy fallback → saturated LQR) as ROS 2 node graphs
//! over DDS from the hanging-down state, each recorded to MCAP under `bags/runs/`,
//! then writes the Task 6 comparison (three overlay figures + metrics table) and
//! the full study report to `report/`, and prints a one-line verdict per controller.
//!
//! DDS stays on loopback: with the default discovery range (LOCALHOST) it runs as it is, as a
//! plain user on the host network; with a wider range outside a private network namespace the
//! command re-runs itself inside one (see [`crate::netns`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use acrobot_ros::launch::{launch_secured, LaunchOptions, RunReport, SecureLaunch};
use anyhow::Context;
use bags::metrics::{MetricsSettings, RunMetrics};
use bags::reader::{resolve_mcap, ReadRun, RunSeries};
use serde_json::json;

use crate::cmd::run::scenario_path;
use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Simulated seconds per run (the study's default: the swing-up plus the 10 s final hold).
    #[arg(long, default_value_t = acrobot_study::DEFAULT_DURATION_S)]
    pub duration: f64,
    /// Where the comparison and the report go.
    #[arg(long, default_value = "report")]
    pub report: PathBuf,
    /// Where the recorded runs go.
    #[arg(long, default_value = "bags/runs")]
    pub bags: PathBuf,
    /// Skip the full study report (comparison only).
    #[arg(long)]
    pub no_report: bool,
    /// Run every graph secured (DDS Security, Enforce): DIR holds one SROS2 keystore per scenario,
    /// `DIR/hybrid_mpc_lqr`, `DIR/hybrid_rl` and `DIR/hybrid_tvlqr_lqr` (the graphs share node names
    /// with different permissions), each made by `acrobot keystore init DIR/<s>` and
    /// `acrobot keystore enclave DIR/<s> --scenario <s>`.
    #[arg(long, value_name = "DIR")]
    pub secure: Option<PathBuf>,
}

/// The controllers compared, with their scenario and the legend label (the report's Task 6
/// discussion pairs the first two).
const RUNS: [(&str, &str); 3] = [
    ("hybrid_mpc_lqr", "model-based: MPC → LQR"),
    ("hybrid_rl", "RL: swing-up → balance policy"),
    ("hybrid_tvlqr_lqr", "robust model-based: TVLQR → LQR"),
];

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    anyhow::ensure!(args.duration.is_finite() && args.duration > 0.0, "--duration must be > 0, got {}", args.duration);
    crate::netns::ensure_private_netns()?;
    let started = Instant::now();
    let exe = std::env::current_exe().context("cannot locate the acrobot executable")?;
    let mut reports: Vec<RunReport> = Vec::new();
    let mut series: Vec<RunSeries> = Vec::new();
    let mut problems: Vec<String> = Vec::new();
    for (scenario, label) in RUNS {
        common.note(format!("running {scenario} over DDS ({} s simulated, lockstep)...", args.duration));
        let file = scenario_path(scenario);
        let opts = LaunchOptions {
            exe: exe.clone(),
            duration: Some(args.duration),
            out: Some(args.bags.clone()),
            extra_nodes: Vec::new(),
            ..Default::default()
        };
        let sec = args.secure.as_ref().map(|d| SecureLaunch { keystore: d.join(scenario), strategy: "Enforce".into() });
        match launch_secured(&file, &opts, sec.as_ref()) {
            Ok(report) => {
                if !report.ok {
                    problems.push(format!(
                        "{scenario}: {}",
                        report
                            .nodes
                            .iter()
                            .filter(|n| !n.ok)
                            .map(|n| format!("{}: {}", n.name, n.problem.as_deref().unwrap_or("failed")))
                            .collect::<Vec<_>>()
                            .join("; ")
                    ));
                }
                // The recorder writes the rosbag2 directory <run_dir>/<scenario>/.
                let run_dir = Path::new(&report.run_dir);
                let bag_dir = run_dir.join(&report.scenario);
                let bag = if bag_dir.is_dir() { bag_dir } else { run_dir.to_path_buf() };
                match resolve_mcap(&bag).and_then(|p| RunSeries::read(&p)) {
                    Ok(mut s) => {
                        s.label = label.to_string();
                        series.push(s);
                    }
                    Err(e) => problems.push(format!("{scenario}: no readable recording: {e}")),
                }
                reports.push(report);
            }
            Err(e) => problems.push(format!("{scenario}: launch failed: {e:#}")),
        }
    }
    anyhow::ensure!(!series.is_empty(), "no run produced a recording: {}", problems.join(" | "));

    let compare_dir = args.report.join("compare");
    std::fs::create_dir_all(&compare_dir).with_context(|| format!("cannot create {}", compare_dir.display()))?;
    let cmp = acrobot_study::report::compare::compare(&series, &compare_dir, &MetricsSettings::default(), "svg")?;
    let report_file: Option<PathBuf> = if args.no_report {
        None
    } else {
        common.note("writing the study report (Tasks 1-6, every number computed now)...");
        // The robustness protocol takes about a minute: `acrobot report` has it, the demo does not.
        let study =
            acrobot_study::report::StudyOptions { robustness: false, duration: args.duration, ..Default::default() };
        let opts = acrobot_study::report::ReportOptions {
            out_dir: args.report.clone(),
            runs: series.clone(),
            study: Some(study),
            generated_at: bags::writer::utc_stamp(bags::writer::now_ns()),
            ..Default::default()
        };
        Some(acrobot_study::report::generate(&opts)?.markdown)
    };

    let verdicts: Vec<String> = cmp.runs.iter().map(verdict).collect();
    let value = json!({
        "runs": reports,
        "metrics": cmp.runs,
        "figures": cmp.figures,
        "table_md": cmp.table_md,
        "table_csv": cmp.table_csv,
        "report": report_file,
        "verdicts": verdicts,
        "problems": problems,
        "wall_s": started.elapsed().as_secs_f64(),
    });
    common.emit(&value, || {
        let mut s = String::new();
        for r in &reports {
            s.push_str(&format!("recorded {} → {}\n", r.scenario, r.run_dir));
        }
        s.push_str(&format!(
            "comparison: {} (figures: {})\n",
            cmp.table_md.display(),
            cmp.figures.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
        ));
        if let Some(r) = &report_file {
            s.push_str(&format!("report: {}\n", r.display()));
        }
        for v in &verdicts {
            s.push_str(v);
            s.push('\n');
        }
        for p in &problems {
            s.push_str(&format!("problem: {p}\n"));
        }
        s.push_str(&format!("done in {:.1} s", started.elapsed().as_secs_f64()));
        s
    });
    anyhow::ensure!(problems.is_empty(), "{} problem(s): {}", problems.len(), problems.join(" | "));
    Ok(())
}

/// One line per controller: the verdict of the study's success definition, when upright was
/// first reached and from when it stayed, and the periods the applied torque was a fallback
/// (a controller's, e.g. the energy swing-up, or the switcher's zero torque) when there were any.
pub fn verdict(m: &RunMetrics) -> String {
    let applied = m.fallback_steps.get(APPLIED_STATUS).copied().unwrap_or(0);
    let fallbacks = match (applied, m.switcher_fallbacks) {
        (0, 0) => String::new(),
        (a, s) => format!(", fallback torque in {a} period(s) ({s} the switcher's zero torque)"),
    };
    let at = |v: Option<f64>| v.map_or("never".to_string(), |t| format!("at {t:.2} s"));
    let outcome = match m.failure {
        None => "SUCCESS".to_string(),
        Some(f) => format!("FAILED ({})", f.as_str()),
    };
    format!(
        "{:<32} {}: upright region reached {}, stayed from {}; ∫u² dt = {:.1} N²m²s, peak |u| = {:.2} N·m, {} mode switch(es)",
        m.label,
        outcome,
        at(m.time_to_reach_s),
        m.stayed_from_s.map_or("—".to_string(), |t| format!("{t:.2} s")),
        m.int_u2,
        m.peak_abs_u,
        m.mode_switches
    ) + &fallbacks
}

/// The status topic of the applied command (the switcher's, `acrobot_ros::names::EFFORT_STATUS`).
const APPLIED_STATUS: &str = acrobot_ros::names::EFFORT_STATUS;
