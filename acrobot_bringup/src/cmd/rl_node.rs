//! `acrobot node rl`: the RL policy executor — acrobot_ros's generic controller node running
//! a [`PolicyController`] loaded from a policy file (`policies/<name>/`). It subscribes to
//! `/joint_states` and publishes the policy's torque on its effort topic (default
//! `/rl/<policy>/effort` and `/rl/<policy>/status`, `<policy>` = the policy directory's name)
//! at its control period, stand-alone or under the hybrid switcher.
//!
//! Everything that can be wrong with the policy is checked before the node starts: a
//! missing, corrupt or mismatched file (wrong observation size, unknown activation, tensor
//! shapes, non-finite weights — [`acrobot_rl::Policy::load`]), a discrete-action policy,
//! or a node period different from the policy's control period.

use std::path::Path;

use acrobot_rl::PolicyController;
use acrobot_ros::controller_node::{controller_spec, run_live_controller_node, ControllerNodeSettings};
use acrobot_ros::settings::{from_table, split_keys};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// Parameters of the `rl` node (besides the controller-node settings).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlNodeParams {
    /// Policy directory (policy.safetensors + policy.json).
    pub policy: String,
    /// Mode the node reports (`swingup`, `stabilize` or `other`; `rl` is read as `other`).
    pub mode: String,
}

impl Default for RlNodeParams {
    fn default() -> Self {
        Self { policy: acrobot_ros::launch::DEFAULT_RL_POLICY.into(), mode: "rl".into() }
    }
}

/// Load and check the policy for a node running at `period`.
pub fn load_policy(p: &RlNodeParams, period: f64) -> anyhow::Result<PolicyController> {
    let mode = match p.mode.as_str() {
        "rl" => acrobot_sim::Mode::Other,
        m => match acrobot_sim::Mode::parse(m) {
            Some(mode) => mode,
            None => anyhow::bail!("rl node: mode `{m}` (expected swingup, stabilize, other or rl)"),
        },
    };
    let c =
        PolicyController::load(Path::new(&p.policy), mode).with_context(|| format!("rl node: policy {}", p.policy))?;
    let task = &c.policy().task;
    anyhow::ensure!(
        task.is_continuous(),
        "rl node: policy {} has a discrete action space; the node needs a torque policy",
        p.policy
    );
    let dt = task.acrobot.dt;
    anyhow::ensure!(
        (dt - period).abs() <= 1e-9,
        "rl node: policy {} was trained at a control period of {dt} s but the node runs at {period} s",
        p.policy
    );
    Ok(c)
}

/// Run the node (blocks until it stops); returns its JSON report.
pub fn run(name: &str, mut table: toml::Table) -> anyhow::Result<Value> {
    let mut node: ControllerNodeSettings = from_table(name, split_keys::<ControllerNodeSettings>(&mut table))?;
    let p: RlNodeParams = from_table(name, table)?;
    // Default topics /rl/<policy>/effort|status (the launcher's graph_topics names the same for the recorder).
    let label = acrobot_ros::launch::rl_policy_label(&p.policy);
    if node.effort_topic.is_empty() {
        node.effort_topic = format!("/rl/{label}/effort");
    }
    if node.status_topic.is_empty() {
        node.status_topic = format!("/rl/{label}/status");
    }
    let mut c = load_policy(&p, node.period)?;
    // Every parameter read-only (acrobot_ros::params::rl_rules gives the reasons).
    let spec = acrobot_ros::params::rl_rules(controller_spec(&node).declare(acrobot_ros::node::parameters_of(&p)));
    let st = run_live_controller_node(name, &mut acrobot_ros::params::NoLive(&mut c), &node, spec)?;
    Ok(json!({"node": name, "kind": "rl", "policy": p.policy, "stats": st}))
}
