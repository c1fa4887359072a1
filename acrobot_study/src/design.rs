//! The study's controllers, each designed once from its options and then built afresh for
//! every run ([`Design::build`]), so that a batch, the robustness protocol, the report, the
//! demo and the DDS nodes all run the same controller:
//!
//! * [`ControllerKind::MpcLqr`] — the model-based hybrid: LTV-MPC tracking of the shipped
//!   swing-up trajectory, then the saturated upright LQR once V = eᵀ S e ≤ c_in inside the
//!   course region. c_in comes from the saturated LQR's sampled basin and its ω = 0 slice
//!   ([`acrobot_control::hybrid::switch_level`], the function the DDS switcher node calls too). The basin samples
//!   have their own seed (`basin_seed`, default 0): the design does not change with the
//!   seed of the evaluated starts.
//! * [`ControllerKind::Rl`] — the RL hybrid: the course swing-up policy, then the
//!   balancing policy, through the same switcher (same S); the shipped entry level is the
//!   course region alone (c_in = 10¹², chosen on validation starts when the policies were
//!   shipped, see the scenario `hybrid_rl`).
//! * [`ControllerKind::RlDr`] — the same RL hybrid behind the robust hybrids' state estimator,
//!   with the swing-up trained on the randomized plant of issue 14 ([`DR_SWINGUP_POLICY`]) and
//!   the balancer [`DR_BALANCE_POLICY`], so the report shows the effect of randomization beside
//!   the nominal policies.
//! * [`ControllerKind::Lqr`] — the saturated upright LQR alone, started from a perturbed
//!   upright ([`LQR_START`]).
//! * [`ControllerKind::TvlqrLqr`] and [`ControllerKind::MpcLqrRobust`] — the robust
//!   model-based hybrids ([`RobustDesign`]): a swing-up reference planned with less than the
//!   full torque ([`ROBUST_TRAJECTORY`], T = 7 s, |u_ref| ≤ 4.25 N·m, so the tracker keeps
//!   0.75 N·m of authority), tracked by TVLQR (`tvlqr-lqr`) or the LTV-MPC (`mpc-lqr-robust`) with the
//!   energy swing-up as fallback when the tracker loses the reference
//!   ([`acrobot_control::fallback`]), then the saturated upright LQR through the same
//!   switcher, all acting on the model-based state estimate
//!   ([`acrobot_control::estimator`]: velocities from the exact positions, optional delay
//!   predictor) instead of the raw noisy measurement. Their switch set can be measured on
//!   perturbed plants (`plant_spread`, [`acrobot_control::hybrid::PlantSpread`]); measured, it
//!   does not pay, so the default stays the nominal basin (see [`RobustOptions::plant_spread`]).
//!   The fallback's θ2 gains are [`ROBUST_ENERGY_GAINS`].
//!
//! * [`ControllerKind::NmpcLqr`] — the same robust hybrid with the online re-planning NMPC
//!   ([`acrobot_control::nmpc`]: one SQP real-time iteration per period on the full nonlinear
//!   model, horizon 1 s, terminal cost from the reference's TVLQR S) as the tracker (`nmpc-lqr`,
//!   [`TrackerKind::Nmpc`]).
//!
//! `mpc-lqr` and the robust hybrids share their design steps (reference, saturated LQR,
//! switch level, switcher; the MPC settings) in one helper.
//!
//! Shipped artifacts (the trajectory and the policies) are found through [`artifact`].

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use acrobot_control::energy::{EnergySettings, EnergySwingUp};
use acrobot_control::estimator::{Estimated, EstimatorSettings};
use acrobot_control::fallback::FallbackSettings;
use acrobot_control::hybrid::{
    HybridController, HybridError, PlantSpread, SwitchLevelInputs, Switcher, SwitcherSettings,
};
use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_control::mpc::{MpcSettings, MpcTracker, Terminal};
use acrobot_control::nmpc::{NmpcController, NmpcSettings};
use acrobot_control::reference::Reference;
use acrobot_control::robust;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_control::tvlqr::TvlqrController;
use acrobot_rl::hybrid_rl::{RlHybridSettings, RlPolicies};
use acrobot_sim::{AcrobotParams, Controller, State};
use serde::{Deserialize, Serialize};

