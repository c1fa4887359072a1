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
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("cannot create output folder {}", self.out.display()))?;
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

/// Parse "a,b,c,d" into a state; every entry must be a finite number.
pub fn parse_state(s: &str) -> anyhow::Result<acrobot_sim::State> {
    let v = parse_list(s, "state")?;
    anyhow::ensure!(v.len() == 4, "a state needs 4 comma-separated numbers θ1,θ2,ω1,ω2; got {} in `{s}`", v.len());
    Ok(acrobot_sim::State::new(v[0], v[1], v[2], v[3]))
}

/// Parse a comma-separated list of finite numbers (`what` names it in errors).
pub fn parse_list(s: &str, what: &str) -> anyhow::Result<Vec<f64>> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            let v: f64 = p.parse().map_err(|_| anyhow::anyhow!("{what}: `{p}` is not a number"))?;
            anyhow::ensure!(v.is_finite(), "{what}: `{p}` is not finite");
            Ok(v)
        })
        .collect()
}
