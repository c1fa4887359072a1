//! The study's controllers, each designed once from its options and then built afresh for
//! every run ([`Design::build`]), so that a batch, the robustness protocol, the report, the
//! demo and the DDS nodes all run the same controller:
//!
//! * [`ControllerKind::MpcLqr`] — the model-based hybrid: LTV-MPC tracking of the shipped
//!   swing-up trajectory, then the saturated upright LQR once V = eᵀ S e ≤ c_in inside the
//!   course region. c_in comes from the saturated LQR's sampled basin and its ω = 0 slice
//!   ([`switch_level`], the function the DDS switcher node calls too). The basin samples
//!   have their own seed (`basin_seed`, default 0): the design does not change with the
//!   seed of the evaluated starts.
//! * [`ControllerKind::Rl`] — the RL hybrid: the course swing-up policy, then the
//!   balancing policy, through the same switcher (same S); the shipped entry level is the
//!   course region alone (c_in = 10¹², chosen on validation starts when the policies were
//!   shipped, see the scenario `hybrid_rl`).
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
//!   predictor) instead of the raw noisy measurement.
//!
//! Shipped artifacts (the trajectory and the policies) are found through [`artifact`].

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use acrobot_control::energy::{EnergySettings, EnergySwingUp};
use acrobot_control::estimator::{Estimated, EstimatorSettings, StateEstimator};
use acrobot_control::fallback::{FallbackSettings, TrackOrEnergy};
use acrobot_control::hybrid::{HybridController, HybridError, Switcher, SwitcherSettings};
use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_control::mpc::{MpcSettings, MpcTracker, Terminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_control::tvlqr::{TvlqrController, TvlqrSettings};
use acrobot_rl::hybrid_rl::{RlHybridSettings, RlPolicies};
use acrobot_sim::{AcrobotParams, Controller, State};
use serde::{Deserialize, Serialize};

use crate::error::{positive, Result, StudyError};

/// The shipped swing-up reference.
pub const DEFAULT_TRAJECTORY: &str = "trajectories/swingup_T5_N100.json";
/// The reduced-torque swing-up reference of the robust hybrids: T = 7 s, N = 140,
/// |u_ref| ≤ 4.25 N·m (the OCP at T = 5 s has no solution with |u| ≤ 4.25; T = 6 s has one,
/// but scored lower on the model criterion: 0.62 against 0.71 for T = 7 s).
pub const ROBUST_TRAJECTORY: &str = "trajectories/swingup_T7_N140_u4.25.json";
/// The robust hybrids' fallback threshold: chosen on the model criterion (0.6: 0.735,
/// 1: 0.714, 2: 0.714, no fallback: 0.683).
pub const ROBUST_FALLBACK_THRESHOLD: f64 = 0.6;
/// The shipped RL hybrid policies.
pub const DEFAULT_SWINGUP_POLICY: &str = "policies/swingup_course";
pub const DEFAULT_BALANCE_POLICY: &str = "policies/balance";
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
    #[serde(rename = "lqr")]
    Lqr,
    #[serde(rename = "tvlqr-lqr")]
    TvlqrLqr,
    #[serde(rename = "mpc-lqr-robust")]
    MpcLqrRobust,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 5] = [
        ControllerKind::MpcLqr,
        ControllerKind::Rl,
        ControllerKind::Lqr,
        ControllerKind::TvlqrLqr,
        ControllerKind::MpcLqrRobust,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::MpcLqr => "mpc-lqr",
            ControllerKind::Rl => "rl",
            ControllerKind::Lqr => "lqr",
            ControllerKind::TvlqrLqr => "tvlqr-lqr",
            ControllerKind::MpcLqrRobust => "mpc-lqr-robust",
        }
    }

    /// The label used in tables and figures.
    pub fn label(&self) -> &'static str {
        match self {
            ControllerKind::MpcLqr => "model-based: MPC → LQR",
            ControllerKind::Rl => "RL: swing-up → balance policy",
            ControllerKind::Lqr => "saturated LQR (from a perturbed upright)",
            ControllerKind::TvlqrLqr => "robust model-based: TVLQR (4.25 N·m reference) + energy fallback → LQR",
            ControllerKind::MpcLqrRobust => "robust model-based: MPC (4.25 N·m reference) + energy fallback → LQR",
        }
    }
}