use crate::error::{positive, Result, StudyError};

/// The shipped swing-up reference.
pub const DEFAULT_TRAJECTORY: &str = "trajectories/swingup_T5_N100.json";
/// The robust hybrids' reference, fallback threshold and energy gains (with their measurements)
/// live in [`acrobot_control::robust`], which the DDS nodes build from too.
pub use acrobot_control::robust::{
    ENERGY_GAINS as ROBUST_ENERGY_GAINS, FALLBACK_THRESHOLD as ROBUST_FALLBACK_THRESHOLD,
    TRAJECTORY as ROBUST_TRAJECTORY,
};
/// The shipped RL hybrid policies.
pub const DEFAULT_SWINGUP_POLICY: &str = "policies/swingup_course";
pub const DEFAULT_BALANCE_POLICY: &str = "policies/balance";
/// The domain-randomized RL hybrid's policies (issue 14; `rl-dr`). The swing-up `policies/swingup_dr_h1`
/// sees a 3-step observation history (the last three observations and torques, so that it can tell
/// the plant it swings from the nominal one): it is `policies/swingup_dr_s6` (six fine-tunes of
/// `policies/swingup_course` on the randomized, episode-judged task) widened to the history
/// (`acrobot_rl::Policy::widened_to_history`: it starts acting exactly as s6) and fine-tuned on the
/// full randomization ranges from the first episode, captures judged by the balancer below
/// (`acrobot_rl/tasks/swingup_dr_history.json`). Each sidecar has its command and seed. The
/// balancer is `policies/balance` fine-tuned on the randomized plant from the states where the
/// hybrid (`swingup_dr_s6` → `balance`) hands over on randomized plants ([`crate::handover`],
/// `acrobot_rl/tasks/balance_handover.json`). Behind the state estimator it holds the protocol's
/// perturbations from near upright better than the nominal balancer and the saturated LQR
/// (`cargo run --release -p acrobot_study --example rl_halves`, BENCHMARKS.md).
pub const DR_SWINGUP_POLICY: &str = "policies/swingup_dr_h1";
pub const DR_BALANCE_POLICY: &str = "policies/balance_handover";
/// The RL hybrid's shipped entry level: the course region alone.
pub const RL_GATE_ONLY_LEVEL: f64 = 1e12;
/// The perturbed upright the LQR is evaluated from (inside its saturated basin).
pub const LQR_START: [f64; 4] = [PI - 0.05, 0.05, 0.0, 0.0];

/// A shipped file or folder: relative paths are taken from the current directory when they
/// exist there, else from the workspace root this crate was built in.
pub fn artifact(path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    match Path::new(env!("CARGO_MANIFEST_DIR")).parent() {
        Some(root) if root.join(path).exists() => root.join(path),
        _ => path.to_path_buf(),
    }
}

