//! The node kinds of the graph and the parameters of each kind, typed.
//!
//! A node of a scenario is a [`NodeKind`] plus a parameter table. The table holds two parts:
//! the node loop's settings ([`crate::simulator::SimulatorSettings`],
//! [`crate::controller_node::ControllerNodeSettings`] or
//! [`crate::switcher_node::SwitcherNodeSettings`]: period, timing, topics) and the kind's own
//! parameters, the structs of this module ([`LqrNodeParams`], [`MpcNodeParams`],
//! [`TvlqrNodeParams`], [`EstimatorNodeParams`], [`HybridNodeParams`], [`ConstantNodeParams`],
//! [`RlNodeParams`]; the recorder's live in `bags::recorder_node`). `acrobot node <kind>` splits the table with
//! [`crate::settings::split_keys`] and builds the controller with the `build` methods here, so the
//! binary, the launcher and tests use one definition of every kind.
//!
//! **The robust hybrid** (`tvlqr-lqr` of the study, scenario `hybrid_tvlqr_lqr`) is four kinds:
//! an `estimator` (reads `/joint_states`, publishes `/estimated/joint_states`), a `tvlqr`
//! candidate and the `lqr` candidate reading the estimate, and the `hybrid` switcher reading it
//! too. The pieces are built by [`acrobot_control::robust`], the functions the study's
//! `RobustDesign` calls, so in lockstep the graph equals the in-process
//! `Estimated(estimator, HybridController(Switcher, TrackOrEnergy(TVLQR, energy), LQR))` step for
//! step (`tests/tests/dds_robust_lockstep.rs`). The one difference: the in-process hybrid calls
//! only the active candidate, the graph calls both every period; TVLQR and the LQR are
//! stateless and the fallback's state (lost or not) only matters if the stabilizer lets go.
//!
//! Tests and tools build scenarios as values: [`crate::launch::NodeSpec::new`] with
//! [`crate::launch::NodeSpec::with`] (which stores only the fields that differ from the
//! struct's default, the way a hand-written scenario file does) and
//! [`crate::launch::launch_scenario`].

use std::path::Path;
use std::str::FromStr;

use acrobot_control::energy::EnergySettings;
use acrobot_control::estimator::{EstimatorSettings, StateEstimator};
use acrobot_control::fallback::{FallbackSettings, TrackOrEnergy};
use acrobot_control::hybrid::{switch_level, HybridController, Mode, Switcher, SwitcherSettings};
use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_control::mpc::{MpcSettings, MpcTracker, QpBackend, Terminal};
use acrobot_control::reference::Reference;
use acrobot_control::robust;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_control::tvlqr::TvlqrController;
use acrobot_rl::PolicyController;
use acrobot_sim::{AcrobotParams, Controller, State};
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
    /// The TVLQR tracker of a reference trajectory with the energy swing-up as its fallback
    /// ([`TvlqrNodeParams`]): the robust hybrid's swing-up candidate.
    Tvlqr,
    /// The state estimator in front of a graph's controllers ([`EstimatorNodeParams`],
    /// [`crate::estimator_node`]): publishes the estimated joint state.
    Estimator,
    /// The hybrid switcher over `[swing-up, stabilize]` candidates ([`HybridNodeParams`]).
    Hybrid,
    /// The hybrid switcher and its two candidates in one process ([`ComposedNodeParams`]; ROS 2
    /// composition): one DDS hop from the state to the command instead of two.
    Composed,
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
    pub const ALL: [NodeKind; 11] = [
        NodeKind::Simulator,
        NodeKind::Lqr,
        NodeKind::Mpc,
        NodeKind::Tvlqr,
        NodeKind::Estimator,
        NodeKind::Hybrid,
        NodeKind::Composed,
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
            NodeKind::Tvlqr => "tvlqr",
            NodeKind::Estimator => "estimator",
            NodeKind::Hybrid => "hybrid",
            NodeKind::Composed => "composed",
            NodeKind::Constant => "constant",
            NodeKind::Rl => "rl",
            NodeKind::Recorder => "recorder",
            NodeKind::Foxglove => "foxglove",
        }
    }

    /// The ROS node name when none is given (`hybrid` → `hybrid_switcher`, `composed` → `hybrid`).
    pub fn default_name(self) -> &'static str {
        match self {
            NodeKind::Hybrid => "hybrid_switcher",
            NodeKind::Composed => "hybrid",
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
        matches!(
            self,
            NodeKind::Lqr | NodeKind::Mpc | NodeKind::Tvlqr | NodeKind::Constant | NodeKind::Rl | NodeKind::Composed
        )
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
        let reference = load_reference(node, &self.trajectory)?;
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

/// `tvlqr` node: the robust hybrid's swing-up candidate, the TVLQR of a reference trajectory
/// with the energy swing-up as its fallback once it has lost the reference
/// ([`acrobot_control::fallback::TrackOrEnergy`], built by [`acrobot_control::robust`] as the
/// study's `tvlqr-lqr` builds it). The defaults are that design's. While the energy law answers,
/// the node's status says `fallback`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TvlqrNodeParams {
    /// Reference trajectory (the reduced-torque swing-up by default).
    pub trajectory: String,
    /// The TVLQR's Q = diag(q) and R.
    pub q: [f64; 4],
    pub r: f64,
    /// The torque limit of the tracker and of the energy law [N·m].
    pub u_max: f64,
    /// Hand over to the energy swing-up when the tracker has lost the reference (false: TVLQR alone).
    pub energy_fallback: bool,
    /// Lost when max_i error_weights[i]·|e_i| > threshold, or t > T + grace_s.
    pub error_weights: [f64; 4],
    pub threshold: f64,
    pub grace_s: f64,
    /// The energy law's gains ([`acrobot_control::energy::EnergySettings`]).
    pub k_e: f64,
    pub k_p: f64,
    pub k_d: f64,
    pub kick_torque: f64,
    pub kick_energy: f64,
}

