//! `acrobot report --out DIR [--bags A.mcap B.mcap ...] [--no-ocp]`: the course's completed
//! notebook as one Markdown report (`DIR/report.md`, figures in `DIR/figures/`), every number
//! computed while it is generated (see `bags::report`). Tasks 3.2 and 4 (MPC tracking of the
//! swing-up reference and the hybrid MPC → LQR controller) are run here with the `acrobot
//! hybrid` implementation and its defaults; Task 5 evaluates the shipped policies with
//! `acrobot_rl::evaluate`; Task 6 needs at least two recorded bags.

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
    /// Skip the RL evaluation (Task 5).
    #[arg(long)]
    pub no_rl: bool,
    /// Episodes per shipped policy in Task 5.
    #[arg(long, default_value_t = 100)]
    pub rl_episodes: usize,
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

/// Task 5: the shipped policies evaluated now (deterministic, episodes reset with seeds 1000…).
fn rl_section(episodes: usize) -> anyhow::Result<bags::report::ExtraSection> {
    let mut md = String::new();
    writeln!(md, "## Task 5 — reinforcement learning (the shipped PPO policies, evaluated now)\n")?;
    writeln!(md, "Each policy in `policies/<task>/` is loaded (safetensors + JSON sidecar) and run deterministically for {episodes} episodes, episode i reset with seed 1000 + i, in its own task stack (plant, period, torque limit, reward, time limit).\n")?;
    writeln!(md, "| task | what | mean return ± std | success rate | mean episode length [steps] |\n|---|---|---|---|---|")?;
    let mut nums = serde_json::Map::new();
    for (task, what) in [
        ("acrobot-v1", "Task 5.1: Gymnasium Acrobot-v1 (discrete torque {−1, 0, 1})"),
        ("ocp-1.5", "Task 5.2: ±5 N·m, OCP-like reward, success height 1.5 m"),
        ("ocp-1.7", "Task 5.2: success height 1.7 m"),
        ("ocp-1.85", "Task 5.2: success height 1.85 m"),
        ("swingup", "Task 5.3: ±5 N·m swing-up reward, ends at h ≥ 1.8 m"),
    ] {
        let dir = super::rl::shipped_policy_dir(task);
        let (policy, _) = acrobot_rl::Policy::load(&dir).map_err(|e| anyhow::anyhow!("policy {}: {e}", dir.display()))?;
        let r = acrobot_rl::evaluate(&policy, episodes, 1000, true)?;
        writeln!(md, "| `{task}` | {what} | {:.1} ± {:.1} | {:.0} % | {:.1} |", r.mean_reward, r.std_reward, 100.0 * r.success_rate, r.mean_length)?;
        nums.insert(task.into(), json!({"mean_reward": r.mean_reward, "std_reward": r.std_reward, "success_rate": r.success_rate, "mean_length": r.mean_length, "episodes": r.episodes}));
    }
    writeln!(md)?;
    Ok(bags::report::ExtraSection { name: "Task 5".into(), markdown: md, figures: vec![], numbers: serde_json::Value::Object(nums) })
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let out = common.out_dir()?.to_path_buf();
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir)?;
    let mut extra = Vec::new();
    if !args.no_hybrid {
        extra.push(hybrid_section(&fig_dir)?);
    }
    if !args.no_rl {
        extra.push(rl_section(args.rl_episodes)?);
    }
    let opts = bags::report::ReportOptions { out_dir: out, bags: args.bags.clone(), ocp: !args.no_ocp, extra, ..Default::default() };
    let rep = bags::report::generate(&opts)?;
    common.note(format!("wrote {} ({} figures; sections: {})", rep.markdown.display(), rep.figures.len(), rep.sections.join(", ")));
    let v = json!({"report": rep.markdown, "figures": rep.figures, "sections": rep.sections, "numbers": rep.numbers});
    common.emit(&v, || format!("{}", rep.markdown.display()));
    Ok(())
}
