//! `acrobot run SCENARIO [--duration S] [--out DIR] [--secure KEYSTORE]`: launch a scenario's nodes
//! as separate processes (`acrobot node <kind>`), run, stop them cleanly and
//! report every node's exit status (see `acrobot_ros::launch`). Exits non-zero
//! when any node failed. `--secure KEYSTORE` runs every node with DDS Security, node `n` with
//! enclave `/<n>` of the keystore (`acrobot keystore`), `ROS_SECURITY_STRATEGY=Enforce`.
//! `--foxglove [--foxglove-port P]` adds a node of kind `foxglove` (`acrobot_foxglove`): the run
//! served live to Foxglove on `ws://127.0.0.1:P` (default 8765). Not with `--secure`: the Foxglove
//! WebSocket protocol has no authentication, so it would hand the secured graph's data to any
//! local process.
//! `--two-hosts [--delay-ms D] [--jitter-pct J] [--loss-pct P] [--wire-seed S]` runs the nodes on
//! two hosts joined by an emulated wire (see [`crate::two_hosts`]); the JSON adds the recorded
//! run's success by the study's definition and the wire's statistics.

use std::path::PathBuf;

use acrobot_ros::launch::{launch_secured, LaunchOptions, NodeSpec, SecureLaunch};
use acrobot_ros::nodes::NodeKind;
use anyhow::Context;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario file, or a name from acrobot_bringup/scenarios/ (e.g. `lqr_balance`).
    pub scenario: String,
    /// Override the scenario's simulated duration [s].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Run secured (DDS Security) with the enclaves of this SROS2 keystore.
    #[arg(long, value_name = "KEYSTORE")]
    pub secure: Option<PathBuf>,
    /// Serve the run live to Foxglove (WebSocket server on 127.0.0.1).
    #[arg(long)]
    pub foxglove: bool,
    /// Port of the Foxglove server (on 127.0.0.1; 0 = any free port).
    #[arg(long, value_name = "P", default_value_t = acrobot_foxglove::DEFAULT_PORT, requires = "foxglove")]
    pub foxglove_port: u16,
    #[command(flatten)]
    pub wire: TwoHostArgs,
}

/// `--two-hosts` and the wire's impairments (`acrobot_wire`).
#[derive(clap::Args, Debug)]
pub struct TwoHostArgs {
    /// Run on two hosts ("plant": simulator, recorder; "brain": controllers, switcher; or the
    /// scenario's `[placement]`) in network namespaces joined by an emulated wire.
    #[arg(long)]
    pub two_hosts: bool,
    /// One-way delay of the wire [ms].
    #[arg(long, value_name = "D", default_value_t = 0.0, requires = "two_hosts", allow_hyphen_values = true)]
    pub delay_ms: f64,
    /// Jitter: uniform on D ± J, J = this percentage of D (FIFO kept, no reordering).
    #[arg(long, value_name = "J", default_value_t = 10.0, requires = "two_hosts", allow_hyphen_values = true)]
    pub jitter_pct: f64,
    /// Frame loss probability [%] (Bernoulli, each direction).
    #[arg(long, value_name = "P", default_value_t = 0.0, requires = "two_hosts", allow_hyphen_values = true)]
    pub loss_pct: f64,
    /// Seed of the wire's loss and jitter draws.
    #[arg(long, value_name = "S", default_value_t = 0, requires = "two_hosts")]
    pub wire_seed: u64,
}

/// The `foxglove` node of `acrobot run --foxglove`.
pub fn foxglove_node(port: u16) -> NodeSpec {
    NodeSpec::new("foxglove", NodeKind::Foxglove).set("port", i64::from(port))
}