impl Default for TvlqrNodeParams {
    fn default() -> Self {
        let (e, f) = (robust::energy_settings(), robust::fallback_settings());
        Self {
            trajectory: robust::TRAJECTORY.into(),
            q: [10.0, 10.0, 1.0, 1.0],
            r: 1.0,
            u_max: 5.0,
            energy_fallback: true,
            error_weights: f.error_weights,
            threshold: f.threshold,
            grace_s: f.grace_s,
            k_e: e.k_e,
            k_p: e.k_p,
            k_d: e.k_d,
            kick_torque: e.kick_torque,
            kick_energy: e.kick_energy,
        }
    }
}

/// What a `tvlqr` node runs: TVLQR alone, or with the energy fallback.
pub enum TvlqrCandidate {
    Tvlqr(Box<TvlqrController>),
    WithFallback(Box<TrackOrEnergy<TvlqrController>>),
}

impl acrobot_sim::Controller for TvlqrCandidate {
    fn control(&mut self, t: f64, x: &State) -> acrobot_sim::Control {
        match self {
            TvlqrCandidate::Tvlqr(c) => c.control(t, x),
            TvlqrCandidate::WithFallback(c) => c.control(t, x),
        }
    }
    fn reset(&mut self) {
        match self {
            TvlqrCandidate::Tvlqr(c) => c.reset(),
            TvlqrCandidate::WithFallback(c) => c.reset(),
        }
    }
    fn name(&self) -> &str {
        match self {
            TvlqrCandidate::Tvlqr(c) => c.name(),
            TvlqrCandidate::WithFallback(c) => c.name(),
        }
    }
}

impl TvlqrNodeParams {
    /// The energy law's settings these parameters describe.
    pub fn energy_settings(&self) -> EnergySettings {
        let (k_e, k_p, k_d) = (self.k_e, self.k_p, self.k_d);
        EnergySettings {
            k_e,
            k_p,
            k_d,
            u_max: self.u_max,
            kick_torque: self.kick_torque,
            kick_energy: self.kick_energy,
        }
    }

    /// When the tracker counts as lost.
    pub fn fallback_settings(&self) -> FallbackSettings {
        // The recovery after a loss (brake, re-time) is the robust hybrids' (`robust::fallback_settings`).
        FallbackSettings {
            error_weights: self.error_weights,
            threshold: self.threshold,
            grace_s: self.grace_s,
            ..robust::fallback_settings()
        }
    }