/// Which controller of the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ControllerKind {
    #[serde(rename = "mpc-lqr")]
    MpcLqr,
    #[serde(rename = "rl")]
    Rl,
    #[serde(rename = "rl-dr")]
    RlDr,
    #[serde(rename = "lqr")]
    Lqr,
    #[serde(rename = "tvlqr-lqr")]
    TvlqrLqr,
    #[serde(rename = "mpc-lqr-robust")]
    MpcLqrRobust,
    #[serde(rename = "nmpc-lqr")]
    NmpcLqr,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 7] = [
        ControllerKind::MpcLqr,
        ControllerKind::Rl,
        ControllerKind::RlDr,
        ControllerKind::Lqr,
        ControllerKind::TvlqrLqr,
        ControllerKind::MpcLqrRobust,
        ControllerKind::NmpcLqr,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::MpcLqr => "mpc-lqr",
            ControllerKind::Rl => "rl",
            ControllerKind::RlDr => "rl-dr",
            ControllerKind::Lqr => "lqr",
            ControllerKind::TvlqrLqr => "tvlqr-lqr",
            ControllerKind::MpcLqrRobust => "mpc-lqr-robust",
            ControllerKind::NmpcLqr => "nmpc-lqr",
        }
    }

    /// One of the RL hybrids (policies run only at their training period).
    pub fn is_rl(&self) -> bool {
        matches!(self, ControllerKind::Rl | ControllerKind::RlDr)
    }

    /// The label used in tables and figures.
    pub fn label(&self) -> &'static str {
        match self {
            ControllerKind::MpcLqr => "model-based: MPC → LQR",
            ControllerKind::Rl => "RL: swing-up → balance policy",
            ControllerKind::RlDr => "RL, domain-randomized: swing-up → balance policy",
            ControllerKind::Lqr => "saturated LQR (from a perturbed upright)",
            ControllerKind::TvlqrLqr => "robust model-based: TVLQR (4.25 N·m reference) + energy fallback → LQR",
            ControllerKind::MpcLqrRobust => "robust model-based: MPC (4.25 N·m reference) + energy fallback → LQR",
            ControllerKind::NmpcLqr => "robust model-based: RTI NMPC (4.25 N·m reference) + energy fallback → LQR",
        }
    }
}

impl FromStr for ControllerKind {
    type Err = StudyError;
    fn from_str(s: &str) -> Result<Self> {
        let known = "mpc-lqr, rl, rl-dr, lqr, tvlqr-lqr, mpc-lqr-robust or nmpc-lqr";
        Self::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| StudyError::bad("controller", format!("unknown controller `{s}` (expected {known})")))
    }
}

/// Options of the model-based hybrid (the `acrobot hybrid` defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcLqrOptions {
    pub trajectory: PathBuf,
    pub horizon: usize,
    pub period: f64,
    pub q: [f64; 4],
    pub r: f64,
    /// `sweep` (Riccati sweep along the reference) or `lqr` (the upright LQR's S).
    pub terminal: String,
    pub u_max: f64,
    /// Time cap of one QP [s]. The study's default (1 s) leaves the iteration cap in charge,
    /// so that a run does not depend on the machine's load; a real-time run sets its budget.
    pub max_time_s: f64,
    pub lqr_q: [f64; 4],
    pub lqr_r: f64,
    /// Samples per set of the basin estimate, and the seed of those samples.
    pub basin_samples: usize,
    pub basin_seed: u64,
    /// Grid of the θ1–θ2 basin slice that can lower c_in.
    pub basin_grid: usize,
    /// A fixed c_in instead of the basin estimate.
    pub enter_level: Option<f64>,
}

impl Default for MpcLqrOptions {
    fn default() -> Self {
        Self {
            trajectory: PathBuf::from(DEFAULT_TRAJECTORY),
            horizon: 20,
            period: 0.02,
            q: [10.0, 10.0, 1.0, 1.0],
            r: 0.1,
            terminal: "sweep".into(),
            u_max: 5.0,
            max_time_s: 1.0,
            lqr_q: [10.0, 10.0, 1.0, 1.0],
            lqr_r: 1.0,
            basin_samples: 400,
            basin_seed: 0,
            basin_grid: 41,
            enter_level: None,
        }
    }
}

/// Options of the RL hybrid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlOptions {
    pub swingup_policy: PathBuf,
    pub balance_policy: PathBuf,
    pub lqr_q: [f64; 4],
    pub lqr_r: f64,
    pub enter_level: f64,
    pub u_max: f64,
    /// The state estimator in front of the hybrid, as the robust model-based hybrids have it
    /// (velocities from the exact positions and the nominal model; None: the raw measurement).
    pub estimator: Option<EstimatorSettings>,
}