impl FromStr for ControllerKind {
    type Err = StudyError;
    fn from_str(s: &str) -> Result<Self> {
        let known = "mpc-lqr, rl, lqr, tvlqr-lqr or mpc-lqr-robust";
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

/// [`acrobot_control::hybrid::switch_level`] with the study's error.
#[allow(clippy::too_many_arguments)]
pub fn switch_level(
    params: &AcrobotParams,
    q: &[f64; 4],
    r: f64,
    period: f64,
    u_max: f64,
    samples: usize,
    seed: u64,
    grid: usize,
    fixed: Option<f64>,
) -> Result<SwitchLevel> {
    acrobot_control::hybrid::switch_level(params, q, r, period, u_max, samples, seed, grid, fixed).map_err(
        |e| match e {
            HybridError::InvalidSettings(m) => StudyError::bad("enter_level", m),
            e => StudyError::design("mpc-lqr", &e),
        },
    )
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
        let path = artifact(&options.trajectory);
        let traj = ReferenceTrajectory::load(&path).map_err(|e| StudyError::io(&path, e))?;
        let reference = Reference::new(&traj).map_err(|e| err(&e))?;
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
        let mpc = MpcSettings {
            horizon: options.horizon,
            period: options.period,
            q,
            r: options.r,
            terminal,
            u_max: options.u_max,
            max_time_s: options.max_time_s,
            ..Default::default()
        };
        mpc.validate().map_err(|e| err(&e))?;
        let o = &options;
        let switch = switch_level(
            &p,
            &o.lqr_q,
            o.lqr_r,
            o.period,
            o.u_max,
            o.basin_samples,
            o.basin_seed,
            o.basin_grid,
            o.enter_level,
        )?;
        let switcher = SwitcherSettings::new(switch.s, switch.level);
        switcher.validate().map_err(|e| err(&e))?;
        Ok(Self { options, reference, mpc, switch, switcher })
    }
}

/// The tracker of a robust hybrid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackerKind {
    Tvlqr,
    Mpc,
}

/// Options of the robust model-based hybrids (`tvlqr-lqr`, `mpc-lqr-robust`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustOptions {
    pub tracker: TrackerKind,
    /// The (reduced-torque) swing-up reference.
    pub trajectory: PathBuf,
    pub period: f64,
    /// The actuator limit the tracker and the LQR may use (the reference uses less).
    pub u_max: f64,
    /// Tracker weights (TVLQR: Q, R of the Riccati ODE; MPC: stage Q, R).
    pub q: [f64; 4],
    pub r: f64,
    /// MPC horizon and QP time cap (tracker `mpc` only).
    pub horizon: usize,
    pub max_time_s: f64,
    pub lqr_q: [f64; 4],
    pub lqr_r: f64,
    pub basin_samples: usize,
    pub basin_seed: u64,
    pub basin_grid: usize,
    /// A fixed c_in instead of the basin estimate.
    pub enter_level: Option<f64>,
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
            energy: EnergySettings::default(),
            fallback: FallbackSettings { threshold: ROBUST_FALLBACK_THRESHOLD, ..FallbackSettings::default() },
            estimator: Some(EstimatorSettings::default()),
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
    pub energy: EnergySwingUp,
    pub switch: SwitchLevel,
    pub switcher: SwitcherSettings,
}