    /// The candidate these parameters describe (the energy law on the reference's model).
    pub fn build(&self, node: &str) -> Result<TvlqrCandidate> {
        let reference = load_reference(node, &self.trajectory)?;
        let tvlqr = robust::tvlqr(&reference, &self.q, self.r, self.u_max).map_err(|e| bad(node, e))?;
        if !self.energy_fallback {
            return Ok(TvlqrCandidate::Tvlqr(Box::new(tvlqr)));
        }
        let energy =
            robust::energy(reference.params(), &self.energy_settings(), self.u_max).map_err(|e| bad(node, e))?;
        let c =
            robust::track_or_energy(&reference, tvlqr, energy, &self.fallback_settings()).map_err(|e| bad(node, e))?;
        Ok(TvlqrCandidate::WithFallback(Box::new(c)))
    }
}

/// `composed` node: the `hybrid` switcher's rule and its two candidates, `[swing-up, stabilize]`,
/// in one process. Each candidate is a table with `kind` (`mpc`, `tvlqr`, `lqr` or `rl`) and that
/// kind's parameters, the same keys as its own node's; the rest is the `hybrid` node's
/// ([`HybridNodeParams`]) plus `u_max`. In a scenario:
///
/// ```toml
/// [[nodes]]
/// name = "hybrid"
/// kind = "composed"
/// [nodes.params]
/// enter_level = 0.0
/// [[nodes.params.candidates]]
/// kind = "mpc"
/// trajectory = "trajectories/swingup_T5_N100.json"
/// [[nodes.params.candidates]]
/// kind = "lqr"
/// ```
///
/// The node runs the in-process [`HybridController`] in the controller node loop
/// ([`crate::controller_node`]), publishing `/acrobot/effort` and `/acrobot/status`: the state
/// reaches the command in one DDS hop each way instead of two (the candidates' answers no longer
/// cross the network). Only the active candidate is called, as in process; in lockstep the node
/// equals the graph of three nodes it replaces (`tests/tests/dds_composed.rs`).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ComposedNodeParams {
    /// The switching rule, the `hybrid` node's parameters.
    pub hybrid: HybridNodeParams,
    /// The command bound (the switcher's `u_max`); 5 N·m when absent.
    pub u_max: f64,
    /// `[swing-up, stabilize]`: each `kind` plus that kind's parameters.
    pub candidates: Vec<toml::Table>,
}

/// The in-process hybrid of a `composed` node.
pub type ComposedHybrid = HybridController<Box<dyn Controller>, Box<dyn Controller>>;

impl ComposedNodeParams {
    /// From a node's parameter table: `candidates` (an array of tables), `u_max`, and the rest the
    /// `hybrid` node's keys (unknown keys are refused, naming them).
    pub fn from_table(node: &str, mut table: toml::Table) -> Result<Self> {
        let candidates = match table.remove("candidates") {
            None => Vec::new(),
            Some(toml::Value::Array(a)) => a
                .into_iter()
                .enumerate()
                .map(|(i, v)| match v {
                    toml::Value::Table(t) => Ok(t),
                    other => Err(bad(node, format!("candidates[{i}]: a table expected, got {}", other.type_str()))),
                })
                .collect::<Result<_>>()?,
            Some(other) => {
                return Err(bad(node, format!("candidates: an array of tables expected, got {}", other.type_str())))
            }
        };
        let u_max = match table.remove("u_max") {
            None => 5.0,
            Some(v) => v.as_float().ok_or_else(|| bad(node, format!("u_max: a float expected, got {v}")))?,
        };
        let hybrid = crate::settings::from_table(node, table)?;
        Ok(Self { hybrid, u_max, candidates })
    }

    /// The switcher over the two candidates, each built as its own node kind would build it.
    pub fn build(&self, node: &str, period: f64) -> Result<ComposedHybrid> {
        let [swingup, stabilize] = self.candidates.as_slice() else {
            return Err(bad(
                node,
                format!("candidates: {} given, [swing-up, stabilize] expected", self.candidates.len()),
            ));
        };
        let swingup = candidate(node, 0, swingup, period)?;
        let stabilize = candidate(node, 1, stabilize, period)?;
        let switcher = Switcher::new(self.hybrid.switcher(node, period, self.u_max)?).map_err(|e| bad(node, e))?;
        HybridController::new(switcher, swingup, stabilize, self.u_max).map_err(|e| bad(node, e))
    }
}