impl Default for RlOptions {
    fn default() -> Self {
        Self {
            swingup_policy: PathBuf::from(DEFAULT_SWINGUP_POLICY),
            balance_policy: PathBuf::from(DEFAULT_BALANCE_POLICY),
            lqr_q: [10.0, 10.0, 1.0, 1.0],
            lqr_r: 1.0,
            enter_level: RL_GATE_ONLY_LEVEL,
            u_max: 5.0,
            estimator: None,
        }
    }
}

impl RlOptions {
    /// `rl-dr`: the domain-randomized policies ([`DR_SWINGUP_POLICY`], [`DR_BALANCE_POLICY`]) on the
    /// state estimate of the robust model-based hybrids.
    pub fn domain_randomized() -> Self {
        Self {
            swingup_policy: PathBuf::from(DR_SWINGUP_POLICY),
            balance_policy: PathBuf::from(DR_BALANCE_POLICY),
            estimator: Some(EstimatorSettings::default()),
            ..Self::default()
        }
    }
}

/// Options of the saturated LQR.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LqrOptions {
    pub q: [f64; 4],
    pub r: f64,
    pub u_max: f64,
    pub period: f64,
}

impl Default for LqrOptions {
    fn default() -> Self {
        Self { q: [10.0, 10.0, 1.0, 1.0], r: 1.0, u_max: 5.0, period: 0.02 }
    }
}

/// The switching level (moved to [`acrobot_control::hybrid`], which the DDS switcher node shares).
pub use acrobot_control::hybrid::{v_slice, SwitchLevel};

/// What the model-based designs (`mpc-lqr` and the robust hybrids) share: the reference they
/// track, the saturated LQR with its switch level, and the switcher.
struct Common {
    reference: Reference,
    switch: SwitchLevel,
    switcher: SwitcherSettings,
}

/// The switch-level inputs of a model-based design's options `$o` (`MpcLqrOptions` and
/// `RobustOptions` name these fields alike), with the perturbed plants `$spread`.
macro_rules! switch_inputs {
    ($o:expr, $spread:expr) => {
        SwitchLevelInputs {
            q: &$o.lqr_q,
            r: $o.lqr_r,
            period: $o.period,
            u_max: $o.u_max,
            samples: $o.basin_samples,
            seed: $o.basin_seed,
            grid: $o.basin_grid,
            fixed: $o.enter_level,
            spread: $spread,
        }
    };
}

/// The common design steps: load the reference, then the LQR, c_in and the switcher on its model.
fn design_common(name: &str, trajectory: &Path, w: SwitchLevelInputs) -> Result<Common> {
    let err = |e: &dyn std::fmt::Display| StudyError::design(name, e);
    positive("period", w.period)?;
    let path = artifact(trajectory);
    let traj = ReferenceTrajectory::load(&path).map_err(|e| StudyError::io(&path, e))?;
    let reference = Reference::new(&traj).map_err(|e| err(&e))?;
    let p = *reference.params();
    let switch = acrobot_control::hybrid::switch_level_on_plants(&p, &w).map_err(|e| match e {
        HybridError::InvalidSettings(m) => StudyError::bad("enter_level", m),
        HybridError::InvalidBasinSettings(m) if m.starts_with("plant_spread") => StudyError::bad("plant_spread", m),
        e => err(&e),
    })?;
    let switcher = SwitcherSettings::new(switch.s, switch.level);
    switcher.validate().map_err(|e| err(&e))?;
    Ok(Common { reference, switch, switcher })
}

/// The LTV-MPC settings of a model-based design, validated.
#[allow(clippy::too_many_arguments)]
fn mpc_settings(
    name: &str,
    horizon: usize,
    period: f64,
    q: nalgebra::Matrix4<f64>,
    r: f64,
    terminal: Terminal,
    u_max: f64,
    max_time_s: f64,
) -> Result<MpcSettings> {
    let m = MpcSettings { horizon, period, q, r, terminal, u_max, max_time_s, ..Default::default() };
    m.validate().map_err(|e| StudyError::design(name, e))?;
    Ok(m)
}

