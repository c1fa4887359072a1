//! `acrobot bag recover|animate|info`: work on one recorded bag.
//!
//! * `recover FILE [-o OUT]`: after a killed recording, rewrite every complete
//!   chunk into a finished file (default `<stem>.recovered.mcap` beside it).
//! * `animate FILE --out run.gif`: GIF of the run (with `--out DIR`, the GIF is
//!   `DIR/<stem>.gif`).
//! * `info FILE`: message counts per topic, time span, metadata records, metrics.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::json;

use bags::reader::ReadRun;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: BagCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum BagCommand {
    /// Rewrite every complete chunk of a killed recording into a readable file.
    Recover {
        /// The damaged `.mcap`.
        file: PathBuf,
        /// Output file (default: `<stem>.recovered.mcap` next to the input).
        #[arg(short = 'o', long = "output")]
        output: Option<PathBuf>,
    },
    /// GIF animation of a recorded run (`--out run.gif`, or `--out DIR`).
    Animate {
        /// A `.mcap` file or bag directory.
        file: PathBuf,
    },
    /// Counts, time span, metadata and metrics of a bag.
    Info {
        /// A `.mcap` file or bag directory.
        file: PathBuf,
    },
}

fn gif_path(common: &Common, file: &Path) -> anyhow::Result<PathBuf> {
    if common.out.extension().is_some_and(|e| e == "gif") {
        if let Some(parent) = common.out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
        }
        return Ok(common.out.clone());
    }
    let stem = file.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "run".into());
    Ok(common.out_dir()?.join(format!("{stem}.gif")))
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    match &args.command {
        BagCommand::Recover { file, output } => {
            let out = output.clone().unwrap_or_else(|| bags::recover::default_output(file));
            let rep = bags::recover::recover(file, &out)?;
            common.note(format!(
                "recovered {} messages from {} complete chunks into {}{}",
                rep.messages,
                rep.chunks,
                rep.output.display(),
                rep.stop_offset.map_or(String::new(), |o| format!(
                    " (input unreadable from byte {o}: {})",
                    rep.stop_reason.clone().unwrap_or_default()
                ))
            ));
            let v = serde_json::to_value(&rep)?;
            common.emit(&v, || format!("{}", rep.output.display()));
        }
        BagCommand::Animate { file } => {
            let run = bags::reader::RunSeries::read(file)?;
            let gif = gif_path(common, file)?;
            bags::animate::animate(&run, &gif)?;
            common.note(format!("wrote {}", gif.display()));
            common.emit(&json!({"gif": gif, "samples": run.t.len()}), || format!("{}", gif.display()));
        }
        BagCommand::Info { file } => {
            let run = bags::reader::RunSeries::read(file)?;
            let metrics = bags::metrics::compute(&run, &bags::metrics::MetricsSettings::default()).ok();
            let v = json!({
                "file": run.path,
                "label": run.label,
                "counts": run.counts,
                "duration_s": run.t.last().copied().unwrap_or(0.0),
                "metadata": run.metadata,
                "metrics": metrics,
            });
            common.emit(&v, || serde_json::to_string_pretty(&v).unwrap_or_default());
        }
    }
    Ok(())
}