/// Candidate `i` of a `composed` node from its table (`kind` + that kind's parameters).
fn candidate(node: &str, i: usize, table: &toml::Table, period: f64) -> Result<Box<dyn Controller>> {
    let mut t = table.clone();
    let label = format!("{node}.candidates[{i}]");
    let kind = match t.remove("kind") {
        Some(toml::Value::String(k)) => k.parse::<NodeKind>().map_err(|e| bad(&label, e))?,
        _ => return Err(bad(&label, "kind: missing (mpc, tvlqr, lqr or rl)")),
    };
    use crate::settings::from_table;
    Ok(match kind {
        NodeKind::Mpc => Box::new(from_table::<MpcNodeParams>(&label, t)?.build(&label, period)?),
        NodeKind::Tvlqr => Box::new(from_table::<TvlqrNodeParams>(&label, t)?.build(&label)?),
        NodeKind::Lqr => Box::new(from_table::<LqrNodeParams>(&label, t)?.build(&label)?),
        NodeKind::Rl => Box::new(from_table::<RlNodeParams>(&label, t)?.load(&label, period)?),
        k => return Err(bad(&label, format!("kind: `{k}` is not a candidate (mpc, tvlqr, lqr or rl)"))),
    })
}

fn load_reference(node: &str, trajectory: &str) -> Result<Reference> {
    let traj = ReferenceTrajectory::load(Path::new(trajectory))
        .map_err(|e| RosError::File { path: trajectory.to_string(), reason: e.to_string() })?;
    Reference::new(&traj).map_err(|e| bad(node, format!("trajectory: {e}")))
}

/// `estimator` node: the state estimator's model and gains
/// ([`acrobot_control::estimator::EstimatorSettings`]; the period is the node's). The defaults
/// are the robust hybrids' (velocities from the positions, no delay compensation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorNodeParams {
    /// The estimator's plant model.
    pub params: AcrobotParams,
    /// α, β, γ of the observer.
    pub position_gain: f64,
    pub position_to_velocity_gain: f64,
    pub velocity_gain: f64,
    /// The measurement delay the predictor compensates [s].
    pub delay_s: f64,
    /// The actuator limit the recorded torques are clamped to [N·m].
    pub u_max: f64,
    /// RK4 steps per period of the model predictions.
    pub substeps: usize,
}

impl Default for EstimatorNodeParams {
    fn default() -> Self {
        let d = EstimatorSettings::default();
        Self {
            params: AcrobotParams::default(),
            position_gain: d.position_gain,
            position_to_velocity_gain: d.position_to_velocity_gain,
            velocity_gain: d.velocity_gain,
            delay_s: d.delay_s,
            u_max: d.u_max,
            substeps: d.substeps,
        }
    }
}

impl EstimatorNodeParams {
    /// The estimator these parameters describe, at the node's control `period`.
    pub fn build(&self, node: &str, period: f64) -> Result<StateEstimator> {
        let s = EstimatorSettings {
            period,
            position_gain: self.position_gain,
            position_to_velocity_gain: self.position_to_velocity_gain,
            velocity_gain: self.velocity_gain,
            delay_s: self.delay_s,
            u_max: self.u_max,
            substeps: self.substeps,
        };
        robust::estimator(&self.params, &s, period, self.u_max).map_err(|e| bad(node, e))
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
    /// The rule on a copy of the switcher (its state untouched), the stabilizer available.
    fn needs(&self, t: f64, x: &State) -> Option<usize> {
        let m = self.0.clone().decide_with(t, x, true);
        Some(if m == Mode::Stabilize { 1 } else { 0 })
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
    fn hybrid_logic_needs_is_the_decision_without_changing_the_rule() {
        use acrobot_control::hybrid::{Switcher, SwitcherSettings};
        let settings = SwitcherSettings::new(nalgebra::Matrix4::identity(), 0.01);
        let mut logic = HybridLogic(Switcher::new(settings).unwrap());
        let up = State::new(std::f64::consts::PI, 0.0, 0.0, 0.0);
        let down = State::zeros();
        // Hanging down: the swing-up candidate; upright: the stabilizer (and the rule still in swing-up).
        assert_eq!(logic.needs(0.0, &down), Some(0));
        assert_eq!(logic.needs(0.0, &up), Some(1));
        assert_eq!((logic.0.mode(), logic.switches().0), (Mode::Swingup, 0));
        for (t, x) in [(0.0, down), (0.02, up), (0.04, up), (1.0, down)] {
            let need = logic.needs(t, &x);
            let d = logic.decide(t, &x, &[true, true]);
            assert_eq!(need, Some(d.candidate), "t = {t}");
        }
    }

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
