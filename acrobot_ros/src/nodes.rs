//! The node kinds of the graph and the parameters of each kind, typed.
//!
//! A node of a scenario is a [`NodeKind`] plus a parameter table. The table holds two parts:
//! the node loop's settings ([`crate::simulator::SimulatorSettings`],
//! [`crate::controller_node::ControllerNodeSettings`] or
//! [`crate::switcher_node::SwitcherNodeSettings`]: period, timing, topics) and the kind's own
//! parameters, the structs of this module ([`LqrNodeParams`], [`MpcNodeParams`],
//! [`HybridNodeParams`], [`ConstantNodeParams`], [`RlNodeParams`]; the recorder's live in
//! `bags::recorder_node`). `acrobot node <kind>` splits the table with
//! [`crate::settings::split_keys`] and builds the controller with the `build` methods here, so the
//! binary, the launcher and tests use one definition of every kind.
//!
//! Tests and tools build scenarios as values: [`crate::launch::NodeSpec::new`] with
//! [`crate::launch::NodeSpec::with`] (which stores only the fields that differ from the
//! struct's default, the way a hand-written scenario file does) and
//! [`crate::launch::launch_scenario`].

use std::path::Path;
use std::str::FromStr;

use acrobot_control::hybrid::{switch_level, Mode, Switcher, SwitcherSettings};
use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_control::mpc::{MpcSettings, MpcTracker, QpBackend, Terminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_rl::PolicyController;
use acrobot_sim::{AcrobotParams, State};
use serde::{Deserialize, Serialize};

use crate::error::{Result, RosError};
use crate::switcher_node::{Decision, ModeLogic};

/// The shipped swing-up reference of the `mpc` node (relative to the repository root).
pub const DEFAULT_TRAJECTORY: &str = "trajectories/swingup_T5_N100.json";
/// Default policy of an `rl` node when its `policy` parameter is absent.
pub const DEFAULT_RL_POLICY: &str = "policies/balance";

/// What a node of the graph is (`acrobot node <kind>`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeKind {
    /// The plant: publishes `/joint_states`, `/clock`, `/robot_description`.
    Simulator,
    /// The saturated upright LQR ([`LqrNodeParams`]).
    Lqr,
    /// The LTV-MPC tracker of a reference trajectory ([`MpcNodeParams`]).
    Mpc,
    /// The hybrid switcher over `[swing-up, stabilize]` candidates ([`HybridNodeParams`]).
    Hybrid,
    /// A constant torque, finite or not (fault tests, [`ConstantNodeParams`]).
    Constant,
    /// An RL policy executor ([`RlNodeParams`]).
    Rl,
    /// The MCAP recorder (`bags::recorder_node`).
    Recorder,
    /// The Foxglove live view (`acrobot_foxglove`, `acrobot run --foxglove`).
    Foxglove,
}

impl NodeKind {
    pub const ALL: [NodeKind; 8] = [
        NodeKind::Simulator,
        NodeKind::Lqr,
        NodeKind::Mpc,
        NodeKind::Hybrid,
        NodeKind::Constant,
        NodeKind::Rl,
        NodeKind::Recorder,
        NodeKind::Foxglove,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            NodeKind::Simulator => "simulator",
            NodeKind::Lqr => "lqr",
            NodeKind::Mpc => "mpc",
            NodeKind::Hybrid => "hybrid",
            NodeKind::Constant => "constant",
            NodeKind::Rl => "rl",
            NodeKind::Recorder => "recorder",
            NodeKind::Foxglove => "foxglove",
        }
    }

    /// The ROS node name when none is given (`hybrid` → `hybrid_switcher`).
    pub fn default_name(self) -> &'static str {
        match self {
            NodeKind::Hybrid => "hybrid_switcher",
            k => k.as_str(),
        }
    }

    /// A node that only watches the graph (the recorder, the Foxglove live view): started first,
    /// subscribed to every topic, given no period or timing.
    pub fn is_observer(self) -> bool {
        matches!(self, NodeKind::Recorder | NodeKind::Foxglove)
    }

    /// A controller node: publishes an effort and a status for every state.
    pub fn is_controller(self) -> bool {
        matches!(self, NodeKind::Lqr | NodeKind::Mpc | NodeKind::Constant | NodeKind::Rl)
    }
}

