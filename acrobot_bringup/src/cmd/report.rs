//! `acrobot report --out DIR [--bags A.mcap B.mcap ...] [--no-ocp]`: the course's completed
//! notebook as one Markdown report (`DIR/report.md`, figures in `DIR/figures/`), every number
//! computed while it is generated (see `bags::report`). Task 6 needs at least two recorded bags.

use std::path::PathBuf;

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
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let out = common.out_dir()?.to_path_buf();
    let opts = bags::report::ReportOptions { out_dir: out, bags: args.bags.clone(), ocp: !args.no_ocp, ..Default::default() };
    let rep = bags::report::generate(&opts)?;
    common.note(format!("wrote {} ({} figures; sections: {})", rep.markdown.display(), rep.figures.len(), rep.sections.join(", ")));
    let v = json!({"report": rep.markdown, "figures": rep.figures, "sections": rep.sections, "numbers": rep.numbers});
    common.emit(&v, || format!("{}", rep.markdown.display()));
    Ok(())
}
