//! A reference tracker with a recovery path: the swing-up half of a robust hybrid
//! ([`crate::hybrid::HybridController`] decides when the upright LQR takes over).
//!
//! [`TrackOrEnergy`] runs the tracker (TVLQR or LTV-MPC of a swing-up reference x_ref(τ),
//! τ ∈ [t_0, T], on the reference clock τ = t − c with c = 0 at first) while it follows the
//! reference, and declares it **lost** when
//!
//! ```text
//! e(τ)  = wrap(x − x_ref(τ))                                  (x_ref held at the goal after T)
//! lost  ⇔  max_i w_i |e_i(τ)| > threshold     (τ ≤ T + grace)
//!       or  τ > T + grace                      (not captured by the stabilizer in time)
//! ```
//!
//! **Recovery** ([`RecoverySettings`], on by default). Once lost, the phases ([`Phase`]) are
//!
//! ```text
//! tracking / retimed ──lost──▶ energy ──(t ≥ t_E, x ∉ region)──▶ braking
//!        ▲                                                          │
//!        └──── retime: c := t − t_0 (x at rest hanging down) ◀─────┘
//!
//! t_E = t_lost + energy_window   if lost by the tracking error at τ ≤ T and t − t_a ≥ energy_from
//!                                (on the way up; t_a: the first call or the last re-time)
//! t_E = t_lost                   otherwise (lost at the start of the attempt — also the first call
//!                                of a brain restarted late —, after T: a fall from the goal, or
//!                                the reference ran out)
//! ```
//!
//! * **energy**: the energy swing-up ([`crate::energy::EnergySwingUp`]) until t_E (t_lost: the
//!   time of the loss, or c + T + grace when the reference ran out, so it does not depend on
//!   when this controller was first asked). It is the better choice after a loss on the way up,
//!   where the state already carries much of the upright energy: on the robustness protocol's
//!   model-error runs the energy law catches up to 16 s after the loss and any shorter window
//!   loses runs (measured, BENCHMARKS.md "Recovery after a fall"). A loss at the start (the
//!   state was never near the reference, e.g. a start far from rest), after T (a fall from the
//!   goal before the stabilizer took it) or a reference that ran out (the arm fell after the
//!   capture, or a brain restarted late) brakes at once;
//! * **braking**: outside the capture region (`UprightRegion`, the switcher's gate) the elbow
//!   brakes with the saturated damper
//!
//!   ```text
//!   u = sat(−k_b ω2, ±u_b),     Ė = ω2 u − b1 ω1² − b2 ω2² − (Coulomb) ≤ −min(k_b ω2², u_b |ω2|) ≤ 0
//!   ```
//!
//!   (E the plant's total energy; Ė = ω2 u on the passive plant, whatever the model error, so
//!   the brake removes energy on every plant of the robustness protocol). By LaSalle, E stops
//!   decreasing only where ω2 ≡ 0 with u = 0, i.e. at an equilibrium; the upright ones are
//!   unstable, so the arm comes to rest hanging down. A stiff brake (large k_b) locks the elbow
//!   (ω2 → 0 while the arm swings as one pendulum) and removes energy slowly, so k_b is moderate;
//! * **retimed**: at rest hanging down (|wrap θ1|, |wrap θ2| ≤ rest_angle, |ω1|, |ω2| ≤
//!   rest_velocity) the reference clock restarts, c := t − t_0, and the tracker (reset: no warm
//!   start across the jump) swings up again from where the reference starts, hanging down at
//!   rest. Hanging at rest is checked in every lost phase, so a brain restarted while the arm
//!   hangs still re-times at once.
//!
//! A re-timed attempt that loses the reference again goes around the loop again. With recovery
//! off ([`RecoverySettings::enabled`] = false) the energy law answers for good once lost (the
//! behaviour before issue 16).
//!
//! Once the stabilizer has captured the state the switcher no longer calls this controller in
//! process; over DDS the candidate node answers every state, so the phase changes are functions
//! of (t, x) and the phase alone (no call counting), and the loss time of a reference that ran
//! out is c + T + grace, not the time of the call that noticed it.
//!
//! **Status**: every answer carries its [`Phase`] (`Control::phase`); while the energy law or
//! the brake answers, the status is [`SolverStatus::Fallback`] (the answer is the fallback's,
//! not the tracker's), so the run's metrics count the fallback steps (`non_ok_steps` in
//! process; the bag's `fallback_steps` over DDS, where the `tvlqr` node's `/<node>/status` and
//! the switcher's `/acrobot/status` carry it) and the steps per phase (`phase_steps`).
//!
//! Inputs: a non-finite state or time never panics and changes no phase; it is passed to the
//! active law, whose finite fallback and status are returned (the brake answers 0).

