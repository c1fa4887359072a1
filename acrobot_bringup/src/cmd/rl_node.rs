//! `acrobot node rl`: the RL policy executor — acrobot_ros's generic controller node running
//! a [`PolicyController`] loaded from a policy file (`policies/<name>/`). It subscribes to
//! `/joint_states` and publishes the policy's torque on its effort topic (default
//! `/rl/<policy>/effort` and `/rl/<policy>/status`, `<policy>` = the policy directory's name)
//! at its control period, stand-alone or under the hybrid switcher.
//!
//! Everything that can be wrong with the policy is checked before the node starts: a
//! missing, corrupt or mismatched file (wrong observation size, unknown activation, tensor
//! shapes, non-finite weights — [`acrobot_rl::Policy::load`]), a discrete-action policy,
//! or a node period different from the policy's control period
//! ([`acrobot_ros::nodes::RlNodeParams::load`]).

use acrobot_ros::controller_node::{controller_spec, run_live_controller_node, ControllerNodeSettings};
use acrobot_ros::nodes::RlNodeParams;
use acrobot_ros::settings::{from_table, split_keys};
use serde_json::{json, Value};

/// Run the node (blocks until it stops); returns its JSON report.
pub fn run(name: &str, mut table: toml::Table) -> anyhow::Result<Value> {
    let mut node: ControllerNodeSettings = from_table(name, split_keys::<ControllerNodeSettings>(&mut table))?;
    let p: RlNodeParams = from_table(name, table)?;
    // Default topics /rl/<policy>/effort|status (the launcher's graph_topics names the same for the recorder).
    let label = p.label();
    if node.effort_topic.is_empty() {
        node.effort_topic = format!("/rl/{label}/effort");
    }
    if node.status_topic.is_empty() {
        node.status_topic = format!("/rl/{label}/status");
    }
    let mut c = p.load(name, node.period)?;
    // Every parameter read-only (acrobot_ros::params::rl_rules gives the reasons).
    let spec = acrobot_ros::params::rl_rules(controller_spec(&node).declare(acrobot_ros::node::parameters_of(&p)));
    let st = run_live_controller_node(name, &mut acrobot_ros::params::NoLive(&mut c), &node, spec)?;
    Ok(json!({"node": name, "kind": "rl", "policy": p.policy, "stats": st}))
}
