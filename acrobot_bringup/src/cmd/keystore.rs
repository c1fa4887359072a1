//! `acrobot keystore init DIR` and `acrobot keystore enclave DIR [NAME...] --scenario S`: an
//! SROS2-layout DDS Security keystore (see `acrobot_ros::keystore`): the CA and the signed
//! governance, then one enclave per node with permissions derived from the scenario's graph
//! (`acrobot_ros::launch::node_endpoints`). No NAME: every node of the scenario.
//! `acrobot run SCENARIO --secure DIR` then runs each node with its enclave `/<name>`.
//!
//! Keystores hold private keys: keep them out of the repository (`.gitignore` has `keystore*/`
//! and `*.key.pem`) and out of run folders.

use std::path::PathBuf;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub action: Action,
}

#[derive(clap::Subcommand, Debug)]
pub enum Action {
    /// Create the keystore: CA (identity = permissions CA, as SROS2), signed governance.
    Init {
        dir: PathBuf,
        /// Validity of the CA [days].
        #[arg(long, default_value_t = 3650)]
        valid_days: u32,
    },
    /// Create (or replace) enclaves for nodes of a scenario.
    Enclave {
        dir: PathBuf,
        /// Node names (default: every node of the scenario).
        names: Vec<String>,
        /// Scenario file or name whose graph gives the permissions.
        #[arg(long)]
        scenario: String,
        /// Certificate and grant start, in days from now (negative: in the past).
        #[arg(long, default_value_t = -1, allow_hyphen_values = true)]
        valid_from_days: i64,
        /// Certificate and grant lifetime [days].
        #[arg(long, default_value_t = 3650)]
        valid_days: u32,
    },
}

#[cfg(feature = "security")]
pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    use acrobot_ros::keystore::{create_enclave, init, Validity};
    use acrobot_ros::launch::{node_endpoints, Scenario};
    use anyhow::Context;
    match &args.action {
        Action::Init { dir, valid_days } => {
            let files = init(dir, Validity { from_days: -1, days: *valid_days })?;
            let v = serde_json::json!({"keystore": dir, "files": files});
            common.emit(&v, || format!("keystore {} created (CA, governance)", dir.display()));
        }
        Action::Enclave { dir, names, scenario, valid_from_days, valid_days } => {
            let file = super::run::scenario_path(scenario);
            let sc = Scenario::load(&file).with_context(|| format!("scenario {}", file.display()))?;
            let eps = node_endpoints(&sc);
            let wanted: Vec<String> =
                if names.is_empty() { eps.iter().map(|e| e.name.clone()).collect() } else { names.clone() };
            let mut made = Vec::new();
            for n in &wanted {
                let ep = eps.iter().find(|e| &e.name == n).with_context(|| {
                    format!(
                        "node `{n}` is not in scenario {} (nodes: {})",
                        sc.name,
                        eps.iter().map(|e| e.name.as_str()).collect::<Vec<_>>().join(", ")
                    )
                })?;
                let d = create_enclave(dir, ep, Validity { from_days: *valid_from_days, days: *valid_days })?;
                let (publish, subscribe) = acrobot_ros::keystore::dds_grants(ep)?;
                made.push(serde_json::json!({"enclave": format!("/{n}"), "dir": d, "publish": publish, "subscribe": subscribe}));
            }
            let v = serde_json::json!({"keystore": dir, "scenario": sc.name, "enclaves": made});
            common.emit(&v, || {
                made.iter()
                    .map(|m| {
                        format!("enclave {} publish {} subscribe {}\n", m["enclave"], m["publish"], m["subscribe"])
                    })
                    .collect()
            });
        }
    }
    Ok(())
}

#[cfg(not(feature = "security"))]
pub fn run(_args: &Args, _common: &Common) -> anyhow::Result<()> {
    anyhow::bail!("this acrobot was built without the `security` feature (cargo build --release -p acrobot_bringup --features security)")
}