/// The model-based hybrid, designed.
pub struct MpcLqrDesign {
    pub options: MpcLqrOptions,
    pub reference: Reference,
    pub mpc: MpcSettings,
    pub switch: SwitchLevel,
    pub switcher: SwitcherSettings,
}

impl MpcLqrDesign {
    pub fn new(options: MpcLqrOptions) -> Result<Self> {
        let err = |e: &dyn std::fmt::Display| StudyError::design("mpc-lqr", e);
        let o = &options;
        let inputs = switch_inputs!(o, None);
        let Common { reference, switch, switcher } = design_common("mpc-lqr", &o.trajectory, inputs)?;
        let p = *reference.params();
        let q = diag_q(&options.q).map_err(|e| err(&e))?;
        let terminal = match options.terminal.as_str() {
            "sweep" => Terminal::RiccatiSweep { extension_s: 10.0 },
            "lqr" => Terminal::Fixed {
                p: LqrController::upright_with_solution(&p, &q, options.r, Some(options.u_max))
                    .map_err(|e| err(&e))?
                    .1
                    .s,
            },
            other => return Err(StudyError::bad("terminal", format!("`{other}`: expected sweep or lqr"))),
        };
        let mpc = mpc_settings("mpc-lqr", o.horizon, o.period, q, o.r, terminal, o.u_max, o.max_time_s)?;
        Ok(Self { options, reference, mpc, switch, switcher })
    }
}

/// The tracker of a robust hybrid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackerKind {
    Tvlqr,
    Mpc,
    /// The RTI NMPC ([`acrobot_control::nmpc`]).
    Nmpc,
}

/// Options of the robust model-based hybrids (`tvlqr-lqr`, `mpc-lqr-robust`, `nmpc-lqr`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustOptions {
    pub tracker: TrackerKind,
    /// The (reduced-torque) swing-up reference.
    pub trajectory: PathBuf,
    pub period: f64,
    /// The actuator limit the tracker and the LQR may use (the reference uses less).
    pub u_max: f64,
    /// Tracker weights (TVLQR: Q, R of the Riccati ODE; MPC, NMPC: stage Q, R).
    pub q: [f64; 4],
    pub r: f64,
    /// MPC / NMPC horizon and QP time cap (trackers `mpc`, `nmpc`).
    pub horizon: usize,
    pub max_time_s: f64,
    pub lqr_q: [f64; 4],
    pub lqr_r: f64,
    pub basin_samples: usize,
    pub basin_seed: u64,
    pub basin_grid: usize,
    /// A fixed c_in instead of the basin estimate.
    pub enter_level: Option<f64>,
    /// Measure the basin on these perturbed plants instead of the nominal one (None: nominal,
    /// the default). Measured on the model criterion of `tvlqr-lqr` (`robust_scan`, 2026-12-17):
    /// the nominal basin gives c_in = 23.8 and 0.735; 16 plants over the protocol's ranges give
    /// c_in = 0.30 and 0.577 (Coulomb friction keeps the LQR from converging to the 1e-2 capture
    /// tolerance, so nearly every level counts as failed); half the ranges: c_in = 0.72, 0.619;
    /// the full ranges without friction: 18.8, 0.714 (64 plants: 3.28, 0.651). Fixed levels
    /// on the nominal design: c_in = 5: 0.661, 12: 0.693, 35: 0.735, 60: 0.720, 10¹²: 0.677.
    /// A smaller switch set never paid: the model-error failures happen before the switch (the
    /// tracker or the energy fallback miss the region), not in the LQR after it.
    pub plant_spread: Option<PlantSpread>,
    pub energy: EnergySettings,
    pub fallback: FallbackSettings,
    /// The state estimator in front of the hybrid (None: the raw measurement).
    pub estimator: Option<EstimatorSettings>,
}

impl RobustOptions {
    /// The defaults with the given tracker.
    pub fn with_tracker(tracker: TrackerKind) -> Self {
        let d = Self::default();
        match tracker {
            TrackerKind::Tvlqr => d,
            TrackerKind::Mpc => Self { tracker, q: [10.0, 10.0, 1.0, 1.0], r: 0.1, ..d },
            TrackerKind::Nmpc => {
                let n = NmpcSettings::default();
                Self { tracker, q: [10.0, 10.0, 1.0, 1.0], r: n.r, horizon: n.horizon, ..d }
            }
        }
    }
}

