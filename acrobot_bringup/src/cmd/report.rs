//! `acrobot report --out DIR [--bags A.mcap B.mcap ...] [--no-ocp]`: the course's completed
//! notebook as one Markdown report (`DIR/report.md`, figures in `DIR/figures/`), every number
//! computed while it is generated (see `bags::report`). Tasks 3.2 and 4 (MPC tracking of the
//! swing-up reference and the hybrid MPC → LQR controller) are run here with the `acrobot
//! hybrid` implementation and its defaults; Task 6 needs at least two recorded bags.

use std::fmt::Write as _;
use std::path::PathBuf;

use acrobot_viz::{HLine, Panel, Series};
use clap::Parser;
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Recorded runs for the Task 6 comparison (model-based and RL bags).
    #[arg(long, num_args = 1..)]
    pub bags: Vec<PathBuf>,
    /// Skip the swing-up trajectory optimization (Task 3.1).
    #[arg(long)]
    pub no_ocp: bool,
    /// Skip the MPC / hybrid section (Tasks 3.2 and 4).
    #[arg(long)]
    pub no_hybrid: bool,
}

/// `acrobot hybrid`'s arguments with their defaults.
#[derive(Parser, Debug)]
struct HybridDefaults {
    #[command(flatten)]
    args: super::hybrid::Args,
}

fn hybrid_section(fig_dir: &std::path::Path) -> anyhow::Result<bags::report::ExtraSection> {
    let h = HybridDefaults::try_parse_from(["hybrid", "--no-gif", "--no-robustness"])?.args;
    let d = super::hybrid::design(&h)?;
    let p = *d.reference.params();
    let r = super::hybrid::run_once(&h, &d, p, acrobot_sim::model::hanging_down(), None)?;
    let v = &r.value;
    let t = &r.traj.t;
    let fig = fig_dir.join("task4_hybrid.svg");
    let switch = v["switch_time_s"].as_f64();
    let mut angles = Panel::new("Angles", "t [s]", "rad")
        .with(Series::line("θ1", t.clone(), r.traj.x.iter().map(|x| x[0]).collect()))
        .with(Series::line("θ2", t.clone(), r.traj.x.iter().map(|x| x[1]).collect()))
        .hline(HLine::new(std::f64::consts::PI, "π"));
    let mut u = Panel::new("Torque (|u| ≤ u_max)", "t [s]", "u [N m]").with(Series::line("u", t[..r.traj.u.len()].to_vec(), r.traj.u.clone()));
    if let Some(ts) = switch {
        let shade = acrobot_viz::Shade { x0: ts, x1: *t.last().unwrap_or(&ts), label: "LQR (stabilize)".into(), color: (200, 230, 200) };
        angles = angles.shade(shade.clone());
        u = u.shade(shade);
    }
    acrobot_viz::save_panels(&fig, "Tasks 3.2 and 4: MPC swing-up tracking, then LQR", &[angles, u], 1)?;
    let f = |k: &str| v[k].as_f64().map_or("—".to_string(), |x| format!("{x:.3}"));
    let mut md = String::new();
    writeln!(md, "## Tasks 3.2 and 4 — MPC tracking of the swing-up and the hybrid controller\n")?;
    writeln!(
        md,
        "From hanging down, the LTV-MPC tracks the swing-up reference (`{}`, period {} s, |u| ≤ {} N·m) until the state enters the \
         saturated LQR's estimated basin {{x : (x − x*)ᵀ S (x − x*) ≤ {:.2}}} (the switching level, from {} sampled starts: {:.1} % of the course's \
         upright region and {:.1} % of a quarter-size region are captured), then the LQR (Q = diag({}), R = {}) holds the upright.\n",
        h.mpc.trajectory.display(),
        h.mpc.period,
        h.mpc.u_max,
        d.basin.level,
        h.basin_samples,
        100.0 * d.basin.fraction_region,
        100.0 * d.basin.fraction_quarter,
        h.lqr_q,
        h.lqr_r
    )?;
    writeln!(
        md,
        "| success | region reached [s] | switch [s] | settled [s] | held upright after the switch [s] | ∫u² dt | max \\|u\\| | \\|Δu\\| at the switch | MPC solve median / p99 / max [ms] |\n|---|---|---|---|---|---|---|---|---|\n| {} | {} | {} | {} | {} | {} | {} | {} | {:.3} / {:.3} / {:.3} |\n",
        if r.success { "yes" } else { "no" },
        f("region_reached_s"),
        f("switch_time_s"),
        f("settle_time_s"),
        f("upright_hold_s"),
        f("energy"),
        f("max_abs_u"),
        f("switch_du"),
        v["solve_time_s"]["median"].as_f64().unwrap_or(f64::NAN) * 1e3,
        v["solve_time_s"]["p99"].as_f64().unwrap_or(f64::NAN) * 1e3,
        v["solve_time_s"]["max"].as_f64().unwrap_or(f64::NAN) * 1e3,
    )?;
    writeln!(md, "![Hybrid run](figures/task4_hybrid.svg)\n")?;
    Ok(bags::report::ExtraSection { name: "Tasks 3.2 and 4".into(), markdown: md, figures: vec![fig], numbers: v.clone() })
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let out = common.out_dir()?.to_path_buf();
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir)?;
    let mut extra = Vec::new();
    if !args.no_hybrid {
        extra.push(hybrid_section(&fig_dir)?);
    }
    let opts = bags::report::ReportOptions { out_dir: out, bags: args.bags.clone(), ocp: !args.no_ocp, extra, ..Default::default() };
    let rep = bags::report::generate(&opts)?;
    common.note(format!("wrote {} ({} figures; sections: {})", rep.markdown.display(), rep.figures.len(), rep.sections.join(", ")));
    let v = json!({"report": rep.markdown, "figures": rep.figures, "sections": rep.sections, "numbers": rep.numbers});
    common.emit(&v, || format!("{}", rep.markdown.display()));
    Ok(())
}
