//! The report's Task 6 discussion, written from measured numbers only.
//!
//! Inputs: the [`RunMetrics`] of the recorded runs, their [`Smoothness`] (computed here
//! from the bags' applied torque), and optionally the [`StudyFacts`] the caller measured
//! while generating the report (success rates on seeded starts, robustness runs, basins,
//! what each controller needed to be built). Every sentence states the numbers it is
//! based on; a comparison is only made when both sides have the number.
//!
//! **Smoothness.** With the applied torque samples (t_k, u_k) of a bag:
//! max |Δu| = max_k |u_{k+1} − u_k|, total variation TV = Σ_k |u_{k+1} − u_k|, and the
//! jump at the switch |Δu|_switch = max |u_{k+1} − u_k| over the sample pairs with
//! t_{k+1} ∈ [t_s, t_s + w] (w = [`SWITCH_WINDOW_S`]), t_s the first mode change.

use std::fmt::Write as _;

use crate::recorded::{RunMetrics, RunSeries};

/// Window after a mode change in which the torque jump is attributed to the switch [s].
pub const SWITCH_WINDOW_S: f64 = 0.06;

/// Torque smoothness of one recorded run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Smoothness {
    /// Largest step-to-step change of the applied torque [N·m] and when it happens [s].
    pub max_du: f64,
    pub max_du_t: f64,
    /// 95th percentile of |Δu| over the steps where the torque changes [N·m].
    pub p95_du: f64,
    /// Σ |Δu| over the run [N·m].
    pub total_variation: f64,
    /// First mode change [s] and the torque jump there [N·m].
    pub switch_t: Option<f64>,
    pub switch_du: Option<f64>,
}

/// First mode change in the run: of the hybrid switcher's mode when the bag has
/// `HybridStatus` samples, else of the controller's (as [`crate::metrics`] counts them).
fn first_switch(run: &RunSeries) -> Option<f64> {
    if !run.hybrid.is_empty() {
        run.hybrid.windows(2).find(|w| w[0].mode != w[1].mode).map(|w| w[1].t)
    } else {
        run.status.windows(2).find(|w| w[0].mode != w[1].mode).map(|w| w[1].t)
    }
}

/// Smoothness of the applied torque (non-finite samples are skipped).
pub fn smoothness(run: &RunSeries) -> Smoothness {
    let n = run.t.len().min(run.u_applied.len());
    let mut s = Smoothness { switch_t: first_switch(run), ..Default::default() };
    let mut changes = Vec::new();
    for k in 1..n {
        let du = (run.u_applied[k] - run.u_applied[k - 1]).abs();
        if !du.is_finite() {
            continue;
        }
        if du > 0.0 {
            changes.push(du);
        }
        s.total_variation += du;
        if du > s.max_du {
            s.max_du = du;
            s.max_du_t = run.t[k];
        }
        if let Some(ts) = s.switch_t {
            if run.t[k] >= ts - 1e-9 && run.t[k] <= ts + SWITCH_WINDOW_S {
                s.switch_du = Some(s.switch_du.map_or(du, |m: f64| m.max(du)));
            }
        }
    }
    changes.sort_by(f64::total_cmp);
    if !changes.is_empty() {
        s.p95_du = changes[((changes.len() - 1) as f64 * 0.95).round() as usize];
    }
    s
}

/// One controller's numbers measured outside the bags (on seeded starts, robustness runs).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ControllerFacts {
    pub label: String,
    /// Successful runs / starts, and over the successful runs the median time to upright
    /// (first switch to stabilize), median ∫u² dt and the largest peak |u|.
    pub success_rate: Option<f64>,
    pub median_time_to_upright_s: Option<f64>,
    pub median_energy: Option<f64>,
    pub max_abs_u: Option<f64>,
    /// Over all starts: median time of the first entry into the course region.
    pub median_region_reached_s: Option<f64>,
    /// Robustness case → survived (success as defined by `acrobot hybrid`).
    pub robustness: Vec<(String, bool)>,
    /// Fraction of uniform samples of the course region / its quarter the stabilizer captures.
    pub basin_fraction_region: Option<f64>,
    pub basin_fraction_quarter: Option<f64>,
    /// What it needed to be built, each item with its numbers.
    pub build: Vec<String>,
}