impl Default for RobustOptions {
    fn default() -> Self {
        Self {
            tracker: TrackerKind::Tvlqr,
            trajectory: PathBuf::from(ROBUST_TRAJECTORY),
            period: 0.02,
            u_max: 5.0,
            q: [10.0, 10.0, 1.0, 1.0],
            r: 1.0,
            horizon: 20,
            max_time_s: 1.0,
            lqr_q: [10.0, 10.0, 1.0, 1.0],
            lqr_r: 1.0,
            basin_samples: 400,
            basin_seed: 0,
            basin_grid: 41,
            enter_level: None,
            plant_spread: None,
            energy: robust::energy_settings(),
            fallback: robust::fallback_settings(),
            estimator: Some(EstimatorSettings::default()),
        }
    }
}

impl From<TrackerKind> for ControllerKind {
    fn from(t: TrackerKind) -> Self {
        match t {
            TrackerKind::Tvlqr => ControllerKind::TvlqrLqr,
            TrackerKind::Mpc => ControllerKind::MpcLqrRobust,
            TrackerKind::Nmpc => ControllerKind::NmpcLqr,
        }
    }
}

/// A robust model-based hybrid, designed.
pub struct RobustDesign {
    pub options: RobustOptions,
    pub reference: Reference,
    /// The TVLQR (tracker `tvlqr`), solved once.
    pub tvlqr: Option<TvlqrController>,
    /// The MPC settings (tracker `mpc`).
    pub mpc: Option<MpcSettings>,
    /// The NMPC settings (tracker `nmpc`).
    pub nmpc: Option<NmpcSettings>,
    pub energy: EnergySwingUp,
    pub switch: SwitchLevel,
    pub switcher: SwitcherSettings,
}

impl RobustDesign {
    pub fn new(options: RobustOptions) -> Result<Self> {
        let name = ControllerKind::from(options.tracker).as_str();
        let err = |e: &dyn std::fmt::Display| StudyError::design(name, e);
        let o = &options;
        let inputs = switch_inputs!(o, o.plant_spread.as_ref());
        let Common { reference, switch, switcher } = design_common(name, &o.trajectory, inputs)?;
        let p = *reference.params();
        let q = diag_q(&o.q).map_err(|e| err(&e))?;
        let (mut tvlqr, mut mpc, mut nmpc) = (None, None, None);
        match o.tracker {
            TrackerKind::Tvlqr => tvlqr = Some(robust::tvlqr(&reference, &o.q, o.r, o.u_max).map_err(|e| err(&e))?),
            TrackerKind::Mpc => {
                let terminal = Terminal::RiccatiSweep { extension_s: 10.0 };
                mpc = Some(mpc_settings(name, o.horizon, o.period, q, o.r, terminal, o.u_max, o.max_time_s)?);
            }
            TrackerKind::Nmpc => {
                let (horizon, period, u_max, max_time_s) = (o.horizon, o.period, o.u_max, Some(o.max_time_s));
                let s = NmpcSettings { horizon, period, q, r: o.r, u_max, max_time_s, ..NmpcSettings::default() };
                s.validate().map_err(|e| err(&e))?;
                nmpc = Some(s);
            }
        }
        let energy = robust::energy(&p, &o.energy, o.u_max).map_err(|e| err(&e))?;
        o.fallback.validate().map_err(|e| err(&e))?;
        if let Some(e) = &o.estimator {
            e.validate().map_err(|e| err(&e))?;
        }
        Ok(Self { options, reference, tvlqr, mpc, nmpc, energy, switch, switcher })
    }

    pub fn kind(&self) -> ControllerKind {
        self.options.tracker.into()
    }

