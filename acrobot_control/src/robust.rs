//! The pieces of the robust TVLQR hybrid (`tvlqr-lqr`) that are built in one place, so the
//! study's design (`acrobot_study::design::RobustDesign`) and the DDS nodes (`acrobot_ros::nodes`,
//! the `tvlqr` and `estimator` kinds) compose the same controller from the same settings:
//!
//! ```text
//! estimator (x̃ from the measurement)  →  switcher ( TrackOrEnergy(TVLQR, energy) ,  LQR )
//! ```
//!
//! * [`tvlqr`]: the TVLQR of the reference x_ref(t), Q = diag(q), R = r, |u| ≤ u_max, terminal
//!   cost from the upright LQR's S ([`crate::tvlqr`]);
//! * [`energy`]: the energy swing-up on the reference's model, limited to u_max, with the robust
//!   gains [`ENERGY_GAINS`] by default ([`energy_settings`]);
//! * [`track_or_energy`]: the tracker with its recovery path once it has lost the reference
//!   (max_i w_i |e_i| > [`FALLBACK_THRESHOLD`] by default, [`fallback_settings`]): the energy law
//!   after a loss on the way up, else a brake to rest hanging down and the reference re-timed
//!   there ([`crate::fallback::RecoverySettings`]);
//! * [`estimator`]: the velocity observer / delay predictor at the control period and u_max.
//!
//! In process the estimator wraps the whole hybrid ([`crate::estimator::Estimated`]); over DDS it
//! is its own node that publishes the estimated joint state every other node of the hybrid reads,
//! taking the applied torque of the previous period from the joint state's effort.

use acrobot_sim::AcrobotParams;
use acrobot_sim::Controller;
use thiserror::Error;

use crate::energy::{EnergySettings, EnergySwingUp};
use crate::estimator::{EstimatorSettings, StateEstimator};
use crate::fallback::{FallbackSettings, TrackOrEnergy};
use crate::lqr::diag_q;
use crate::reference::Reference;
use crate::tvlqr::{TvlqrController, TvlqrSettings};

/// The reduced-torque swing-up reference of the robust hybrids (relative to the repository
/// root): T = 7 s, N = 140, |u_ref| ≤ 4.25 N·m (the OCP at T = 5 s has no solution with
/// |u| ≤ 4.25; T = 6 s has one, but scored lower on the model criterion: 0.62 against 0.71 for
/// T = 7 s).
pub const TRAJECTORY: &str = "trajectories/swingup_T7_N140_u4.25.json";

/// The robust hybrids' fallback threshold: chosen on the model criterion (0.6: 0.735,
/// 1: 0.714, 2: 0.714, no fallback: 0.683).
pub const FALLBACK_THRESHOLD: f64 = 0.6;

/// The robust hybrids' energy fallback: PFL gains on θ2 (k_p, k_d), stiffer than the energy
/// law's default (15, 1.5), so the fallback's θ2 holds closer to 0 while the plant's energy (not
/// the model's) decides the orbit. Chosen on the model criterion of `tvlqr-lqr`, and checked on
/// two other level grids so as not to tune on the protocol's 21 levels
/// (`ROBUST_SCAN_LEVELS=N cargo run --release -p acrobot_study --example robust_scan -- tvlqr-lqr
/// '{"energy":{"k_p":K_P,"k_d":K_D}}' model`, 2026-12-17), successes of the model runs:
///
/// | (k_p, k_d) | 17 levels (153 runs) | 21 (189) | 25 (225) |
/// |---|---|---|---|
/// | (15, 1.5), before | 108 | 139 (73.5 %) | 164 |
/// | **(20, 2.0)** | **109** | **142 (75.1 %)** | **164** |
/// | (25, 2.5) | 110 | 141 | 160 |
///
/// (20, 2) is the only one not below the old gains on any grid; the gain is small (+4 of 567
/// runs over the three grids), so it is a margin, not a cure: the runs that still fail lose
/// the reference on the final approach (m2, I2, m2·lc2 beyond about ±10 %) or stick-slip in
/// the LQR (cf1 > 0.06).
pub const ENERGY_GAINS: (f64, f64) = (20.0, 2.0);

/// Why a piece of the robust hybrid could not be built: the message names the setting.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RobustError {
    #[error("{field}: {reason}")]
    Bad { field: &'static str, reason: String },
}

fn bad(field: &'static str) -> impl Fn(&dyn std::fmt::Display) -> RobustError {
    move |e| RobustError::Bad { field, reason: e.to_string() }
}

/// The energy fallback's settings of the robust hybrids: the energy law's defaults with the
/// θ2 gains [`ENERGY_GAINS`].
pub fn energy_settings() -> EnergySettings {
    EnergySettings { k_p: ENERGY_GAINS.0, k_d: ENERGY_GAINS.1, ..EnergySettings::default() }
}

/// When the robust hybrids' tracker counts as lost: the defaults with [`FALLBACK_THRESHOLD`].
pub fn fallback_settings() -> FallbackSettings {
    FallbackSettings { threshold: FALLBACK_THRESHOLD, ..FallbackSettings::default() }
}