/// Resolve a scenario name to a file.
pub fn scenario_path(s: &str) -> PathBuf {
    let p = PathBuf::from(s);
    if p.exists() {
        return p;
    }
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{s}.toml"));
    if here.exists() {
        return here;
    }
    PathBuf::from("acrobot_bringup/scenarios").join(format!("{s}.toml"))
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let file = scenario_path(&args.scenario);
    let exe = std::env::current_exe().context("cannot locate the acrobot executable")?;
    // The global `--out DIR` names the run folder (runs go to DIR/<scenario>_<time>/); left at
    // its default (`out`) the scenario's own `out` (normally `bags`) is used.
    let out = if common.out == std::path::Path::new("out") { None } else { Some(common.out.clone()) };
    let sec = args.secure.as_ref().map(|k| SecureLaunch { keystore: k.clone(), strategy: "Enforce".into() });
    if args.foxglove && sec.is_some() {
        return Err(acrobot_study::StudyError::BadField {
            field: "--foxglove".into(),
            reason: "not with --secure: the Foxglove WebSocket server has no authentication and would serve the \
                     secured graph's data to any local process"
                .into(),
        }
        .into());
    }
    if args.wire.two_hosts {
        return run_two_hosts(args, common, &file, exe, out, sec);
    }
    let extra_nodes = if args.foxglove { vec![foxglove_node(args.foxglove_port)] } else { Vec::new() };
    let opts = LaunchOptions { exe, duration: args.duration, out, extra_nodes, ..Default::default() };
    let report = launch_secured(&file, &opts, sec.as_ref()).with_context(|| format!("scenario {}", file.display()))?;
    let value = serde_json::to_value(&report)?;
    common.emit(&value, || {
        let mut s = format!(
            "scenario {} → {} ({:.2} s wall): {}\n",
            report.scenario,
            report.run_dir,
            report.wall_s,
            if report.ok { "ok" } else { "FAILED" }
        );
        for n in &report.nodes {
            s.push_str(&format!("  {:<18} {:<10} {}\n", n.name, n.kind, n.problem.as_deref().unwrap_or("ok")));
        }
        s
    });
    if !report.ok {
        anyhow::bail!(
            "scenario {} failed: {}",
            report.scenario,
            report
                .nodes
                .iter()
                .filter(|n| !n.ok)
                .map(|n| format!("{}: {}", n.name, n.problem.as_deref().unwrap_or("?")))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    Ok(())
}

/// `--two-hosts`: every input checked before anything starts, then the run on two hosts.
fn run_two_hosts(
    args: &Args,
    common: &Common,
    file: &std::path::Path,
    exe: PathBuf,
    out: Option<PathBuf>,
    sec: Option<SecureLaunch>,
) -> anyhow::Result<()> {
    let w = &args.wire;
    let cfg = crate::two_hosts::wire_config(w.delay_ms, w.jitter_pct, w.loss_pct, w.wire_seed)?;
    if args.foxglove {
        return Err(acrobot_study::StudyError::BadField {
            field: "--foxglove".into(),
            reason: "not with --two-hosts: the Foxglove server would listen inside the plant's namespace".into(),
        }
        .into());
    }
    let mut sc = acrobot_ros::launch::Scenario::load(file).with_context(|| format!("scenario {}", file.display()))?;
    if let Some(d) = args.duration {
        sc.duration = d;
    }
    if let Some(o) = &out {
        sc.out = o.display().to_string();
    }
    crate::two_hosts::placement(&sc).with_context(|| format!("scenario {}", file.display()))?;
    crate::netns::ensure_private_netns_always()?;
    let opts = LaunchOptions { exe, ..Default::default() };
    let r = crate::two_hosts::run(&sc, file, opts, sec.as_ref(), cfg)?;
    common.emit(&serde_json::to_value(&r)?, || crate::two_hosts::summary(&r));
    if !r.run.ok {
        let bad: Vec<String> = r
            .run
            .nodes
            .iter()
            .filter(|n| !n.ok)
            .map(|n| format!("{}: {}", n.name, n.problem.as_deref().unwrap_or("?")))
            .collect();
        anyhow::bail!("scenario {} on two hosts failed: {}", r.run.scenario, bad.join("; "));
    }
    Ok(())
}
