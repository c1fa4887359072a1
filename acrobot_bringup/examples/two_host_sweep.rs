//! The two-host sweep of issue 16: success rate and ∫u² dt of the hybrids against the wire's
//! one-way delay and loss, `runs` runs per cell, each run `acrobot run SCENARIO --two-hosts
//! --delay-ms D --jitter-pct J --loss-pct P --wire-seed k [EXTRA...]` (its own two host
//! namespaces and wire, so runs never share a DDS graph). Success is the study's one definition,
//! as `acrobot run --two-hosts --json` reports it from the recorder's bag; a run that fails to
//! finish counts as a failure (its problem is kept).
//!
//! ```text
//! cargo build --release -p acrobot_bringup --examples
//! scripts/netns-run target/release/examples/two_host_sweep [--scenarios hybrid_mpc_lqr,hybrid_rl]
//!     [--delays 0,2,5,10,20] [--losses 0,1,5,10] [--runs 10] [--jitter-pct 10] [--duration S]
//!     [--out out/two_host_sweep] [-- EXTRA ARGS FOR acrobot run, e.g. --realtime]
//! ```
//! Writes `OUT/sweep.json` (every cell and run), `OUT/sweep.md` (the table) and `OUT/sweep.svg`
//! (per scenario: success rate and mean ∫u² dt against the delay, one line per loss). In lockstep
//! (the shipped scenarios' timing) every run of a cell is the same exact run, only slower; the
//! sweep is meant for `--realtime` (pass it after `--`).

use std::path::{Path, PathBuf};
use std::process::Command;

use acrobot_viz::{palette, save_panels, Panel, Series};
use serde::Serialize;

#[derive(Debug)]
struct Opts {
    scenarios: Vec<String>,
    delays: Vec<f64>,
    losses: Vec<f64>,
    runs: usize,
    jitter_pct: f64,
    duration: Option<f64>,
    out: PathBuf,
    extra: Vec<String>,
}

#[derive(Debug, Serialize)]
struct RunResult {
    seed: u64,
    success: bool,
    int_u2: Option<f64>,
    wall_s: Option<f64>,
    frames_dropped: Option<u64>,
    frames_forwarded: Option<u64>,
    problem: Option<String>,
}

#[derive(Debug, Serialize)]
struct Cell {
    scenario: String,
    delay_ms: f64,
    jitter_pct: f64,
    loss_pct: f64,
    runs: usize,
    successes: usize,
    success_rate: f64,
    /// Mean ∫u² dt over the runs that produced a recording.
    int_u2_mean: Option<f64>,
    wall_s_mean: Option<f64>,
    results: Vec<RunResult>,
}

fn list(s: &str, what: &str) -> anyhow::Result<Vec<f64>> {
    s.split(',').map(|v| v.trim().parse::<f64>().map_err(|e| anyhow::anyhow!("{what}: `{v}`: {e}"))).collect()
}