/// The TVLQR of `reference` with Q = diag(`q`), R = `r`, |u| ≤ `u_max` (the other settings at
/// their defaults: S_f from the upright LQR, 20 RK4 steps per knot interval), solved once.
pub fn tvlqr(reference: &Reference, q: &[f64; 4], r: f64, u_max: f64) -> Result<TvlqrController, RobustError> {
    let q = diag_q(q).map_err(|e| bad("q")(&e))?;
    let s = TvlqrSettings { q, r, u_max, ..Default::default() };
    TvlqrController::new(reference.clone(), s).map_err(|e| bad("tvlqr")(&e))
}

/// The energy swing-up on the model `params` with `settings`, limited to `u_max`.
pub fn energy(params: &AcrobotParams, settings: &EnergySettings, u_max: f64) -> Result<EnergySwingUp, RobustError> {
    EnergySwingUp::new(*params, EnergySettings { u_max, ..*settings }).map_err(|e| bad("energy")(&e))
}

/// The swing-up half: `tracker` of `reference`, the energy law once it has lost it.
pub fn track_or_energy<T: Controller>(
    reference: &Reference,
    tracker: T,
    energy: EnergySwingUp,
    fallback: &FallbackSettings,
) -> Result<TrackOrEnergy<T>, RobustError> {
    TrackOrEnergy::new(reference.clone(), tracker, energy, *fallback).map_err(|e| bad("fallback")(&e))
}

/// The state estimator on the model `params` with `settings` at the control `period`, its
/// recorded torques clamped to `u_max`.
pub fn estimator(
    params: &AcrobotParams,
    settings: &EstimatorSettings,
    period: f64,
    u_max: f64,
) -> Result<StateEstimator, RobustError> {
    StateEstimator::new(*params, EstimatorSettings { period, u_max, ..*settings }).map_err(|e| bad("estimator")(&e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{Hold, ReferenceTrajectory};
    use acrobot_sim::State;

    fn reference() -> Reference {
        let t: Vec<f64> = (0..=10).map(|k| k as f64 * 0.1).collect();
        let (x, u, hold) = (vec![[0.0; 4]; 11], vec![0.0; 10], Hold::Zoh);
        let traj =
            ReferenceTrajectory { t, x, u, hold, params: AcrobotParams::default(), solver: serde_json::Value::Null };
        Reference::new(&traj).unwrap()
    }

    #[test]
    fn bad_settings_name_the_field() {
        let r = reference();
        let e = tvlqr(&r, &[1.0, f64::NAN, 1.0, 1.0], 1.0, 5.0).unwrap_err().to_string();
        assert!(e.starts_with("q:"), "{e}");
        let e = tvlqr(&r, &[1.0; 4], -1.0, 5.0).unwrap_err().to_string();
        assert!(e.starts_with("tvlqr:"), "{e}");
        let s = EnergySettings { k_p: -1.0, ..energy_settings() };
        let e = energy(&AcrobotParams::default(), &s, 5.0).unwrap_err().to_string();
        assert!(e.starts_with("energy:") && e.contains("k_p"), "{e}");
        let en = energy(&AcrobotParams::default(), &energy_settings(), 5.0).unwrap();
        let t = tvlqr(&r, &[1.0; 4], 1.0, 5.0).unwrap();
        let f = FallbackSettings { threshold: 0.0, ..fallback_settings() };
        let e = track_or_energy(&r, t, en, &f).err().expect("refused").to_string();
        assert!(e.starts_with("fallback:") && e.contains("threshold"), "{e}");
        let s = EstimatorSettings { delay_s: -1.0, ..Default::default() };
        let e = estimator(&AcrobotParams::default(), &s, 0.02, 5.0).unwrap_err().to_string();
        assert!(e.starts_with("estimator:") && e.contains("delay_s"), "{e}");
        let e = estimator(&AcrobotParams::default(), &EstimatorSettings::default(), 0.0, 5.0).unwrap_err().to_string();
        assert!(e.contains("period"), "{e}");
    }

    #[test]
    fn the_settings_are_the_robust_ones_and_the_period_is_the_callers() {
        assert_eq!((energy_settings().k_p, energy_settings().k_d), ENERGY_GAINS);
        assert_eq!(fallback_settings().threshold, FALLBACK_THRESHOLD);
        let est = estimator(&AcrobotParams::default(), &EstimatorSettings::default(), 0.05, 4.0).unwrap();
        assert_eq!((est.settings().period, est.settings().u_max), (0.05, 4.0));
        let en = energy(&AcrobotParams::default(), &energy_settings(), 4.0).unwrap();
        let mut c =
            track_or_energy(&reference(), tvlqr(&reference(), &[1.0; 4], 1.0, 4.0).unwrap(), en, &fallback_settings())
                .unwrap();
        assert!(c.control(0.0, &State::zeros()).u.is_finite());
    }
}