use acrobot_sim::metrics::{state_error, UprightRegion};
use acrobot_sim::model::{wrap_angle, State};
use acrobot_sim::{Control, Controller, Mode, Phase, SolverStatus};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::energy::EnergySwingUp;
use crate::reference::Reference;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum FallbackError {
    #[error("invalid fallback settings: {0}")]
    InvalidSettings(String),
}

/// What happens after the tracker has lost the reference (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoverySettings {
    /// Brake to rest and re-time the reference (false: the energy law for good once lost).
    pub enabled: bool,
    /// How long the energy swing-up answers after a loss before the brake may take over [s] (≥ 0),
    /// when the loss was a tracking error at least `energy_from_s` into the attempt (since the
    /// first call or the last re-time) and at reference time τ ≤ T (on the way up); other losses
    /// (at the start, after T, or the reference ran out) brake at once.
    pub energy_window_s: f64,
    /// The time into the attempt from which a loss is followed by the energy swing-up first [s] (≥ 0).
    pub energy_from_s: f64,
    /// Brake gain k_b of u = sat(−k_b ω2, ±u_b) [N·m·s/rad] (> 0).
    pub brake_gain: f64,
    /// Brake torque limit u_b [N·m] (> 0; the torque is also limited by the tracker's u_max).
    pub brake_u_max: f64,
    /// At rest hanging down: |wrap θ1|, |wrap θ2| ≤ rest_angle [rad] (> 0) …
    pub rest_angle: f64,
    /// … and |ω1|, |ω2| ≤ rest_velocity [rad/s] (> 0).
    pub rest_velocity: f64,
}

impl Default for RecoverySettings {
    /// Recovery on; after a loss on the way up (3 s ≤ τ ≤ T) 15 s of energy swing-up first; brake
    /// k_b = 1, |u| ≤ 5; at rest within 0.2 rad and 0.4 rad/s. Chosen by measurement
    /// (`robust_scan`, BENCHMARKS.md "Recovery after a fall"): k_b = 1 brakes every one of 12
    /// starts ±1.5 to rest (k_b ≥ 5 locks the elbow, the energy then leaves slowly: 3 of 12);
    /// an energy window below 15 s loses model-criterion runs of the robustness protocol
    /// (4 s: 0.688, 8 s: 0.730, 12 s: 0.746, 15 s: 0.751 = without recovery), whose energy
    /// catches come up to 16 s after the loss; energy_from = 3 s is the latest that keeps them
    /// (4 s: 0.741, 5 s: 0.714), and the later, the more perturbed starts the brake recovers.
    fn default() -> Self {
        Self {
            enabled: true,
            energy_window_s: 15.0,
            energy_from_s: 3.0,
            brake_gain: 1.0,
            brake_u_max: 5.0,
            rest_angle: 0.2,
            rest_velocity: 0.4,
        }
    }
}

impl RecoverySettings {
    /// The behaviour before issue 16: the energy law for good once lost.
    pub fn off() -> Self {
        Self { enabled: false, ..Self::default() }
    }