impl RobustDesign {
    pub fn new(options: RobustOptions) -> Result<Self> {
        let name = match options.tracker {
            TrackerKind::Tvlqr => "tvlqr-lqr",
            TrackerKind::Mpc => "mpc-lqr-robust",
        };
        let err = |e: &dyn std::fmt::Display| StudyError::design(name, e);
        let path = artifact(&options.trajectory);
        let traj = ReferenceTrajectory::load(&path).map_err(|e| StudyError::io(&path, e))?;
        let reference = Reference::new(&traj).map_err(|e| err(&e))?;
        let p = *reference.params();
        let o = &options;
        positive("period", o.period)?;
        let q = diag_q(&o.q).map_err(|e| err(&e))?;
        let (mut tvlqr, mut mpc) = (None, None);
        match o.tracker {
            TrackerKind::Tvlqr => {
                let s = TvlqrSettings { q, r: o.r, u_max: o.u_max, ..Default::default() };
                tvlqr = Some(TvlqrController::new(reference.clone(), s).map_err(|e| err(&e))?);
            }
            TrackerKind::Mpc => {
                let terminal = Terminal::RiccatiSweep { extension_s: 10.0 };
                let (horizon, period, r, u_max, max_time_s) = (o.horizon, o.period, o.r, o.u_max, o.max_time_s);
                let m = MpcSettings { horizon, period, q, r, terminal, u_max, max_time_s, ..Default::default() };
                m.validate().map_err(|e| err(&e))?;
                mpc = Some(m);
            }
        }
        let energy = EnergySwingUp::new(p, EnergySettings { u_max: o.u_max, ..o.energy }).map_err(|e| err(&e))?;
        o.fallback.validate().map_err(|e| err(&e))?;
        if let Some(e) = &o.estimator {
            e.validate().map_err(|e| err(&e))?;
        }
        let (n, seed, grid) = (o.basin_samples, o.basin_seed, o.basin_grid);
        let switch = switch_level(&p, &o.lqr_q, o.lqr_r, o.period, o.u_max, n, seed, grid, o.enter_level)?;
        let switcher = SwitcherSettings::new(switch.s, switch.level);
        switcher.validate().map_err(|e| err(&e))?;
        Ok(Self { options, reference, tvlqr, mpc, energy, switch, switcher })
    }

    pub fn kind(&self) -> ControllerKind {
        match self.options.tracker {
            TrackerKind::Tvlqr => ControllerKind::TvlqrLqr,
            TrackerKind::Mpc => ControllerKind::MpcLqrRobust,
        }
    }

    /// A fresh controller: estimator → switcher(tracker-or-energy, LQR).
    pub fn build(&self) -> Result<Box<dyn Controller>> {
        let err = |e: &dyn std::fmt::Display| StudyError::design(self.kind().as_str(), e);
        let o = &self.options;
        let tracker: Box<dyn Controller> = match (&self.tvlqr, &self.mpc) {
            (Some(t), _) => Box::new(t.clone()),
            (None, Some(m)) => Box::new(MpcTracker::new(self.reference.clone(), m.clone()).map_err(|e| err(&e))?),
            (None, None) => return Err(StudyError::design(self.kind().as_str(), "no tracker")),
        };
        let swingup =
            TrackOrEnergy::new(self.reference.clone(), tracker, self.energy, o.fallback).map_err(|e| err(&e))?;
        let switcher = Switcher::new(self.switcher.clone()).map_err(|e| err(&e))?;
        let hybrid = HybridController::new(switcher, swingup, self.switch.lqr, o.u_max).map_err(|e| err(&e))?;
        Ok(match &o.estimator {
            Some(s) => {
                let s = EstimatorSettings { period: o.period, u_max: o.u_max, ..*s };
                Box::new(Estimated::new(StateEstimator::new(*self.reference.params(), s).map_err(|e| err(&e))?, hybrid))
            }
            None => Box::new(hybrid),
        })
    }
}

/// The RL hybrid, designed.
pub struct RlDesign {
    pub options: RlOptions,
    pub policies: RlPolicies,
    pub settings: RlHybridSettings,
}

impl RlDesign {
    pub fn new(options: RlOptions) -> Result<Self> {
        let (sw, ba) = (artifact(&options.swingup_policy), artifact(&options.balance_policy));
        let policies = RlPolicies::load(&sw, &ba)
            .map_err(|e| StudyError::design("rl", format!("{} and {}: {e}", sw.display(), ba.display())))?;
        let settings = RlHybridSettings {
            lqr_q: options.lqr_q,
            lqr_r: options.lqr_r,
            enter_level: options.enter_level,
            u_max: options.u_max,
            ..Default::default()
        };
        settings.validate().map_err(|e| StudyError::design("rl", e))?;
        Ok(Self { options, policies, settings })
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
            ControllerKind::Lqr => Self::lqr(LqrOptions::default(), AcrobotParams::default()),
            ControllerKind::TvlqrLqr => Self::robust(RobustOptions::with_tracker(TrackerKind::Tvlqr)),
            ControllerKind::MpcLqrRobust => Self::robust(RobustOptions::with_tracker(TrackerKind::Mpc)),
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
            Design::Rl(_) => ControllerKind::Rl,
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
            Design::Rl(d) => Ok(Box::new(d.policies.hybrid(&d.settings).map_err(|e| StudyError::design("rl", e))?)),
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
