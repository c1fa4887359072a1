//! `acrobot node <kind>`: run one ROS 2 node of the graph (what `ros2 run`
//! users expect), as a thin wrapper over the libraries.
//!
//! Kinds: `simulator`, `lqr`, `mpc`, `tvlqr` (TVLQR + energy fallback), `estimator` (the
//! estimated joint state), `hybrid` (the switcher), `composed` (the switcher with its two candidates in
//! one process), `constant` (a constant-torque controller
//! node, for tests and demos). Parameters come from
//! `--params FILE.toml` (the table of the node's settings, the same keys as a
//! scenario's `[nodes.params]`) with `--set key=value` overrides (TOML values,
//! dotted keys). Every parameter is declared on the ROS node.
//!
//! With `--json` the node prints one JSON object on stdout when it stops
//! (its counters; for the simulator also the run summary).

use std::path::PathBuf;

use acrobot_control::hybrid::Switcher;
use acrobot_ros::controller_node::{controller_spec, run_live_controller_node, ControllerNodeSettings};
use acrobot_ros::estimator_node::{estimator_spec, run_estimator_node, EstimatorNodeSettings};
use acrobot_ros::node::parameters_of;
use acrobot_ros::nodes::{
    ComposedNodeParams, ConstantNodeParams, EstimatorNodeParams, HybridLogic, HybridNodeParams, LqrNodeParams,
    MpcNodeParams, NodeKind, RawConstant, TvlqrNodeParams,
};
use acrobot_ros::params::{self, NoLive, ParamSpec, Rebuild};
use acrobot_ros::settings::{from_table, load_table, split_keys};
use acrobot_ros::simulator::{run_simulator, SimulatorSettings};
use acrobot_ros::switcher_node::{run_live_switcher_node, SwitcherNodeSettings};
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Node kind: simulator | lqr | mpc | tvlqr | estimator | hybrid | composed | constant | rl | recorder | foxglove.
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

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    // Real-time priority (ACROBOT_RT_PRIORITY) before the node's start-up work; RosNode logs the outcome.
    let _ = acrobot_ros::node::apply_rt_priority();
    let mut table = load_table(args.params.as_deref(), &args.set)?;
    let kind: NodeKind = args.kind.parse()?;
    let name = args.name.clone().unwrap_or_else(|| kind.default_name().to_string());
    let controller_settings =
        |t: &mut toml::Table| from_table::<ControllerNodeSettings>(&name, split_keys::<ControllerNodeSettings>(t));
    let out = match kind {
        NodeKind::Simulator => {
            let s: SimulatorSettings = from_table(&name, table)?;
            let r = run_simulator(&name, &s)?;
            json!({"node": name, "kind": kind, "steps": r.stats.steps, "stats": r.stats, "loop_wall_s": r.loop_wall_s,
                   "discovery_wall_s": r.discovery_wall_s, "roundtrip_us": r.roundtrip_us, "final_state": r.x.last()})
        }
        NodeKind::Lqr => {
            let node = controller_settings(&mut table)?;
            let p = from_table::<LqrNodeParams>(&name, table)?;
            // Live q, r, u_max: the same design from the changed table (acrobot_ros::params::lqr_rules).
            let spec = params::lqr_rules(controller_spec(&node).declare(parameters_of(&p)))?;
            let n = name.clone();
            let mut c = Rebuild::new(p.build(&name)?, toml::Table::try_from(&p)?, move |t: &toml::Table| {
                from_table::<LqrNodeParams>(&n, t.clone()).and_then(|p| p.build(&n)).map_err(|e| e.to_string())
            });
            json!({"node": name, "kind": kind, "stats": run_live_controller_node(&name, &mut c, &node, spec)?})
        }
        NodeKind::Mpc => {
            let node = controller_settings(&mut table)?;
            let p = from_table::<MpcNodeParams>(&name, table)?;
            let spec = params::mpc_rules(controller_spec(&node).declare(parameters_of(&p)))?;
            let mut c = p.build(&name, node.period)?;
            json!({"node": name, "kind": kind, "stats": run_live_controller_node(&name, &mut c, &node, spec)?})
        }
        NodeKind::Tvlqr => {
            let node = controller_settings(&mut table)?;
            let p = from_table::<TvlqrNodeParams>(&name, table)?;
            let spec = params::tvlqr_rules(controller_spec(&node).declare(parameters_of(&p)));
            let mut c = p.build(&name)?;
            let mut c = NoLive(&mut c);
            json!({"node": name, "kind": kind, "stats": run_live_controller_node(&name, &mut c, &node, spec)?})
        }
        NodeKind::Estimator => {
            let node: EstimatorNodeSettings = from_table(&name, split_keys::<EstimatorNodeSettings>(&mut table))?;
            let p: EstimatorNodeParams = from_table(&name, table)?;
            let mut est = p.build(&name, node.period)?;
            let spec = estimator_spec(&node, &p);
            json!({"node": name, "kind": kind, "stats": run_estimator_node(&name, &mut est, &node, spec)?})
        }
        NodeKind::Hybrid => {
            let node: SwitcherNodeSettings = from_table(&name, split_keys::<SwitcherNodeSettings>(&mut table))?;
            let p: HybridNodeParams = from_table(&name, table)?;
            anyhow::ensure!(
                node.candidates.len() == 2,
                "hybrid: candidates must be [swing-up, stabilize], got {:?}",
                node.candidates
            );
            let sw = p.switcher(&name, node.period, node.u_max)?;
            eprintln!("[{name}] switching level c_in = {}", sw.enter_level);
            // Declared: the level in use (estimated when enter_level = 0); live (params::hybrid_rules).
            let declared = HybridNodeParams { enter_level: sw.enter_level, ..p };
            let spec = params::hybrid_rules(ParamSpec::new(parameters_of(&node)).declare(parameters_of(&declared)))?;
            let mut logic = HybridLogic(Switcher::new(sw)?);
            json!({"node": name, "kind": kind, "stats": run_live_switcher_node(&name, &mut logic, &node, spec)?})
        }
        NodeKind::Composed => {
            let mut node = controller_settings(&mut table)?;
            // The switcher's command topics: it replaces the `hybrid` node in the graph.
            if node.effort_topic.is_empty() {
                node.effort_topic = acrobot_ros::names::EFFORT.into();
            }
            if node.status_topic.is_empty() {
                node.status_topic = acrobot_ros::names::EFFORT_STATUS.into();
            }
            let p = ComposedNodeParams::from_table(&name, table)?;
            let mut hybrid = p.build(&name, node.period)?;
            eprintln!("[{name}] switching level c_in = {}", hybrid.switcher.settings().enter_level);
            // Declared, read-only: the loop's settings and the switching rule (the candidates'
            // tables are the scenario's, as their own nodes would declare them).
            let spec = controller_spec(&node).declare(parameters_of(&p.hybrid));
            let st = run_live_controller_node(&name, &mut NoLive(&mut hybrid), &node, spec)?;
            json!({"node": name, "kind": kind, "stats": st, "switches": hybrid.events().len()})
        }
        NodeKind::Constant => {
            let node = controller_settings(&mut table)?;
            let p: ConstantNodeParams = from_table(&name, table)?;
            // Bypasses FnController's finiteness check on purpose: this node exists to send what it is told.
            let mut c = RawConstant { u: p.value };
            let spec = params::constant_rules(controller_spec(&node).declare(parameters_of(&p)), p.value)?;
            json!({"node": name, "kind": kind, "stats": run_live_controller_node(&name, &mut c, &node, spec)?})
        }
        NodeKind::Recorder => {
            let p: bags::recorder_node::RecorderNodeParams = from_table(&name, table)?;
            let r = bags::recorder_node::run_recorder_node(&name, &p)?;
            json!({"node": name, "kind": kind, "report": r})
        }
        NodeKind::Foxglove => {
            let p: acrobot_foxglove::FoxgloveNodeParams = from_table(&name, table)?;
            json!({"node": name, "kind": kind, "report": acrobot_foxglove::run_foxglove_node(&name, &p)?})
        }
        NodeKind::Rl => super::rl_node::run(&name, table)?,
    };
    common.emit(&out, || format!("node {name} ({kind}) stopped: {out}"));
    Ok(())
}
