//! `acrobot node <kind>`: run one ROS 2 node of the graph (what `ros2 run`
//! users expect), as a thin wrapper over the libraries.
//!
//! Kinds: `simulator`, `lqr`, `mpc`, `hybrid` (the switcher), `constant` (a
//! constant-torque controller node, for tests and demos). Parameters come from
//! `--params FILE.toml` (the table of the node's settings, the same keys as a
//! scenario's `[nodes.params]`) with `--set key=value` overrides (TOML values,
//! dotted keys). Every parameter is declared on the ROS node.
//!
//! With `--json` the node prints one JSON object on stdout when it stops
//! (its counters; for the simulator also the run summary).

use std::path::PathBuf;

use acrobot_ros::controller_node::{run_controller_node, ControllerNodeSettings};
use acrobot_ros::settings::{from_table, load_table, split_keys};
use acrobot_ros::simulator::{run_simulator, SimulatorSettings};
use acrobot_sim::AcrobotParams;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Node kind: simulator | lqr | mpc | hybrid | constant.
    pub kind: String,
    /// ROS node name (default: the kind; `hybrid` → `hybrid_switcher`).
    #[arg(long)]
    pub name: Option<String>,
    /// TOML file with the node's parameters.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Parameter override `key=value` (TOML value), repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// `lqr` node: the LQR balancing controller of `params` at upright.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LqrNodeParams {
    /// The controller's plant model.
    pub params: AcrobotParams,
    /// Q = diag(q).
    pub q: [f64; 4],
    pub r: f64,
    pub u_max: f64,
}

impl Default for LqrNodeParams {
    fn default() -> Self {
        Self { params: AcrobotParams::default(), q: [10.0, 10.0, 1.0, 1.0], r: 1.0, u_max: 5.0 }
    }
}

/// `constant` node: u(t, x) = value (may be `nan` or `inf` in TOML, for fault tests).
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantNodeParams {
    pub value: f64,
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let mut table = load_table(args.params.as_deref(), &args.set)?;
    let kind = args.kind.as_str();
    let name = args.name.clone().unwrap_or_else(|| if kind == "hybrid" { "hybrid_switcher".into() } else { kind.to_string() });
    let out = match kind {
        "simulator" => {
            let s: SimulatorSettings = from_table(&name, table)?;
            let r = run_simulator(&name, &s)?;
            json!({"node": name, "kind": kind, "steps": r.stats.steps, "stats": r.stats, "loop_wall_s": r.loop_wall_s, "discovery_wall_s": r.discovery_wall_s,
                   "final_state": r.x.last()})
        }
        "lqr" => {
            let node: ControllerNodeSettings = from_table(&name, split_keys::<ControllerNodeSettings>(&mut table))?;
            let p: LqrNodeParams = from_table(&name, table)?;
            let q = acrobot_control::lqr::diag_q(&p.q).context("lqr q")?;
            let mut c = acrobot_control::lqr::LqrController::upright(&p.params, &q, p.r, Some(p.u_max)).context("lqr design")?;
            let st = run_controller_node(&name, &mut c, &node)?;
            json!({"node": name, "kind": kind, "stats": st})
        }
        "constant" => {
            let node: ControllerNodeSettings = from_table(&name, split_keys::<ControllerNodeSettings>(&mut table))?;
            let p: ConstantNodeParams = from_table(&name, table)?;
            // Bypass FnController's finiteness check on purpose: this node exists to send what it is told.
            let mut c = RawConstant { u: p.value };
            let st = run_controller_node(&name, &mut c, &node)?;
            json!({"node": name, "kind": kind, "stats": st})
        }
        other => anyhow::bail!("unknown node kind `{other}` (expected simulator, lqr, mpc, hybrid, constant)"),
    };
    common.emit(&out, || format!("node {name} ({kind}) stopped: {out}"));
    Ok(())
}

/// A controller that answers a fixed torque, finite or not (fault injection).
struct RawConstant {
    u: f64,
}

impl acrobot_sim::Controller for RawConstant {
    fn control(&mut self, _t: f64, _x: &acrobot_sim::State) -> acrobot_sim::Control {
        acrobot_sim::Control::new(self.u, "constant")
    }
    fn name(&self) -> &str {
        "constant"
    }
}