    /// Every field checked; the error names the bad one.
    pub fn validate(&self) -> Result<(), FallbackError> {
        let bad = |m: String| Err(FallbackError::InvalidSettings(m));
        for (name, v) in [("energy_window_s", self.energy_window_s), ("energy_from_s", self.energy_from_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("recovery.{name} = {v} must be finite and >= 0"));
            }
        }
        for (name, v) in [
            ("brake_gain", self.brake_gain),
            ("brake_u_max", self.brake_u_max),
            ("rest_angle", self.rest_angle),
            ("rest_velocity", self.rest_velocity),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("recovery.{name} = {v} must be finite and > 0"));
            }
        }
        Ok(())
    }

    /// Hanging down at rest within the tolerances (false for a non-finite state).
    pub fn at_rest(&self, x: &State) -> bool {
        x.iter().all(|v| v.is_finite())
            && wrap_angle(x[0]).abs() <= self.rest_angle
            && wrap_angle(x[1]).abs() <= self.rest_angle
            && x[2].abs() <= self.rest_velocity
            && x[3].abs() <= self.rest_velocity
    }

    /// The brake u = sat(−k_b ω2, ±min(u_b, u_max)); 0 for a non-finite ω2.
    pub fn brake(&self, x: &State, u_max: f64) -> f64 {
        let lim = self.brake_u_max.min(u_max);
        let u = -self.brake_gain * x[3];
        if u.is_finite() {
            u.clamp(-lim, lim)
        } else {
            0.0
        }
    }
}

/// When the tracker counts as lost, and what follows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallbackSettings {
    /// Weights w of the error components (θ1, θ2 [1/rad], ω1, ω2 [s/rad]), each ≥ 0.
    pub error_weights: [f64; 4],
    /// Lost when max_i w_i |e_i| exceeds this (> 0).
    pub threshold: f64,
    /// Time after the reference's end the stabilizer has to capture the state [s] (≥ 0).
    pub grace_s: f64,
    /// Brake, re-time, or the energy law once lost.
    pub recovery: RecoverySettings,
}

impl Default for FallbackSettings {
    /// w = (1, 1, 0.25, 0.25), threshold 1 (1 rad of angle or 4 rad/s of velocity error),
    /// 2 s of grace, the default recovery.
    fn default() -> Self {
        Self {
            error_weights: [1.0, 1.0, 0.25, 0.25],
            threshold: 1.0,
            grace_s: 2.0,
            recovery: RecoverySettings::default(),
        }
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
        self.recovery.validate()
    }
}

/// Tracker of a reference; once it has lost it, the energy swing-up, the brake and the re-timed
/// reference (see the module docs).
pub struct TrackOrEnergy<T: Controller> {
    reference: Reference,
    tracker: T,
    energy: EnergySwingUp,
    settings: FallbackSettings,
    region: UprightRegion,
    phase: Phase,
    /// The reference clock's origin c: τ = t − c.
    clock0: f64,
    lost_at: Option<f64>,
    /// Until when the energy law answers after the last loss.
    energy_until: f64,
    /// When the current attempt began: the first call, or the last re-time.
    started: Option<f64>,
    retimes: usize,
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
        let region = UprightRegion::default();
        Ok(Self {
            reference,
            tracker,
            energy,
            settings,
            region,
            phase: Phase::Tracking,
            clock0: 0.0,
            lost_at: None,
            energy_until: 0.0,
            started: None,
            retimes: 0,
        })
    }

    pub fn settings(&self) -> &FallbackSettings {
        &self.settings
    }
    /// When the tracker was last declared lost (None: tracking since the start or the last re-time).
    pub fn lost_at(&self) -> Option<f64> {
        self.lost_at
    }
    pub fn tracker(&self) -> &T {
        &self.tracker
    }
    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// The reference clock's origin c (τ = t − c; 0 until the first re-time).
    pub fn clock_origin(&self) -> f64 {
        self.clock0
    }
    /// How many times the reference clock was restarted.
    pub fn retimes(&self) -> usize {
        self.retimes
    }

    /// max_i w_i |e_i| against x_ref(t − c); ∞ for a non-finite state or time.
    pub fn tracking_error(&self, t: f64, x: &State) -> f64 {
        if !t.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return f64::INFINITY;
        }
        let e = state_error(x, &self.reference.x(t - self.clock0));
        e.iter().zip(&self.settings.error_weights).map(|(e, w)| w * e.abs()).fold(0.0, f64::max)
    }

    /// The loss time if the tracker has lost the reference at (t, x) (the reference's end plus
    /// grace when it ran out, else t) and until when the energy law answers after it.
    fn loss(&self, t: f64, x: &State) -> Option<(f64, f64)> {
        let end = self.clock0 + self.reference.t_end() + self.settings.grace_s;
        let r = &self.settings.recovery;
        if t > end {
            Some((end, end))
        } else if self.tracking_error(t, x) > self.settings.threshold {
            // On the way up: not at the start of the attempt (which is also the first call of a controller
            // started late, e.g. a restarted brain), and not after the reference's end (a fall from the goal).
            let tau = t - self.clock0;
            let into = self.started.map_or(0.0, |s| t - s);
            let late = into >= r.energy_from_s && tau <= self.reference.t_end();
            Some((t, if late { t + r.energy_window_s } else { t }))
        } else {
            None
        }
    }

    /// The phase change at (t, x), if any (finite input only).
    fn advance(&mut self, t: f64, x: &State) {
        let r = self.settings.recovery;
        self.started.get_or_insert(t);
        match self.phase {
            Phase::Tracking | Phase::Retimed => {
                if let Some((at, until)) = self.loss(t, x) {
                    self.lost_at = Some(at);
                    self.energy_until = until;
                    self.phase = Phase::Energy;
                }
            }
            Phase::Energy | Phase::Braking => {}
        }
        if !r.enabled || !matches!(self.phase, Phase::Energy | Phase::Braking) {
            return;
        }
        if r.at_rest(x) {
            self.clock0 = t - self.reference.t_start();
            self.lost_at = None;
            self.started = Some(t);
            self.phase = Phase::Retimed;
            self.retimes += 1;
            self.tracker.reset();
        } else if self.phase == Phase::Energy && t >= self.energy_until && !self.region.contains(x) {
            self.phase = Phase::Braking;
        }
    }
}

