//! The report's "Two hosts" section: the real-time two-host sweep (issue 16) from its result file
//! (`acrobot sweep --out DIR` → `DIR/sweep.json`, read by [`crate::sweep::read`]), beside the
//! upright LQR loop's delay margin computed here by [`acrobot_control::margins`].
//!
//! The sweep's numbers are measurements of DDS processes on two emulated hosts, so they come
//! from the file (the report says which file, its grid and its wall time); every other number of
//! the section (K, the crossover, the phase and delay margins, continuous and ZOH-sampled at the
//! hybrids' periods) is computed while the report is written. Without a sweep file the section
//! says how to make one.

use std::fmt::Write as _;
use std::path::Path;

use acrobot_control::margins::upright_lqr_margins;
use acrobot_sim::AcrobotParams;

use super::ExtraSection;
use crate::error::{Result, StudyError};
use crate::sweep::{plot, table_markdown, SweepResult};

/// The study's upright LQR weights (the hybrids' switcher and LQR candidate).
const Q: [f64; 4] = [10.0, 10.0, 1.0, 1.0];
const R: f64 = 1.0;
/// Control periods of the hybrids: MPC → LQR and TVLQR → LQR at 20 ms, the RL hybrid at 50 ms.
const PERIODS_S: [f64; 2] = [0.02, 0.05];

/// The section; `sweep` is the result and the file it was read from.
pub fn two_hosts_section(
    params: &AcrobotParams,
    sweep: Option<(&SweepResult, &Path)>,
    fig_dir: &Path,
) -> Result<ExtraSection> {
    let mut md = String::from("## Two hosts — real time over an emulated wire (delay, jitter, loss)\n\n");
    let mut numbers = serde_json::Map::new();
    let mut figures = Vec::new();
    writeln!(
        md,
        "The LQR loop broken at the plant input, L(s) = K (sI − A)⁻¹ B at upright (Q = diag{Q:?}, R = {R}): \
         its delay margin τ = PM / ω_c is the extra pure delay the linear loop tolerates \
         (`acrobot_control::margins`).\n"
    )?;
    md += "| loop | ω_c [rad/s] | phase margin [°] | delay margin [ms] |\n|---|---|---|---|\n";
    let mut margins = Vec::new();
    for period in PERIODS_S {
        let m = upright_lqr_margins(params, Q, R, period).map_err(|e| StudyError::design("lqr margins", e))?;
        if margins.is_empty() {
            if let Some(c) = m.continuous.binding {
                writeln!(
                    md,
                    "| continuous | {:.3} | {:.2} | {:.2} |",
                    c.omega_rad_s,
                    c.phase_margin_deg,
                    c.delay_margin_s * 1e3
                )?;
            }
        }
        if let Some(c) = m.sampled.binding {
            writeln!(
                md,
                "| ZOH, T = {} ms | {:.3} | {:.2} | {:.2} (the sampling uses {:.2}) |",
                period * 1e3,
                c.omega_rad_s,
                c.phase_margin_deg,
                c.delay_margin_s * 1e3,
                m.sampling_uses_s * 1e3
            )?;
        }
        margins.push(m);
    }
    md += "\nThe loop over two hosts carries the round trip state → effort (twice the one-way delay plus \
           the graph's own latency) on top of the sampling, so the linear prediction is that the balance \
           breaks once that round trip exceeds the sampled delay margin.\n\n";
    numbers
        .insert("lqr_margins".into(), serde_json::to_value(&margins).map_err(|e| StudyError::Figure(e.to_string()))?);
    match sweep {
        None => {
            md += "No sweep result was given. Make one (inside `scripts/netns-run`, real time, a few minutes) \
                   and pass it to the report:\n\n```\nscripts/netns-run acrobot sweep --out out/sweep\n\
                   acrobot report --sweep out/sweep/sweep.json\n```\n";
        }
        Some((r, file)) => {
            writeln!(
                md,
                "Sweep `{}`: scenarios {}, grid `{:?}`, {} run(s) per cell of {} s, jitter {} % of the delay, \
                 {} run(s) at a time{}, {:.0} s of wall time (load average {} → {}). Success is the study's \
                 definition on each run's bag; ∫u² dt is the mean over the successful runs; the latency \
                 (state stamp → the answer's arrival at the simulator) is pooled over the cell's runs.\n",
                file.display(),
                r.spec.scenarios.join(", "),
                r.spec.grid,
                r.spec.runs,
                r.spec.duration_s,
                r.spec.jitter_pct,
                r.jobs,
                r.spec.rt_priority.map_or(String::new(), |p| format!(" (every node at SCHED_FIFO priority {p})")),
                r.wall_s,
                r.load_before.map_or("?".into(), |l| format!("{l:.2}")),
                r.load_after.map_or("?".into(), |l| format!("{l:.2}")),
            )?;
            md += &table_markdown(r);
            let svg = plot(r, &fig_dir.join("two_hosts_sweep.svg"))?;
            md += "\n![two-host sweep](figures/two_hosts_sweep.svg)\n";
            figures.push(svg);
            numbers.insert("sweep_file".into(), file.display().to_string().into());
            numbers.insert(
                "cells".into(),
                serde_json::to_value(
                    r.cells
                        .iter()
                        .map(|c| {
                            serde_json::json!({"scenario": c.scenario, "delay_ms": c.delay_ms, "loss_pct": c.loss_pct,
                                "success_rate": c.success_rate, "int_u2_mean": c.int_u2_mean,
                                "latency_median_ms": c.latency_median_ms, "latency_p99_ms": c.latency_p99_ms})
                        })
                        .collect::<Vec<_>>(),
                )
                .map_err(|e| StudyError::Figure(e.to_string()))?,
            );
        }
    }
    Ok(ExtraSection { name: "Two hosts".into(), markdown: md, figures, numbers: serde_json::Value::Object(numbers) })
}