impl std::fmt::Display for NodeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for NodeKind {
    type Err = RosError;
    fn from_str(s: &str) -> Result<Self> {
        NodeKind::ALL.into_iter().find(|k| k.as_str() == s).ok_or_else(|| RosError::Settings {
            node: s.into(),
            reason: format!("unknown node kind `{s}` (expected {})", NodeKind::ALL.map(|k| k.as_str()).join(", ")),
        })
    }
}

fn bad(node: &str, what: impl std::fmt::Display) -> RosError {
    RosError::Settings { node: node.into(), reason: what.to_string() }
}

/// `lqr` node: the LQR balancing controller of `params` at upright.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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

impl LqrNodeParams {
    /// The saturated upright LQR these parameters describe.
    pub fn build(&self, node: &str) -> Result<LqrController> {
        let q = diag_q(&self.q).map_err(|e| bad(node, format!("q: {e}")))?;
        LqrController::upright(&self.params, &q, self.r, Some(self.u_max)).map_err(|e| bad(node, format!("lqr: {e}")))
    }
}

/// `mpc` node: the LTV-MPC tracker of a reference trajectory file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcNodeParams {
    /// Reference trajectory (the trajectory JSON format, e.g. from `acrobot swingup`).
    pub trajectory: String,
    pub horizon: usize,
    pub q: [f64; 4],
    pub r: f64,
    /// `sweep` (Riccati sweep along the reference) or `lqr` (the upright LQR's S).
    pub terminal: String,
    pub u_max: f64,
    /// Time cap of one QP solve [s] (raise it for bit-reproducible lockstep runs on a busy machine).
    pub max_time_s: f64,
    pub max_iter: u32,
    /// The QP solver: `own` (the warm-started box QP, `acrobot_control::mpc::boxqp`) or `clarabel`.
    pub qp: QpBackend,
}

impl Default for MpcNodeParams {
    fn default() -> Self {
        let d = MpcSettings::default();
        Self {
            trajectory: DEFAULT_TRAJECTORY.into(),
            horizon: d.horizon,
            q: [10.0, 10.0, 1.0, 1.0],
            r: d.r,
            terminal: "sweep".into(),
            u_max: d.u_max,
            max_time_s: d.max_time_s,
            max_iter: d.max_iter,
            qp: d.qp,
        }
    }
}

impl MpcNodeParams {
    /// The tracker these parameters describe, at the node's control `period`.
    pub fn build(&self, node: &str, period: f64) -> Result<MpcTracker> {
        let traj = ReferenceTrajectory::load(Path::new(&self.trajectory))
            .map_err(|e| RosError::File { path: self.trajectory.clone(), reason: e.to_string() })?;
        let reference = Reference::new(&traj).map_err(|e| bad(node, format!("trajectory: {e}")))?;
        let q = diag_q(&self.q).map_err(|e| bad(node, format!("q: {e}")))?;
        let terminal = match self.terminal.as_str() {
            "sweep" => Terminal::RiccatiSweep { extension_s: 10.0 },
            "lqr" => Terminal::Fixed {
                p: LqrController::upright_with_solution(reference.params(), &q, self.r, Some(self.u_max))
                    .map_err(|e| bad(node, format!("terminal lqr: {e}")))?
                    .1
                    .s,
            },
            other => return Err(bad(node, format!("terminal = `{other}`: expected sweep or lqr"))),
        };
        let s = MpcSettings {
            horizon: self.horizon,
            period,
            q,
            r: self.r,
            terminal,
            u_max: self.u_max,
            max_time_s: self.max_time_s,
            max_iter: self.max_iter,
            qp: self.qp,
        };
        s.validate().map_err(|e| bad(node, e))?;
        MpcTracker::new(reference, s).map_err(|e| bad(node, e))
    }
}

