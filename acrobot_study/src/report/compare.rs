//! Task 6: comparison figures and the metrics table from several bags.
//!
//! For runs r = 1…R (each a [`RunSeries`]):
//! 1. `control_inputs`: u_r(t) overlaid, one legend entry per run;
//! 2. `angles`: θ1_r(t) (reference π) and θ2_r(t) (reference 0) overlaid;
//! 3. `tip_height`: y_tip,r(t) = −l1 cos θ1 − l2 cos(θ1 + θ2) with the upright
//!    reference line y = l1 + l2;
//!
//! plus the metrics table ([`crate::metrics`]) as Markdown and CSV.
//! Long series are thinned to at most [`MAX_POINTS`] points per curve (every
//! k-th sample) so figures stay fast to draw and small.

use std::path::{Path, PathBuf};

use acrobot_sim::model::tip_height;
use acrobot_viz::{HLine, Panel, Series};

use crate::error::{Result, StudyError};
use crate::recorded::{compute, MetricsSettings, RunMetrics, RunSeries};

/// Points per curve at most.
pub const MAX_POINTS: usize = 4000;

/// Files written by [`compare`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct CompareOutput {
    pub figures: Vec<PathBuf>,
    pub table_md: PathBuf,
    pub table_csv: PathBuf,
    pub runs: Vec<RunMetrics>,
}

fn thin(v: &[f64], step: usize) -> Vec<f64> {
    v.iter().step_by(step.max(1)).copied().collect()
}

fn fig_err(e: acrobot_viz::VizError) -> StudyError {
    StudyError::Figure(e.to_string())
}

/// Distinct legend labels (a `#k` suffix where labels repeat).
pub fn labels(runs: &[RunSeries]) -> Vec<String> {
    runs.iter()
        .enumerate()
        .map(|(i, r)| {
            let dup = runs.iter().filter(|o| o.label == r.label).count() > 1;
            if dup {
                format!("{} #{}", r.label, i + 1)
            } else {
                r.label.clone()
            }
        })
        .collect()
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.3}"))
}

/// The metrics table in Markdown.
pub fn table_markdown(m: &[RunMetrics]) -> String {
    let mut s = String::from(
        "| run | success | time to reach [s] | time to settle [s] | longest upright [s] | ∫u² dt [N²m²s] | peak \\|u\\| [N m] | tip min / mean / max / final [m] | mode switches | solve time mean / p95 / max [ms] |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in m {
        s += &format!(
            "| {} | {} | {} | {} | {:.2} | {:.3} | {:.3} | {:.2} / {:.2} / {:.2} / {:.2} | {} | {} |\n",
            r.label,
            if r.success { "yes" } else { "no" },
            fmt_opt(r.time_to_reach_s),
            fmt_opt(r.time_to_settle_s),
            r.longest_upright_s,
            r.int_u2,
            r.peak_abs_u,
            r.tip_height.min,
            r.tip_height.mean,
            r.tip_height.max,
            r.tip_height.final_value,
            r.mode_switches,
            if r.solve_time.count == 0 {
                "—".to_string()
            } else {
                format!(
                    "{:.3} / {:.3} / {:.3}",
                    r.solve_time.mean * 1e3,
                    r.solve_time.p95 * 1e3,
                    r.solve_time.max * 1e3
                )
            },
        );
    }
    s
}

/// The metrics table as CSV (empty cells for undefined values).
pub fn table_csv(m: &[RunMetrics]) -> String {
    let mut s = String::from("run,file,success,time_to_reach_s,time_to_settle_s,longest_upright_s,int_u2,peak_abs_u,tip_min,tip_mean,tip_max,tip_final,mode_switches,solve_count,solve_mean_s,solve_median_s,solve_p95_s,solve_max_s\n");
    let o = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    let q = |t: &str| {
        if t.contains(',') || t.contains('"') {
            format!("\"{}\"", t.replace('"', "\"\""))
        } else {
            t.to_string()
        }
    };
    for r in m {
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            q(&r.label),
            q(&r.file),
            r.success,
            o(r.time_to_reach_s),
            o(r.time_to_settle_s),
            r.longest_upright_s,
            r.int_u2,
            r.peak_abs_u,
            r.tip_height.min,
            r.tip_height.mean,
            r.tip_height.max,
            r.tip_height.final_value,
            r.mode_switches,
            r.solve_time.count,
            r.solve_time.mean,
            r.solve_time.median,
            r.solve_time.p95,
            r.solve_time.max
        );
    }
    s
}

/// Write the three figures (`ext` = `svg` or `png`) and the tables into `out`.
pub fn compare(runs: &[RunSeries], out: &Path, settings: &MetricsSettings, ext: &str) -> Result<CompareOutput> {
    if runs.is_empty() {
        return Err(StudyError::bad("bags", "compare needs at least one bag"));
    }
    if ext != "svg" && ext != "png" {
        return Err(StudyError::bad("format", format!("figure format `{ext}` (use svg or png)")));
    }
    std::fs::create_dir_all(out).map_err(|e| StudyError::io(out, e))?;
    let metrics = runs.iter().map(|r| compute(r, settings)).collect::<Result<Vec<_>>>()?;
    let names = labels(runs);
    let mut u_panel = Panel::new("Control input u(t)", "t [s]", "u [N m]");
    let mut th1 = Panel::new("θ1(t)", "t [s]", "θ1 [rad]").hline(HLine::new(std::f64::consts::PI, "upright θ1 = π"));
    let mut th2 = Panel::new("θ2(t)", "t [s]", "θ2 [rad]").hline(HLine::new(0.0, "upright θ2 = 0"));
    let l_up = runs[0].params.l1 + runs[0].params.l2;
    let mut tip =
        Panel::new("Tip height", "t [s]", "y tip [m]").hline(HLine::new(l_up, format!("upright {l_up:.2} m")));
    for (r, name) in runs.iter().zip(&names) {
        let step = r.t.len().div_ceil(MAX_POINTS).max(1);
        let t = thin(&r.t, step);
        u_panel = u_panel.with(Series::line(name.clone(), t.clone(), thin(&r.u_applied, step)));
        let a1: Vec<f64> = r.x.iter().map(|x| x[0]).collect();
        let a2: Vec<f64> = r.x.iter().map(|x| x[1]).collect();
        th1 = th1.with(Series::line(name.clone(), t.clone(), thin(&a1, step)));
        th2 = th2.with(Series::line(name.clone(), t.clone(), thin(&a2, step)));
        let y: Vec<f64> = r.x.iter().map(|x| tip_height(&r.params, x)).collect();
        tip = tip.with(Series::line(name.clone(), t, thin(&y, step)));
    }
    let f1 = out.join(format!("control_inputs.{ext}"));
    let f2 = out.join(format!("angles.{ext}"));
    let f3 = out.join(format!("tip_height.{ext}"));
    acrobot_viz::save_panels(&f1, "Task 6: control inputs", &[u_panel], 1).map_err(fig_err)?;
    acrobot_viz::save_panels(&f2, "Task 6: joint angles", &[th1, th2], 1).map_err(fig_err)?;
    acrobot_viz::save_panels(&f3, "Task 6: tip height", &[tip], 1).map_err(fig_err)?;
    let md = out.join("metrics.md");
    let csv = out.join("metrics.csv");
    std::fs::write(&md, table_markdown(&metrics)).map_err(|e| StudyError::io(&md, e))?;
    std::fs::write(&csv, table_csv(&metrics)).map_err(|e| StudyError::io(&csv, e))?;
    Ok(CompareOutput { figures: vec![f1, f2, f3], table_md: md, table_csv: csv, runs: metrics })
}
