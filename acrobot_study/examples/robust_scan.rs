//! Measure variants of the robust hybrids on (a subset of) the robustness protocol.
//!
//! `cargo run --release -p acrobot_study --example robust_scan -- KIND [PATCH] [CRITERIA] [STARTS]`
//!
//! * KIND: `tvlqr-lqr`, `mpc-lqr-robust` or `nmpc-lqr` (the defaults of [`RobustOptions::with_tracker`]);
//! * PATCH: a JSON object merged over those options (nested objects merged key by key),
//!   e.g. `{"estimator": null}` or `{"fallback": {"threshold": 0.8}}`;
//! * CRITERIA: comma-separated protocol criteria (default all; `none` skips the protocol);
//! * STARTS: number of nominal perturbed starts (seed 1, ±0.05) to run first (default 0).
//!
//! `ROBUST_SCAN_LEVELS=N` evaluates on N levels per criterion instead of 21.
//!
//! Prints the scores and every failed level (criterion, parameter, level, successes/runs).

use acrobot_study::design::{RobustOptions, TrackerKind};
use acrobot_study::robustness::{evaluate, Criterion, Protocol};
use acrobot_study::{run_batch, Design, Scenario};
use serde_json::Value;

fn merge(base: &mut Value, patch: &Value) {
    match (base, patch) {
        (Value::Object(b), Value::Object(p)) => {
            for (k, v) in p {
                match b.get_mut(k) {
                    Some(slot) if slot.is_object() && v.is_object() => merge(slot, v),
                    _ => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, p) => *b = p.clone(),
    }
}

/// One run on the plant with `PARAM=LEVEL` (a model parameter of the protocol): the verdict,
/// the mode changes and the state every second.
fn diagnose(design: &Design, spec: &str) -> Result<(), Box<dyn std::error::Error>> {
    use acrobot_study::robustness::ModelParam;
    let (name, level) = spec.split_once('=').ok_or("diag:PARAM=LEVEL")?;
    let param = ModelParam::ALL.into_iter().find(|p| p.as_str() == name).ok_or("unknown parameter")?;
    let sc = Scenario { plant: Some(param.apply(&design.model(), level.parse()?)), ..Default::default() };
    let r = acrobot_study::run_one(design, &sc, &design.nominal_start(), 0, 0)?;
    println!("verdict: {:?}", r.metrics.verdict);
    let mut last = None;
    for (k, c) in r.traj.controls.iter().enumerate() {
        if last != Some(c.mode) {
            println!("  t = {:.2}: {:?}", r.traj.t[k], c.mode);
            last = Some(c.mode);
        }
    }
    for k in (0..r.traj.t.len()).step_by(50) {
        let x = r.traj.x[k];
        println!("  t = {:5.2}: x = [{:7.3}, {:7.3}, {:7.3}, {:7.3}]", r.traj.t[k], x[0], x[1], x[2], x[3]);
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let kind = args.first().map_or("tvlqr-lqr", |s| s.as_str());
    let tracker = match kind {
        "tvlqr-lqr" => TrackerKind::Tvlqr,
        "mpc-lqr-robust" => TrackerKind::Mpc,
        "nmpc-lqr" => TrackerKind::Nmpc,
        other => return Err(format!("unknown kind {other}").into()),
    };
    let mut opts = serde_json::to_value(RobustOptions::with_tracker(tracker))?;
    if let Some(p) = args.get(1) {
        merge(&mut opts, &serde_json::from_str(p)?);
    }
    let options: RobustOptions = serde_json::from_value(opts)?;
    let design = Design::robust(options)?;
    if let Design::Robust(r) = &design {
        println!("switch level c_in = {:.4} ({})", r.switch.level, r.switch.level_from);
    }
    let starts: usize = args.get(3).map_or(Ok(0), |s| s.parse())?;
    if starts > 0 {
        // ROBUST_SCAN_PERTURBATION / ROBUST_SCAN_DURATION: the starts' half-width and the run length
        // (`acrobot hybrid --starts N --perturbation P --duration D`); ROBUST_SCAN_SEED (default 1).
        let mut sc = Scenario::default();
        if let Ok(p) = std::env::var("ROBUST_SCAN_PERTURBATION") {
            sc.starts = acrobot_study::scenario::Starts::Perturbed { amplitude: p.parse()? };
        }
        if let Ok(d) = std::env::var("ROBUST_SCAN_DURATION") {
            sc.duration = d.parse()?;
        }
        let seed = std::env::var("ROBUST_SCAN_SEED").map_or(Ok(1), |s| s.parse())?;
        let b = run_batch(&design, &sc, starts, seed)?;
        println!("perturbed starts: {} of {} succeed", b.summary.successes, b.summary.runs);
        for r in b.runs.iter().filter(|r| r.metrics.success) {
            let stayed = r.metrics.verdict.stayed_from_s;
            println!("  ok run {}: stayed from {stayed:?} phases {:?}", r.run, r.metrics.phase_steps);
        }
        for r in b.runs.iter().filter(|r| !r.metrics.success) {
            println!("  failed run {}: {:?} phases {:?}", r.run, r.metrics.verdict.failure, r.metrics.phase_steps);
        }
    }
    let crit = args.get(2).map_or("all", |s| s.as_str());
    if crit == "none" {
        return Ok(());
    }
    if let Some(spec) = crit.strip_prefix("diag:") {
        return diagnose(&design, spec);
    }
    let mut p = Protocol::default();
    // ROBUST_SCAN_LEVELS: another level grid than the protocol's 21 (a check against tuning on its levels).
    if let Ok(n) = std::env::var("ROBUST_SCAN_LEVELS") {
        p.levels = n.parse()?;
    }
    if crit != "all" {
        p.criteria = crit.split(',').map(|c| c.trim().parse::<Criterion>()).collect::<Result<_, _>>()?;
    }
    let r = evaluate(&design, &p, &|_, _| {})?;
    println!("scores: {}", serde_json::to_string(&r.criteria)?);
    println!("overall (of those run): {:.3}", r.overall);
    println!("model parameters: {}", serde_json::to_string(&r.model_parameters)?);
    for (c, levels) in &r.levels {
        let failed: Vec<String> = levels
            .iter()
            .filter(|l| !l.success)
            .map(|l| {
                let param = l.param.map_or(String::new(), |p| format!("{}=", p.as_str()));
                format!("{param}{:.3} ({}/{})", l.level, l.successes, l.runs)
            })
            .collect();
        println!("{c} failed: {}", failed.join(", "));
    }
    Ok(())
}