/// `hybrid` node: the switcher's rule (`acrobot_control::hybrid::Switcher`) over the candidates
/// `[swing-up, stabilize]` (default `["mpc", "lqr"]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HybridNodeParams {
    /// Plant model of the LQR design.
    pub params: AcrobotParams,
    /// The stabilizer's LQR weights (V(x) = eᵀ S e uses its Riccati S).
    pub lqr_q: [f64; 4],
    pub lqr_r: f64,
    /// Inner switching level c_in; 0 = estimate from the saturated LQR's basin (as `acrobot hybrid`).
    pub enter_level: f64,
    pub basin_samples: usize,
    pub seed: u64,
    /// Grid of the basin's ω = 0 slice that can lower c_in.
    pub basin_grid: usize,
}

impl Default for HybridNodeParams {
    fn default() -> Self {
        Self {
            params: AcrobotParams::default(),
            lqr_q: [10.0, 10.0, 1.0, 1.0],
            lqr_r: 1.0,
            enter_level: 0.0,
            basin_samples: 400,
            seed: 0,
            basin_grid: 41,
        }
    }
}

impl HybridNodeParams {
    /// The switching rule: S from the LQR design, c_in given or estimated with
    /// [`acrobot_control::hybrid::switch_level`] (what the study's designs use).
    pub fn switcher(&self, node: &str, period: f64, u_max: f64) -> Result<SwitcherSettings> {
        let fixed = (self.enter_level > 0.0).then_some(self.enter_level);
        let p = self;
        let sl =
            switch_level(&p.params, &p.lqr_q, p.lqr_r, period, u_max, p.basin_samples, p.seed, p.basin_grid, fixed)
                .map_err(|e| bad(node, e))?;
        let s = SwitcherSettings::new(sl.s, sl.level);
        s.validate().map_err(|e| bad(node, e))?;
        Ok(s)
    }
}

/// [`Switcher`] as the switcher node's [`ModeLogic`]: candidate 0 swings up, candidate 1 stabilizes;
/// the stabilizer counts as available when it has a fresh finite answer.
pub struct HybridLogic(pub Switcher);

impl ModeLogic for HybridLogic {
    fn decide(&mut self, t: f64, x: &State, available: &[bool]) -> Decision {
        let m = self.0.decide_with(t, x, available.get(1).copied().unwrap_or(false));
        Decision { mode: m, candidate: if m == Mode::Stabilize { 1 } else { 0 } }
    }
    fn switches(&self) -> (u32, Option<f64>) {
        (self.0.events().len() as u32, self.0.events().last().map(|e| e.t))
    }
    /// Live `enter_level` ([`crate::params::hybrid_rules`]).
    fn set_parameters(&mut self, changes: &[(String, ros2_client::ParameterValue)]) -> std::result::Result<(), String> {
        crate::params::LiveParameters::set_parameters(&mut self.0, changes)
    }
}

/// `constant` node: u(t, x) = value (may be `nan` or `inf` in TOML, for fault tests).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantNodeParams {
    pub value: f64,
}

/// A controller that answers a fixed torque, finite or not (fault injection): it bypasses the
/// finiteness checks of the library controllers on purpose.
pub struct RawConstant {
    pub u: f64,
}

impl acrobot_sim::Controller for RawConstant {
    fn control(&mut self, _t: f64, _x: &State) -> acrobot_sim::Control {
        acrobot_sim::Control::new(self.u, Mode::Other)
    }
    fn name(&self) -> &str {
        "constant"
    }
}

/// Live `value` ([`crate::params::constant_rules`]): the torque of the next period.
impl crate::params::LiveParameters for RawConstant {
    fn set_parameters(&mut self, changes: &[(String, ros2_client::ParameterValue)]) -> std::result::Result<(), String> {
        for (k, v) in changes {
            match (k.as_str(), v) {
                ("value", ros2_client::ParameterValue::Double(u)) => self.u = *u,
                _ => return Err(format!("`{k}` is not a live parameter of the constant node")),
            }
        }
        Ok(())
    }
}