/// The study-level facts for the discussion.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StudyFacts {
    pub starts: usize,
    pub seed: u64,
    pub perturbation: f64,
    pub controllers: Vec<ControllerFacts>,
}

fn opt(v: Option<f64>, digits: usize, unit: &str) -> String {
    v.map_or("n/a".to_string(), |x| format!("{x:.digits$}{unit}"))
}

/// "a is r× b" with r = a / b, when both are finite and b > 0.
fn ratio(a: f64, b: f64) -> Option<f64> {
    (a.is_finite() && b.is_finite() && b > 0.0).then(|| a / b)
}

/// The discussion in Markdown.
pub fn discussion(m: &[RunMetrics], smooth: &[Smoothness], facts: Option<&StudyFacts>) -> String {
    let mut s = String::from("### Discussion (generated from the numbers above)\n\n");
    s += "**The recorded runs** (the bags above):\n\n";
    for (r, sm) in m.iter().zip(smooth) {
        let _ = writeln!(
            s,
            "- **{}** {} — first in the upright region at {}, longest stay {:.1} s; ∫u² dt = {:.2} N²·m²·s, peak |u| = {:.2} N·m; \
             smoothness: max |Δu| between samples = {:.2} N·m (at t = {:.2} s), 95th percentile of the nonzero |Δu| = {:.3} N·m, total variation Σ|Δu| = {:.1} N·m, {} mode switch(es){}{}.",
            r.label,
            if r.success { "**held the upright ≥ 10 s**" } else { "**did not hold the upright for 10 s**" },
            opt(r.time_to_reach_s, 2, " s"),
            r.longest_upright_s,
            r.int_u2,
            r.peak_abs_u,
            sm.max_du,
            sm.max_du_t,
            sm.p95_du,
            sm.total_variation,
            r.mode_switches,
            match (sm.switch_t, sm.switch_du) {
                (Some(t), Some(du)) => format!(", |Δu| at the first switch (t = {t:.2} s) = {du:.2} N·m"),
                _ => String::new(),
            },
            if r.solve_time.count > 0 { format!("; per-step controller time (solve or inference) median {:.2} ms, max {:.2} ms", r.solve_time.median * 1e3, r.solve_time.max * 1e3) } else { String::new() }
        );
    }
    if let [a, b, ..] = m {
        let (sa, sb) = (&smooth[0], &smooth[1]);
        s += "\n";
        match (a.time_to_reach_s, b.time_to_reach_s) {
            (Some(ta), Some(tb)) => {
                let (f, tf, ts) = if ta <= tb { (a, ta, tb) } else { (b, tb, ta) };
                let _ = write!(
                    s,
                    "**Time to upright:** {} enters the region {:.2} s earlier ({tf:.2} s vs {ts:.2} s). ",
                    f.label,
                    ts - tf
                );
            }
            (Some(_), None) => {
                let _ = write!(s, "**Time to upright:** only {} reaches the region. ", a.label);
            }
            (None, Some(_)) => {
                let _ = write!(s, "**Time to upright:** only {} reaches the region. ", b.label);
            }
            (None, None) => s += "**Time to upright:** neither run reaches the region. ",
        }
        if let Some(r) = ratio(b.int_u2, a.int_u2) {
            let _ = write!(
                s,
                "**Energy:** {} uses {:.2}× the ∫u² dt of {} ({:.2} vs {:.2}); ",
                b.label, r, a.label, b.int_u2, a.int_u2
            );
        }
        let _ = write!(s, "both are limited to |u| ≤ 5 N·m (peaks {:.2} and {:.2} N·m). ", a.peak_abs_u, b.peak_abs_u);
        if let Some(r) = ratio(sb.total_variation, sa.total_variation) {
            let _ = write!(
                s,
                "**Smoothness:** the torque of {} varies {:.2}× as much in total (Σ|Δu| {:.1} vs {:.1} N·m), 95th-percentile step {:.3} vs {:.3} N·m, largest single step {:.2} vs {:.2} N·m",
                b.label, r, sb.total_variation, sa.total_variation, sb.p95_du, sa.p95_du, sb.max_du, sa.max_du
            );
            match (sa.switch_du, sb.switch_du) {
                (Some(x), Some(y)) => {
                    let _ =
                        write!(s, "; at the switch the jump is {x:.2} N·m ({}) vs {y:.2} N·m ({})", a.label, b.label);
                }
                (Some(x), None) => {
                    let _ = write!(s, "; only {} switched (jump {x:.2} N·m)", a.label);
                }
                (None, Some(y)) => {
                    let _ = write!(s, "; only {} switched (jump {y:.2} N·m)", b.label);
                }
                (None, None) => {}
            }
            s += ".";
        }
        s += "\n";
    }
    if let Some(f) = facts {
        let _ = writeln!(
            s,
            "\n**On {} seeded starts** (hanging down, each component perturbed uniformly by ±{}, seed {}; 10 s hold required):\n",
            f.starts, f.perturbation, f.seed
        );
        s += "| controller | success rate | median time to upright (successful runs) | median ∫u² dt (successful) | peak \\|u\\| (successful) | median first region entry (all) | basin: course region / quarter | robustness runs survived |\n|---|---|---|---|---|---|---|---|\n";
        for c in &f.controllers {
            let survived: Vec<&str> = c.robustness.iter().filter(|r| r.1).map(|r| r.0.as_str()).collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} / {} | {} of {}{} |",
                c.label,
                opt(c.success_rate.map(|r| 100.0 * r), 0, " %"),
                opt(c.median_time_to_upright_s, 2, " s"),
                opt(c.median_energy, 1, ""),
                opt(c.max_abs_u, 2, " N·m"),
                opt(c.median_region_reached_s, 2, " s"),
                opt(c.basin_fraction_region.map(|r| 100.0 * r), 1, " %"),
                opt(c.basin_fraction_quarter.map(|r| 100.0 * r), 1, " %"),
                survived.len(),
                c.robustness.len(),
                if survived.is_empty() { String::new() } else { format!(" ({})", survived.join(", ")) }
            );
        }
        s += "\n";
        if let [a, b, ..] = f.controllers.as_slice() {
            if let (Some(ra), Some(rb)) = (a.success_rate, b.success_rate) {
                let _ = write!(
                    s,
                    "**Reliability:** {} succeeds in {:.0} % of the starts, {} in {:.0} %",
                    a.label,
                    100.0 * ra,
                    b.label,
                    100.0 * rb
                );
                s += if ra > rb {
                    format!(" — {} is the more reliable one here. ", a.label)
                } else if rb > ra {
                    format!(" — {} is the more reliable one here. ", b.label)
                } else {
                    ". ".to_string()
                }
                .as_str();
            }
            let failed =
                |c: &ControllerFacts| c.robustness.iter().filter(|r| !r.1).map(|r| r.0.clone()).collect::<Vec<_>>();
            for c in [a, b] {
                let fl = failed(c);
                if !c.robustness.is_empty() {
                    let _ = write!(
                        s,
                        "**Robustness ({}):** {}",
                        c.label,
                        if fl.is_empty() {
                            "survives every perturbation run".to_string()
                        } else {
                            format!("fails {}", fl.join(", "))
                        }
                    );
                    s += if c.success_rate == Some(0.0) {
                        " — it fails the unperturbed-model starts too, so these runs show no robustness margin to lose. "
                    } else {
                        ". "
                    };
                }
            }
            if let (Some(qa), Some(qb), Some(ra), Some(rb)) =
                (a.basin_fraction_quarter, b.basin_fraction_quarter, a.basin_fraction_region, b.basin_fraction_region)
            {
                let most = if ra.max(rb) < 0.5 {
                    "neither holds most of the course region"
                } else {
                    "the course region is largely held"
                };
                let _ = write!(
                    s,
                    "**Basins** (same samples and settings for both stabilizers): with |u| ≤ 5 N·m {most} ({:.1} % and {:.1} % of it); in the quarter-size region {} captures {:.1} % and {} {:.1} %, which is why both switches wait for a small V = eᵀSe.",
                    100.0 * ra,
                    100.0 * rb,
                    a.label,
                    100.0 * qa,
                    b.label,
                    100.0 * qb
                );
            }
            s += "\n";
        }
        s += "\n**What each needed to be built:**\n\n";
        for c in &f.controllers {
            let _ = writeln!(s, "- {}: {}.", c.label, c.build.join("; "));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorded::HybridSample;

    fn series(u: &[f64], modes: &[&str]) -> RunSeries {
        let t: Vec<f64> = (0..u.len()).map(|k| 0.05 * k as f64).collect();
        RunSeries {
            path: "x.mcap".into(),
            label: "x".into(),
            x: vec![acrobot_sim::State::zeros(); u.len()],
            u_applied: u.to_vec(),
            t0: 0.0,
            effort_cmd: vec![],
            status: vec![],
            hybrid: modes
                .iter()
                .enumerate()
                .map(|(k, m)| HybridSample {
                    t: t[k],
                    mode: m.to_string(),
                    active_candidate: String::new(),
                    switch_count: 0,
                    fallback: false,
                })
                .collect(),
            sim_status: vec![],
            params: acrobot_sim::AcrobotParams::default(),
            metadata: Default::default(),
            counts: Default::default(),
            t,
        }
    }

    #[test]
    fn smoothness_by_hand() {
        // Δu = 1, 0, −3 (switch here, t = 0.15), 0.5, NaN step skipped.
        let s = smoothness(&series(
            &[0.0, 1.0, 1.0, -2.0, -1.5, f64::NAN],
            &["swingup", "swingup", "swingup", "stabilize", "stabilize", "stabilize"],
        ));
        assert!((s.max_du - 3.0).abs() < 1e-12 && (s.max_du_t - 0.15).abs() < 1e-12);
        assert!((s.total_variation - 4.5).abs() < 1e-12);
        assert!(s.switch_t.is_some_and(|t| (t - 0.15).abs() < 1e-12));
        assert_eq!(s.switch_du, Some(3.0));
        assert_eq!(s.p95_du, 3.0);
    }

    #[test]
    fn no_switch_no_jump() {
        let s = smoothness(&series(&[0.0, 0.5], &["swingup", "swingup"]));
        assert_eq!(s.switch_t, None);
        assert_eq!(s.switch_du, None);
        assert_eq!(s.max_du, 0.5);
    }

    #[test]
    fn discussion_states_numbers_and_ratios() {
        let m = |label: &str, reach: Option<f64>, e: f64, ok: bool| RunMetrics {
            label: label.into(),
            file: String::new(),
            samples: 10,
            duration_s: 20.0,
            success: ok,
            failure: None,
            stayed_from_s: reach,
            time_to_reach_s: reach,
            time_to_settle_s: None,
            longest_upright_s: if ok { 15.0 } else { 1.0 },
            int_u2: e,
            peak_abs_u: 5.0,
            tip_height: crate::recorded::TipStats { min: -2.0, max: 2.0, mean: 0.0, final_value: 2.0 },
            mode_switches: 1,
            solve_time: Default::default(),
            fallback_steps: Default::default(),
            switcher_fallbacks: 0,
            timing: None,
        };
        let runs = [m("mb", Some(4.0), 50.0, true), m("rl", Some(5.0), 100.0, false)];
        let sm = [
            Smoothness { total_variation: 10.0, ..Default::default() },
            Smoothness { total_variation: 30.0, ..Default::default() },
        ];
        let facts = StudyFacts {
            starts: 20,
            seed: 3,
            perturbation: 0.05,
            controllers: vec![
                ControllerFacts {
                    label: "mb".into(),
                    success_rate: Some(1.0),
                    robustness: vec![("noise".into(), true), ("m2".into(), false)],
                    ..Default::default()
                },
                ControllerFacts {
                    label: "rl".into(),
                    success_rate: Some(0.25),
                    robustness: vec![("noise".into(), true), ("m2".into(), true)],
                    ..Default::default()
                },
            ],
        };
        let d = discussion(&runs, &sm, Some(&facts));
        assert!(d.contains("mb enters the region 1.00 s earlier"), "{d}");
        assert!(d.contains("rl uses 2.00× the ∫u² dt"), "{d}");
        assert!(d.contains("varies 3.00× as much"), "{d}");
        assert!(d.contains("mb succeeds in 100 % of the starts, rl in 25 %"), "{d}");
        assert!(d.contains("fails m2") && d.contains("survives every perturbation run"), "{d}");
        assert!(d.contains("On 20 seeded starts"), "{d}");
    }
}
