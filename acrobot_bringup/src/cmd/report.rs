//! `acrobot report --out DIR [--bags A.mcap B.mcap ...] [--no-ocp] [--starts N --seed S]`: the
//! course's completed notebook as one Markdown report (`DIR/report.md`, figures in
//! `DIR/figures/`), every number computed while it is generated, in process, by `acrobot_study::report`
//! (Tasks 1–6 and the robustness section; see there). This command reads the bags and prints.
//!
//! Task 6 needs at least two recorded bags. `--sweep DIR` (an `acrobot sweep` result) fills the
//! "Two hosts" section's table and plot; without it the section has the LQR delay margin and says
//! how to make a sweep.

use std::path::PathBuf;

use acrobot_study::report::{generate, ReportOptions, StudyOptions};
use bags::reader::ReadRun;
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
    /// Seeded perturbed starts for the model-based vs RL hybrid success rates (Task 5.4).
    #[arg(long, default_value_t = StudyOptions::default().starts)]
    pub starts: usize,
    /// Seed of those starts (`acrobot hybrid --starts N --seed S`).
    #[arg(long, default_value_t = StudyOptions::default().seed)]
    pub seed: u64,
    /// Skip the robustness protocol section (it takes about a minute for the MPC hybrid).
    #[arg(long)]
    pub no_robustness: bool,
    /// A two-host sweep result for the "Two hosts" section (`acrobot sweep --out DIR`: DIR or DIR/sweep.json).
    #[arg(long, value_name = "SWEEP_JSON")]
    pub sweep: Option<PathBuf>,
    /// Leave out the "Two hosts" section.
    #[arg(long)]
    pub no_two_hosts: bool,
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let runs = args.bags.iter().map(|b| bags::reader::RunSeries::read(b)).collect::<Result<Vec<_>, _>>()?;
    let study = StudyOptions {
        hybrid: !args.no_hybrid,
        rl: !args.no_rl,
        rl_episodes: args.rl_episodes,
        starts: args.starts,
        seed: args.seed,
        robustness: !args.no_robustness,
        ..Default::default()
    };
    let opts = ReportOptions {
        out_dir: common.out_dir()?.to_path_buf(),
        runs,
        study: Some(study),
        ocp: !args.no_ocp,
        generated_at: bags::writer::utc_stamp(bags::writer::now_ns()),
        two_hosts: !args.no_two_hosts,
        sweep: args.sweep.clone(),
        ..Default::default()
    };
    let rep = generate(&opts)?;
    common.note(format!(
        "wrote {} ({} figures; sections: {})",
        rep.markdown.display(),
        rep.figures.len(),
        rep.sections.join(", ")
    ));
    let v = json!({"report": rep.markdown, "figures": rep.figures, "sections": rep.sections, "numbers": rep.numbers});
    common.emit(&v, || format!("{}", rep.markdown.display()));
    Ok(())
}