    /// A fresh controller: estimator → switcher(tracker-or-energy, LQR).
    pub fn build(&self) -> Result<Box<dyn Controller>> {
        let err = |e: &dyn std::fmt::Display| StudyError::design(self.kind().as_str(), e);
        let o = &self.options;
        let tracker: Box<dyn Controller> = match (&self.tvlqr, &self.mpc, &self.nmpc) {
            (Some(t), _, _) => Box::new(t.clone()),
            (None, Some(m), _) => Box::new(MpcTracker::new(self.reference.clone(), m.clone()).map_err(|e| err(&e))?),
            (None, None, Some(n)) => {
                Box::new(NmpcController::new(self.reference.clone(), n.clone()).map_err(|e| err(&e))?)
            }
            (None, None, None) => return Err(StudyError::design(self.kind().as_str(), "no tracker")),
        };
        let swingup =
            robust::track_or_energy(&self.reference, tracker, self.energy, &o.fallback).map_err(|e| err(&e))?;
        let switcher = Switcher::new(self.switcher.clone()).map_err(|e| err(&e))?;
        let hybrid = HybridController::new(switcher, swingup, self.switch.lqr, o.u_max).map_err(|e| err(&e))?;
        Ok(match &o.estimator {
            Some(s) => {
                let est = robust::estimator(self.reference.params(), s, o.period, o.u_max).map_err(|e| err(&e))?;
                Box::new(Estimated::new(est, hybrid))
            }
            None => Box::new(hybrid),
        })
    }
}

/// The RL hybrid, designed.
pub struct RlDesign {
    /// `rl` or `rl-dr` (the same hybrid, other policies).
    pub kind: ControllerKind,
    pub options: RlOptions,
    pub policies: RlPolicies,
    pub settings: RlHybridSettings,
}

impl RlDesign {
    pub fn new(options: RlOptions) -> Result<Self> {
        Self::of_kind(ControllerKind::Rl, options)
    }

    /// The RL hybrid reported as `kind`.
    pub fn of_kind(kind: ControllerKind, options: RlOptions) -> Result<Self> {
        let (sw, ba) = (artifact(&options.swingup_policy), artifact(&options.balance_policy));
        let policies = RlPolicies::load(&sw, &ba)
            .map_err(|e| StudyError::design(kind.as_str(), format!("{} and {}: {e}", sw.display(), ba.display())))?;
        let settings = RlHybridSettings {
            lqr_q: options.lqr_q,
            lqr_r: options.lqr_r,
            enter_level: options.enter_level,
            u_max: options.u_max,
            ..Default::default()
        };
        settings.validate().map_err(|e| StudyError::design(kind.as_str(), e))?;
        if let Some(e) = &options.estimator {
            e.validate().map_err(|e| StudyError::design(kind.as_str(), e))?;
        }
        Ok(Self { kind, options, policies, settings })
    }

    /// A fresh controller: [estimator →] switcher(swing-up policy, balance policy).
    pub fn build(&self) -> Result<Box<dyn Controller>> {
        let err = |e: &dyn std::fmt::Display| StudyError::design(self.kind.as_str(), e);
        let hybrid = self.policies.hybrid(&self.settings).map_err(|e| err(&e))?;
        Ok(match &self.options.estimator {
            Some(s) => {
                let (p, h, u) = (self.policies.params(), self.policies.period(), self.options.u_max);
                Box::new(Estimated::new(robust::estimator(&p, s, h, u).map_err(|e| err(&e))?, hybrid))
            }
            None => Box::new(hybrid),
        })
    }
}

/// A designed controller of the study (built once per study, so the inline `Lqr` variant's
/// size does not matter).
#[allow(clippy::large_enum_variant)]
pub enum Design {
    MpcLqr(Box<MpcLqrDesign>),
    Rl(Box<RlDesign>),
    Lqr { options: LqrOptions, lqr: LqrController, params: AcrobotParams },
    Robust(Box<RobustDesign>),
}

