//! Options every subcommand shares and the JSON/figure output conventions.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

#[derive(Args, Debug, Clone)]
pub struct Common {
    /// Print one JSON object on stdout (and nothing else there).
    #[arg(long, global = true)]
    pub json: bool,
    /// Folder for figures and other outputs.
    #[arg(long, global = true, default_value = "out")]
    pub out: PathBuf,
}

impl Common {
    /// Create the output folder and return it.
    pub fn out_dir(&self) -> anyhow::Result<&Path> {
        std::fs::create_dir_all(&self.out).with_context(|| format!("cannot create output folder {}", self.out.display()))?;
        Ok(&self.out)
    }

    /// With `--json`, print the value as one line; otherwise print `human`.
    pub fn emit(&self, value: &serde_json::Value, human: impl FnOnce() -> String) {
        if self.json {
            println!("{}", serde_json::to_string(value).expect("JSON value serializes"));
        } else {
            println!("{}", human());
        }
    }

    /// Progress and file notes go to stderr so stdout stays one JSON object.
    pub fn note(&self, msg: impl AsRef<str>) {
        eprintln!("{}", msg.as_ref());
    }
}
