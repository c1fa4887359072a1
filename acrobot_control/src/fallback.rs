//! A reference tracker with the energy swing-up as its fallback: the swing-up half of a
//! robust hybrid ([`crate::hybrid::HybridController`] decides when the upright LQR takes over).
//!
//! [`TrackOrEnergy`] runs the tracker (TVLQR or LTV-MPC of a swing-up reference x_ref(t),
//! t ∈ [t_0, T]) while it follows the reference, and hands over for good (until
//! [`Controller::reset`]) to [`crate::energy::EnergySwingUp`] when it has **lost** it:
//!
//! ```text
//! e(t)  = wrap(x − x_ref(t))                                  (x_ref held at the goal after T)
//! lost  ⇔  max_i w_i |e_i(t)| > threshold     (t ≤ T + grace)
//!       or  t > T + grace                      (not captured by the stabilizer in time)
//! ```
//!
//! The energy law pumps E toward E(x*) from wherever the tracker left the state, so a failed
//! attempt is followed by another swing-up (within a 30 s run: the energy swing-up reaches the
//! capture region in 5–13 s from near hanging, see [`crate::energy`]). Once the stabilizer has
//! captured the state the switcher no longer calls this controller; if the stabilizer lets
//! go (the switcher's exit set), the swing-up resumes here, with the energy law if the
//! reference time is over.
//!
//! **Status**: while the energy law answers, the status is [`SolverStatus::Fallback`] (the answer
//! is the fallback's, not the tracker's), so the run's metrics count the fallback steps
//! (`non_ok_steps` in process; the bag's `fallback_steps` over DDS, where the `tvlqr` node's
//! `/<node>/status` and the switcher's `/acrobot/status` carry it).
//!
//! Inputs: a non-finite state or time never panics; it is passed to the active controller,
//! whose finite fallback and status are returned.

use acrobot_sim::metrics::state_error;
use acrobot_sim::model::State;
use acrobot_sim::{Control, Controller, Mode, SolverStatus};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::energy::EnergySwingUp;
use crate::reference::Reference;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum FallbackError {
    #[error("invalid fallback settings: {0}")]
    InvalidSettings(String),
}

/// When the tracker counts as lost.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallbackSettings {
    /// Weights w of the error components (θ1, θ2 [1/rad], ω1, ω2 [s/rad]), each ≥ 0.
    pub error_weights: [f64; 4],
    /// Lost when max_i w_i |e_i| exceeds this (> 0).
    pub threshold: f64,
    /// Time after the reference's end the stabilizer has to capture the state [s] (≥ 0).
    pub grace_s: f64,
}

impl Default for FallbackSettings {
    /// w = (1, 1, 0.25, 0.25), threshold 1 (1 rad of angle or 4 rad/s of velocity error),
    /// 2 s of grace.
    fn default() -> Self {
        Self { error_weights: [1.0, 1.0, 0.25, 0.25], threshold: 1.0, grace_s: 2.0 }
    }
}

impl FallbackSettings {
    /// Every field checked; the error names the bad one.
    pub fn validate(&self) -> Result<(), FallbackError> {
        for (i, w) in self.error_weights.iter().enumerate() {
            if !(w.is_finite() && *w >= 0.0) {
                return Err(FallbackError::InvalidSettings(format!(
                    "error_weights[{i}] = {w} must be finite and >= 0"
                )));
            }
        }
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            let msg = format!("threshold = {} must be finite and > 0", self.threshold);
            return Err(FallbackError::InvalidSettings(msg));
        }
        if !(self.grace_s.is_finite() && self.grace_s >= 0.0) {
            return Err(FallbackError::InvalidSettings(format!("grace_s = {} must be finite and >= 0", self.grace_s)));
        }
        Ok(())
    }
}

/// Tracker of a reference, energy swing-up once the tracker has lost it.
pub struct TrackOrEnergy<T: Controller> {
    reference: Reference,
    tracker: T,
    energy: EnergySwingUp,
    settings: FallbackSettings,
    lost_at: Option<f64>,
}

impl<T: Controller> TrackOrEnergy<T> {
    /// `reference` is the one `tracker` follows (only its x_ref(t) and T are used here).
    pub fn new(
        reference: Reference,
        tracker: T,
        energy: EnergySwingUp,
        settings: FallbackSettings,
    ) -> Result<Self, FallbackError> {
        settings.validate()?;
        Ok(Self { reference, tracker, energy, settings, lost_at: None })
    }

    pub fn settings(&self) -> &FallbackSettings {
        &self.settings
    }
    /// When the tracker was declared lost (None: still tracking).
    pub fn lost_at(&self) -> Option<f64> {
        self.lost_at
    }
    pub fn tracker(&self) -> &T {
        &self.tracker
    }

