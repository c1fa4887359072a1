//! `acrobot compare A.mcap B.mcap [...] --out DIR [--json]`: the course's Task 6
//! comparison from recorded bags — (1) control inputs, (2) θ1(t) and θ2(t),
//! (3) tip height with the upright reference, each overlaid for every run, and
//! the metrics table (`metrics.md`, `metrics.csv`; with `--json` one object
//! with a `runs` array of the metrics).

use std::path::PathBuf;

use bags::reader::ReadRun;
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Bags to compare (`.mcap` files or bag directories).
    #[arg(required = true, num_args = 1..)]
    pub bags: Vec<PathBuf>,
    /// Write PNG figures instead of SVG.
    #[arg(long)]
    pub png: bool,
    /// Required uninterrupted stay in the upright region for success [s].
    #[arg(long, default_value_t = 10.0)]
    pub hold: f64,
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let runs = args.bags.iter().map(|b| bags::reader::RunSeries::read(b)).collect::<Result<Vec<_>, _>>()?;
    let mut settings = bags::metrics::MetricsSettings::default();
    settings.criterion.hold_s = args.hold;
    let out = common.out_dir()?;
    let res = acrobot_study::report::compare::compare(&runs, out, &settings, if args.png { "png" } else { "svg" })?;
    for f in res.figures.iter().chain([&res.table_md, &res.table_csv]) {
        common.note(format!("wrote {}", f.display()));
    }
    let v = json!({
        "runs": res.runs,
        "figures": res.figures,
        "table_md": res.table_md,
        "table_csv": res.table_csv,
        "elapsed_s": started.elapsed().as_secs_f64(),
    });
    common.emit(&v, || acrobot_study::report::compare::table_markdown(&res.runs));
    Ok(())
}