impl<T: Controller> Controller for TrackOrEnergy<T> {
    fn control(&mut self, t: f64, x: &State) -> Control {
        if t.is_finite() && x.iter().all(|v| v.is_finite()) {
            self.advance(t, x);
        }
        let fallback = |c: Control| {
            // The fallback's answer is said so, unless the input was rejected.
            if c.status.is_ok() {
                c.with_status(SolverStatus::Fallback, c.solve_time_s)
            } else {
                c
            }
        };
        let c = match self.phase {
            Phase::Tracking => self.tracker.control(t, x),
            Phase::Retimed => self.tracker.control(t - self.clock0, x),
            Phase::Energy => fallback(self.energy.control(t, x)),
            Phase::Braking => {
                if x.iter().all(|v| v.is_finite()) {
                    fallback(Control::new(self.settings.recovery.brake(x, self.energy.u_max()), Mode::Swingup))
                } else {
                    Control::new(0.0, Mode::Swingup).with_status(SolverStatus::InvalidInput, 0.0)
                }
            }
        };
        Control { mode: Mode::Swingup, ..c }.with_phase(self.phase)
    }
    fn reset(&mut self) {
        self.phase = Phase::Tracking;
        self.clock0 = 0.0;
        self.lost_at = None;
        self.energy_until = 0.0;
        self.started = None;
        self.retimes = 0;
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

    /// A tracker that answers 0.25 and remembers the last time it was asked.
    fn controller_with(
        recovery: RecoverySettings,
    ) -> TrackOrEnergy<FnController<impl FnMut(f64, &State) -> f64 + Send>> {
        let energy = EnergySwingUp::new(AcrobotParams::default(), EnergySettings::default()).unwrap();
        let tracker = FnController::new("const", |t: f64, _x: &State| 0.25 + 0.0 * t);
        let settings = FallbackSettings { recovery, ..FallbackSettings::default() };
        TrackOrEnergy::new(hanging_reference(), tracker, energy, settings).unwrap()
    }

    #[test]
    fn without_recovery_the_energy_law_answers_for_good() {
        let mut c = controller_with(RecoverySettings::off());
        let first = c.control(0.0, &State::new(0.5, 0.0, 0.0, 0.0));
        assert_eq!((first.u, first.status, first.phase), (0.25, SolverStatus::NotApplicable, Some(Phase::Tracking)));
        assert_eq!(c.lost_at(), None);
        // 1.2 rad away: lost, for good.
        let out = c.control(0.1, &State::new(1.2, 0.0, 0.0, 0.0));
        assert_eq!(c.lost_at(), Some(0.1));
        assert_eq!((out.mode, out.phase), (Mode::Swingup, Some(Phase::Energy)));
        assert_eq!(out.status, SolverStatus::Fallback, "the fallback's answer says so");
        assert_ne!(out.u, 0.25);
        assert_ne!(c.control(0.2, &State::zeros()).u, 0.25, "no re-time without recovery");
        c.reset();
        assert_eq!(c.control(0.0, &State::zeros()).u, 0.25);
        // Past T + grace = 3 s without capture: lost, at T + grace whenever it is noticed.
        assert_eq!(c.control(2.9, &State::zeros()).u, 0.25);
        c.reset();
        c.control(3.1, &State::zeros());
        assert_eq!(c.lost_at(), Some(3.0));
    }

    #[test]
    fn lost_then_energy_then_brake_then_retimed() {
        let swinging = State::new(1.2, 0.3, 0.5, 2.0);
        // Lost before energy_from (3 s): the brake at once.
        let mut c = controller_with(RecoverySettings::default());
        assert_eq!(c.control(0.5, &swinging).phase, Some(Phase::Braking));
        let r = RecoverySettings { energy_window_s: 1.0, energy_from_s: 0.0, ..RecoverySettings::default() };
        let mut c = controller_with(r);
        let out = c.control(0.5, &swinging);
        assert_eq!((out.phase, out.status, c.lost_at()), (Some(Phase::Energy), SolverStatus::Fallback, Some(0.5)));
        // Still inside the energy window.
        assert_eq!(c.control(1.4, &swinging).phase, Some(Phase::Energy));
        // Window over, outside the capture region: the brake, u = sat(−k_b ω2).
        let out = c.control(1.5, &swinging);
        assert_eq!((out.phase, out.status), (Some(Phase::Braking), SolverStatus::Fallback));
        assert_eq!(out.u, (-r.brake_gain * swinging[3]).clamp(-r.brake_u_max, r.brake_u_max));
        assert!(out.u * swinging[3] < 0.0, "the brake removes energy: u ω2 < 0");
        let fast = State::new(1.2, 0.3, 0.5, -10.0);
        assert_eq!(c.control(1.6, &fast).u, r.brake_u_max, "the brake is saturated");
        // At rest hanging down: the clock restarts there and the tracker answers again.
        let rest = State::new(0.05, -0.05, 0.1, -0.1);
        let out = c.control(2.0, &rest);
        assert_eq!((out.phase, out.u, out.status), (Some(Phase::Retimed), 0.25, SolverStatus::NotApplicable));
        assert_eq!((c.clock_origin(), c.retimes(), c.lost_at()), (2.0, 1, None));
        // The re-timed reference runs out at c + T + grace = 5 s: lost then, and (outside the region)
        // the brake at once.
        assert_eq!(c.control(4.9, &rest).phase, Some(Phase::Retimed));
        assert_eq!(c.control(5.1, &swinging).phase, Some(Phase::Braking));
        assert_eq!(c.lost_at(), Some(5.0));
        c.reset();
        assert_eq!((c.phase(), c.clock_origin(), c.retimes()), (Phase::Tracking, 0.0, 0));
    }

    #[test]
    fn no_brake_inside_the_capture_region_and_rest_retimes_at_once() {
        let r = RecoverySettings { energy_window_s: 0.0, ..RecoverySettings::default() };
        let mut c = controller_with(r);
        let near_upright = State::new(std::f64::consts::PI - 0.05, 0.05, 0.1, 0.1);
        assert_eq!(c.control(0.0, &near_upright).phase, Some(Phase::Energy), "lost, but in the region");
        assert_eq!(c.control(0.1, &near_upright).phase, Some(Phase::Energy));
        assert_eq!(c.control(0.2, &State::new(2.0, 0.0, 1.0, 1.0)).phase, Some(Phase::Braking));
        // A brain restarted while the reference is still running (t = 0.6 s of a 1 s reference, the
        // default energy_from 3 s) and the arm away from it: the start of its attempt, the brake at once.
        let mut c = controller_with(RecoverySettings::default());
        assert_eq!(c.control(0.6, &State::new(2.0, 0.0, 1.0, 1.0)).phase, Some(Phase::Braking));
        // Asked from the start, a loss 3 s in and before T gets the energy window.
        let long = {
            let t: Vec<f64> = (0..=50).map(|k| k as f64 * 0.1).collect();
            let (x, u, hold) = (vec![[0.0; 4]; 51], vec![0.0; 50], Hold::Zoh);
            let (params, solver) = (AcrobotParams::default(), serde_json::Value::Null);
            Reference::new(&ReferenceTrajectory { t, x, u, hold, params, solver }).unwrap()
        };
        let energy = EnergySwingUp::new(AcrobotParams::default(), EnergySettings::default()).unwrap();
        let tracker = FnController::new("const", |_t: f64, _x: &State| 0.25);
        let mut c = TrackOrEnergy::new(long, tracker, energy, FallbackSettings::default()).unwrap();
        assert_eq!(c.control(0.0, &State::zeros()).phase, Some(Phase::Tracking));
        assert_eq!(c.control(3.5, &State::new(2.0, 0.0, 1.0, 1.0)).phase, Some(Phase::Energy));
        // A brain restarted past the reference's end with the arm hanging at rest re-times at once.
        let mut c = controller_with(RecoverySettings::default());
        let out = c.control(12.0, &State::zeros());
        assert_eq!((out.phase, c.clock_origin()), (Some(Phase::Retimed), 12.0));
    }

    #[test]
    fn bad_input_and_settings_are_handled() {
        for recovery in [RecoverySettings::off(), RecoverySettings { energy_window_s: 0.0, ..Default::default() }] {
            let mut c = controller_with(recovery);
            let out = c.control(0.0, &State::new(f64::NAN, 0.0, 0.0, 0.0));
            assert!(out.u.is_finite());
            assert_eq!((c.lost_at(), c.phase()), (None, Phase::Tracking));
            assert!(c.tracking_error(f64::NAN, &State::zeros()).is_infinite());
            c.control(0.1, &State::new(2.0, 0.0, 1.0, 1.0));
            let phase = c.phase();
            for x in [State::new(f64::NAN, 0.0, 0.0, 0.0), State::new(0.0, 0.0, 0.0, f64::INFINITY)] {
                let out = c.control(0.2, &x);
                assert!(out.u.is_finite() && !out.status.is_ok(), "{out:?}");
                if phase == Phase::Braking {
                    assert_eq!((out.u, out.status), (0.0, SolverStatus::InvalidInput), "the brake rejects it");
                }
                assert_eq!(c.phase(), phase, "a bad state changes no phase");
            }
            assert!(c.control(f64::NAN, &State::zeros()).u.is_finite());
        }
        let d = FallbackSettings::default();
        let r = RecoverySettings::default();
        for (s, field) in [
            (FallbackSettings { threshold: 0.0, ..d }, "threshold"),
            (FallbackSettings { grace_s: f64::NAN, ..d }, "grace_s"),
            (FallbackSettings { error_weights: [1.0, -1.0, 0.0, 0.0], ..d }, "error_weights[1]"),
            (FallbackSettings { recovery: RecoverySettings { energy_window_s: -1.0, ..r }, ..d }, "energy_window_s"),
            (FallbackSettings { recovery: RecoverySettings { brake_gain: 0.0, ..r }, ..d }, "recovery.brake_gain"),
            (FallbackSettings { recovery: RecoverySettings { brake_u_max: f64::NAN, ..r }, ..d }, "brake_u_max"),
            (FallbackSettings { recovery: RecoverySettings { rest_angle: -0.1, ..r }, ..d }, "rest_angle"),
            (FallbackSettings { recovery: RecoverySettings { rest_velocity: 0.0, ..r }, ..d }, "rest_velocity"),
        ] {
            let msg = s.validate().unwrap_err().to_string();
            assert!(msg.contains(field), "{msg} does not name {field}");
        }
    }
}