    /// max_i w_i |e_i(t)|; ∞ for a non-finite state or time.
    pub fn tracking_error(&self, t: f64, x: &State) -> f64 {
        if !t.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return f64::INFINITY;
        }
        let e = state_error(x, &self.reference.x(t));
        e.iter().zip(&self.settings.error_weights).map(|(e, w)| w * e.abs()).fold(0.0, f64::max)
    }

    fn is_lost(&self, t: f64, x: &State) -> bool {
        if !t.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return false;
        }
        t > self.reference.t_end() + self.settings.grace_s || self.tracking_error(t, x) > self.settings.threshold
    }
}

impl<T: Controller> Controller for TrackOrEnergy<T> {
    fn control(&mut self, t: f64, x: &State) -> Control {
        if self.lost_at.is_none() && self.is_lost(t, x) {
            self.lost_at = Some(t);
        }
        let c = match self.lost_at {
            // The energy law's answer is the fallback's: said so, unless the input was rejected.
            Some(_) => {
                let c = self.energy.control(t, x);
                if c.status.is_ok() {
                    c.with_status(SolverStatus::Fallback, c.solve_time_s)
                } else {
                    c
                }
            }
            None => self.tracker.control(t, x),
        };
        Control { mode: Mode::Swingup, ..c }
    }
    fn reset(&mut self) {
        self.lost_at = None;
        self.tracker.reset();
        self.energy.reset();
    }
    fn name(&self) -> &str {
        "track_or_energy"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::EnergySettings;
    use crate::trajectory::{Hold, ReferenceTrajectory};
    use acrobot_sim::{AcrobotParams, FnController};

    fn hanging_reference() -> Reference {
        let t: Vec<f64> = (0..=10).map(|k| k as f64 * 0.1).collect();
        let (x, u, hold) = (vec![[0.0; 4]; 11], vec![0.0; 10], Hold::Zoh);
        let (params, solver) = (AcrobotParams::default(), serde_json::Value::Null);
        let traj = ReferenceTrajectory { t, x, u, hold, params, solver };
        Reference::new(&traj).unwrap()
    }

    fn controller() -> TrackOrEnergy<FnController<impl FnMut(f64, &State) -> f64 + Send>> {
        let energy = EnergySwingUp::new(AcrobotParams::default(), EnergySettings::default()).unwrap();
        let tracker = FnController::new("const", |_t, _x: &State| 0.25);
        TrackOrEnergy::new(hanging_reference(), tracker, energy, FallbackSettings::default()).unwrap()
    }

    #[test]
    fn tracks_until_the_error_or_the_time_runs_out() {
        let mut c = controller();
        let first = c.control(0.0, &State::new(0.5, 0.0, 0.0, 0.0));
        assert_eq!((first.u, first.status), (0.25, SolverStatus::NotApplicable));
        assert_eq!(c.lost_at(), None);
        // 1.2 rad away: lost, for good.
        let out = c.control(0.1, &State::new(1.2, 0.0, 0.0, 0.0));
        assert_eq!(c.lost_at(), Some(0.1));
        assert_eq!(out.mode, Mode::Swingup);
        assert_eq!(out.status, SolverStatus::Fallback, "the fallback's answer says so");
        assert_ne!(out.u, 0.25);
        assert_ne!(c.control(0.2, &State::zeros()).u, 0.25);
        c.reset();
        assert_eq!(c.control(0.0, &State::zeros()).u, 0.25);
        // Past T + grace = 3 s without capture: lost.
        assert_eq!(c.control(2.9, &State::zeros()).u, 0.25);
        c.reset();
        c.control(3.1, &State::zeros());
        assert_eq!(c.lost_at(), Some(3.1));
    }

    #[test]
    fn bad_input_and_settings_are_handled() {
        let mut c = controller();
        let out = c.control(0.0, &State::new(f64::NAN, 0.0, 0.0, 0.0));
        assert!(out.u.is_finite());
        assert_eq!(c.lost_at(), None);
        assert!(c.tracking_error(f64::NAN, &State::zeros()).is_infinite());
        let d = FallbackSettings::default();
        for (s, field) in [
            (FallbackSettings { threshold: 0.0, ..d }, "threshold"),
            (FallbackSettings { grace_s: f64::NAN, ..d }, "grace_s"),
            (FallbackSettings { error_weights: [1.0, -1.0, 0.0, 0.0], ..d }, "error_weights[1]"),
        ] {
            let msg = s.validate().unwrap_err().to_string();
            assert!(msg.contains(field), "{msg} does not name {field}");
        }
    }
}