fn parse() -> anyhow::Result<Opts> {
    let mut o = Opts {
        scenarios: vec!["hybrid_mpc_lqr".into(), "hybrid_rl".into()],
        delays: vec![0.0, 2.0, 5.0, 10.0, 20.0],
        losses: vec![0.0, 1.0, 5.0, 10.0],
        runs: 10,
        jitter_pct: 10.0,
        duration: None,
        out: PathBuf::from("out/two_host_sweep"),
        extra: Vec::new(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        if a == "--" {
            o.extra = it.by_ref().collect();
            break;
        }
        let mut val = || it.next().ok_or_else(|| anyhow::anyhow!("{a} needs a value"));
        match a.as_str() {
            "--scenarios" => o.scenarios = val()?.split(',').map(String::from).collect(),
            "--delays" => o.delays = list(&val()?, "--delays")?,
            "--losses" => o.losses = list(&val()?, "--losses")?,
            "--runs" => o.runs = val()?.parse()?,
            "--jitter-pct" => o.jitter_pct = val()?.parse()?,
            "--duration" => o.duration = Some(val()?.parse()?),
            "--out" => o.out = PathBuf::from(val()?),
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    anyhow::ensure!(o.runs > 0, "--runs must be > 0");
    Ok(o)
}

/// `target/release/acrobot`, beside this example's folder.
fn acrobot_exe() -> anyhow::Result<PathBuf> {
    let me = std::env::current_exe()?;
    let exe = me.parent().and_then(Path::parent).map(|d| d.join("acrobot"));
    exe.filter(|p| p.exists()).ok_or_else(|| anyhow::anyhow!("acrobot binary not found: cargo build --release"))
}

fn one_run(o: &Opts, exe: &Path, scenario: &str, delay: f64, loss: f64, seed: u64) -> RunResult {
    let mut cmd = Command::new(exe);
    cmd.arg("--json").arg("--out").arg(o.out.join("runs")).arg("run").arg(scenario).arg("--two-hosts");
    cmd.args(["--delay-ms", &delay.to_string(), "--jitter-pct", &o.jitter_pct.to_string()]);
    cmd.args(["--loss-pct", &loss.to_string(), "--wire-seed", &seed.to_string()]);
    if let Some(d) = o.duration {
        cmd.args(["--duration", &d.to_string()]);
    }
    cmd.args(&o.extra);
    let mut r = RunResult {
        seed,
        success: false,
        int_u2: None,
        wall_s: None,
        frames_dropped: None,
        frames_forwarded: None,
        problem: None,
    };
    let out = match cmd.output() {
        Ok(out) => out,
        Err(e) => {
            r.problem = Some(format!("cannot start acrobot: {e}"));
            return r;
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text.lines().last().unwrap_or("")) else {
        let err = String::from_utf8_lossy(&out.stderr);
        r.problem = Some(format!("no JSON report: {}", err.lines().last().unwrap_or("")));
        return r;
    };
    r.success = v["success"].as_bool().unwrap_or(false);
    r.int_u2 = v["metrics"]["int_u2"].as_f64();
    r.wall_s = v["run"]["wall_s"].as_f64();
    let sum = |k: &str| Some(v["wire"]["a_to_b"][k].as_u64()? + v["wire"]["b_to_a"][k].as_u64()?);
    r.frames_dropped = sum("dropped");
    r.frames_forwarded = sum("forwarded");
    r.problem = v["problem"].as_str().map(String::from).or_else(|| {
        (!out.status.success()).then(|| String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("").to_string())
    });
    r
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = v.collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn plot(o: &Opts, cells: &[Cell]) -> anyhow::Result<PathBuf> {
    let mut panels = Vec::new();
    for sc in &o.scenarios {
        let mut rate =
            Panel::new(format!("{sc}: success rate"), "one-way delay [ms]", "success rate").y_range(0.0, 1.05);
        let mut energy = Panel::new(format!("{sc}: mean ∫u² dt"), "one-way delay [ms]", "∫u² dt [N²m²s]");
        for (i, &loss) in o.losses.iter().enumerate() {
            let c: Vec<&Cell> = cells.iter().filter(|c| &c.scenario == sc && c.loss_pct == loss).collect();
            let col = palette(i);
            let name = format!("loss {loss} %");
            let xs: Vec<f64> = c.iter().map(|c| c.delay_ms).collect();
            rate = rate.with(Series::line(&name, xs, c.iter().map(|c| c.success_rate).collect()).with_color(col));
            let e: Vec<(f64, f64)> = c.iter().filter_map(|c| Some((c.delay_ms, c.int_u2_mean?))).collect();
            energy = energy.with(
                Series::line(&name, e.iter().map(|p| p.0).collect(), e.iter().map(|p| p.1).collect()).with_color(col),
            );
        }
        panels.push(rate);
        panels.push(energy);
    }
    let path = o.out.join("sweep.svg");
    let title = format!("two hosts: {} run(s) per cell, jitter {} % of the delay", o.runs, o.jitter_pct);
    save_panels(&path, &title, &panels, 2)?;
    Ok(path)
}

fn main() -> anyhow::Result<()> {
    let o = parse()?;
    let exe = acrobot_exe()?;
    std::fs::create_dir_all(&o.out)?;
    let started = std::time::Instant::now();
    let mut cells = Vec::new();
    let mut md = String::from(
        "| scenario | delay [ms] | loss [%] | success | mean ∫u² dt | mean wall [s] |\n|---|---|---|---|---|---|\n",
    );
    for sc in &o.scenarios {
        for &delay in &o.delays {
            for &loss in &o.losses {
                let results: Vec<RunResult> =
                    (0..o.runs as u64).map(|k| one_run(&o, &exe, sc, delay, loss, k)).collect();
                let successes = results.iter().filter(|r| r.success).count();
                let cell = Cell {
                    scenario: sc.clone(),
                    delay_ms: delay,
                    jitter_pct: o.jitter_pct,
                    loss_pct: loss,
                    runs: o.runs,
                    successes,
                    success_rate: successes as f64 / o.runs as f64,
                    int_u2_mean: mean(results.iter().filter_map(|r| r.int_u2)),
                    wall_s_mean: mean(results.iter().filter_map(|r| r.wall_s)),
                    results,
                };
                let f = |v: Option<f64>, p: usize| v.map_or("-".into(), |v| format!("{v:.p$}"));
                let line = format!(
                    "| {sc} | {delay} | {loss} | {successes}/{} | {} | {} |\n",
                    o.runs,
                    f(cell.int_u2_mean, 2),
                    f(cell.wall_s_mean, 1)
                );
                eprint!("{line}");
                md.push_str(&line);
                cells.push(cell);
            }
        }
    }
    let svg = plot(&o, &cells)?;
    std::fs::write(o.out.join("sweep.md"), &md)?;
    let json = serde_json::json!({
        "extra_args": o.extra, "runs_per_cell": o.runs, "wall_s": started.elapsed().as_secs_f64(),
        "cells": cells, "plot": svg,
    });
    std::fs::write(o.out.join("sweep.json"), serde_json::to_string_pretty(&json)?)?;
    print!("{md}");
    println!("sweep: {} cells in {:.1} s → {}", cells.len(), started.elapsed().as_secs_f64(), o.out.display());
    Ok(())
}