/// `rl` node: the policy executor's parameters (besides the controller-node settings).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlNodeParams {
    /// Policy directory (policy.safetensors + policy.json).
    pub policy: String,
    /// Mode the node reports (`swingup`, `stabilize` or `other`; `rl` is read as `other`).
    pub mode: String,
}

impl Default for RlNodeParams {
    fn default() -> Self {
        Self { policy: DEFAULT_RL_POLICY.into(), mode: "rl".into() }
    }
}

impl RlNodeParams {
    /// The mode the node reports.
    pub fn mode(&self, node: &str) -> Result<Mode> {
        match self.mode.as_str() {
            "rl" => Ok(Mode::Other),
            m => Mode::parse(m)
                .ok_or_else(|| bad(node, format!("mode = `{m}`: expected swingup, stabilize, other or rl"))),
        }
    }

    /// Load and check the policy for a node running at `period`: a missing, corrupt or mismatched file
    /// ([`acrobot_rl::Policy::load`]), a discrete-action policy, or a period different from the policy's
    /// control period is refused before the node starts.
    pub fn load(&self, node: &str, period: f64) -> Result<PolicyController> {
        let policy_err = |reason: String| RosError::Policy { path: self.policy.clone(), reason };
        let c =
            PolicyController::load(Path::new(&self.policy), self.mode(node)?).map_err(|e| policy_err(e.to_string()))?;
        let task = &c.policy().task;
        if !task.is_continuous() {
            return Err(policy_err("a discrete action space; the node needs a torque policy".into()));
        }
        let dt = task.acrobot.dt;
        if (dt - period).abs() > 1e-9 {
            return Err(policy_err(format!(
                "trained at a control period of {dt} s but node {node} runs at {period} s"
            )));
        }
        Ok(c)
    }

    /// The `<policy>` of the default topics `/rl/<policy>/effort|status`.
    pub fn label(&self) -> String {
        rl_policy_label(&self.policy)
    }
}

/// The `<policy>` of an RL executor's default topics `/rl/<policy>/effort|status`: the
/// policy directory's name (`policies/balance` and `policies/balance/policy.json` → `balance`).
pub fn rl_policy_label(policy: &str) -> String {
    let p = Path::new(policy);
    let dir = if p.extension().is_some() && !p.is_dir() { p.parent().unwrap_or(p) } else { p };
    dir.file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "policy".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_round_trip_and_unknown_kind_is_named() {
        for k in NodeKind::ALL {
            assert_eq!(k.as_str().parse::<NodeKind>().unwrap(), k);
            let v: NodeKind = toml::Value::String(k.as_str().into()).try_into().unwrap();
            assert_eq!(v, k);
        }
        let e = "lqrr".parse::<NodeKind>().unwrap_err().to_string();
        assert!(e.contains("`lqrr`") && e.contains("simulator"), "{e}");
        assert_eq!(NodeKind::Hybrid.default_name(), "hybrid_switcher");
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let e = LqrNodeParams { q: [1.0, f64::NAN, 1.0, 1.0], ..Default::default() }.build("lqr").unwrap_err();
        assert!(e.to_string().contains("q"), "{e}");
        let e = MpcNodeParams { terminal: "bogus".into(), ..Default::default() };
        // The trajectory is resolved relative to the working directory: the error names it either way.
        let msg = e.build("mpc", 0.02).err().expect("refused").to_string();
        assert!(msg.contains("bogus") || msg.contains("trajectories/"), "{msg}");
        let e = RlNodeParams { mode: "fly".into(), ..Default::default() }.mode("rl").unwrap_err();
        assert!(e.to_string().contains("fly"), "{e}");
        assert_eq!(rl_policy_label("policies/balance/policy.json"), "balance");
    }
}