impl Design {
    /// The controller `kind` with its default options.
    pub fn default_for(kind: ControllerKind) -> Result<Self> {
        match kind {
            ControllerKind::MpcLqr => Ok(Design::MpcLqr(Box::new(MpcLqrDesign::new(MpcLqrOptions::default())?))),
            ControllerKind::Rl => Ok(Design::Rl(Box::new(RlDesign::new(RlOptions::default())?))),
            ControllerKind::RlDr => Ok(Design::Rl(Box::new(RlDesign::of_kind(kind, RlOptions::domain_randomized())?))),
            ControllerKind::Lqr => Self::lqr(LqrOptions::default(), AcrobotParams::default()),
            ControllerKind::TvlqrLqr => Self::robust(RobustOptions::with_tracker(TrackerKind::Tvlqr)),
            ControllerKind::MpcLqrRobust => Self::robust(RobustOptions::with_tracker(TrackerKind::Mpc)),
            ControllerKind::NmpcLqr => Self::robust(RobustOptions::with_tracker(TrackerKind::Nmpc)),
        }
    }

    pub fn robust(options: RobustOptions) -> Result<Self> {
        Ok(Design::Robust(Box::new(RobustDesign::new(options)?)))
    }

    pub fn lqr(options: LqrOptions, params: AcrobotParams) -> Result<Self> {
        let q = diag_q(&options.q).map_err(|e| StudyError::design("lqr", e))?;
        positive("period", options.period)?;
        let lqr = LqrController::upright(&params, &q, options.r, Some(options.u_max))
            .map_err(|e| StudyError::design("lqr", e))?;
        Ok(Design::Lqr { options, lqr, params })
    }

    pub fn kind(&self) -> ControllerKind {
        match self {
            Design::MpcLqr(_) => ControllerKind::MpcLqr,
            Design::Rl(d) => d.kind,
            Design::Lqr { .. } => ControllerKind::Lqr,
            Design::Robust(d) => d.kind(),
        }
    }

    /// A fresh controller (no state carried over from an earlier run).
    pub fn build(&self) -> Result<Box<dyn Controller>> {
        match self {
            Design::MpcLqr(d) => {
                let err = |e: &dyn std::fmt::Display| StudyError::design("mpc-lqr", e);
                let mpc = MpcTracker::new(d.reference.clone(), d.mpc.clone()).map_err(|e| err(&e))?;
                let switcher = Switcher::new(d.switcher.clone()).map_err(|e| err(&e))?;
                Ok(Box::new(HybridController::new(switcher, mpc, d.switch.lqr, d.options.u_max).map_err(|e| err(&e))?))
            }
            Design::Rl(d) => d.build(),
            Design::Lqr { lqr, .. } => Ok(Box::new(*lqr)),
            Design::Robust(d) => d.build(),
        }
    }

    /// The controller's model of the plant (what it was designed on).
    pub fn model(&self) -> AcrobotParams {
        match self {
            Design::MpcLqr(d) => *d.reference.params(),
            Design::Rl(d) => d.policies.params(),
            Design::Lqr { params, .. } => *params,
            Design::Robust(d) => *d.reference.params(),
        }
    }

    /// Control period [s].
    pub fn period(&self) -> f64 {
        match self {
            Design::MpcLqr(d) => d.options.period,
            Design::Rl(d) => d.policies.period(),
            Design::Lqr { options, .. } => options.period,
            Design::Robust(d) => d.options.period,
        }
    }

    pub fn u_max(&self) -> f64 {
        match self {
            Design::MpcLqr(d) => d.options.u_max,
            Design::Rl(d) => d.options.u_max,
            Design::Lqr { options, .. } => options.u_max,
            Design::Robust(d) => d.options.u_max,
        }
    }

    /// A hybrid (its modes count in the success definition).
    pub fn is_hybrid(&self) -> bool {
        !matches!(self, Design::Lqr { .. })
    }

    /// Where the controller's runs start by default.
    pub fn nominal_start(&self) -> State {
        match self {
            Design::Lqr { .. } => State::from(LQR_START),
            _ => State::zeros(),
        }
    }
}
