//! Model-based state estimation in front of a controller: a velocity observer for noisy
//! ω measurements and a delay compensator (a model predictor over a known delay).
//!
//! The controller at t_k (period h) receives y_k = [θ1, θ2, ω1 + n1, ω2 + n2] measured at
//! t_k − d (d ≥ 0 the measurement delay; the RealAIGym robustness protocol puts the noise on
//! the velocities only, the encoders' positions are exact). [`StateEstimator`] keeps an
//! estimate x̂_k of x(t_k − d_c), d_c = [`EstimatorSettings::delay_s`] the delay it
//! compensates, and the torques it commanded, u(τ) = u_j on [t_j, t_j + h) (0 before the
//! first command).
//!
//! **Observer** (a constant-gain α-β observer on each joint around the model flow):
//!
//! ```text
//! predict   x̂⁻ = Φ(x̂_{k−1}; t_{k−1} − d_c → t_k − d_c, u(τ))      (model RK4, commanded torques)
//! innovate  r_θ = wrap(θ_y − θ̂⁻),  r_ω = ω_y − ω̂⁻
//! correct   θ̂ = θ̂⁻ + α r_θ,   ω̂ = ω̂⁻ + (β / h) r_θ + γ r_ω
//! ```
//!
//! With α = β = 1 and γ = 0 the velocity estimate is the model-corrected backward difference of
//! the positions: θ̂⁻ = θ̂_{k−1} + h ω̂_{k−1} + ½ h² θ̈ + O(h³) gives
//! ω̂_k = (θ_y,k − θ̂_{k−1}) / h + ½ h θ̈ + O(h²), independent of the velocity noise; the model only
//! enters through the ½ h θ̈ term, so a model error δθ̈ costs ½ h δθ̈ (1 cm/s per rad/s² at
//! h = 0.02 s) and a torque the model did not expect (noise, actuator lag) the same.
//! γ > 0 blends in the measured velocity (for plants whose positions are noisy too).
//!
//! **Delay compensator**: the controller is given the prediction
//! x̃_k = Φ(x̂_k; t_k − d_c → t_k, u(τ)) over the compensated delay with the torques already
//! commanded in that window (d_c = 0: x̃ = x̂).
//!
//! The first call (and the first after [`StateEstimator::reset`]) takes x̂ = y. A non-finite
//! measurement or time keeps the prediction x̂⁻ (or, with no estimate yet, returns `None`); a
//! non-finite estimate is dropped and re-initialized from the next finite measurement, so the
//! estimator never returns a non-finite state.
//!
//! [`Estimated`] wraps any [`Controller`]: estimate, call the controller with x̃, record its
//! (saturated, finite) torque. A rejected measurement before any estimate passes the
//! measurement to the controller unchanged (which reports its own status).

use acrobot_sim::integrate::rk4_integrate;
use acrobot_sim::model::{dynamics, wrap_angle, State};
use acrobot_sim::{AcrobotParams, Control, Controller, SolverStatus};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why no estimator could be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EstimatorError {
    #[error("invalid estimator settings: {0}")]
    InvalidSettings(String),
    #[error("invalid model: {0}")]
    InvalidModel(String),
}

/// Gains of the observer and the compensated delay.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSettings {
    /// Control period h [s] (the spacing of the commands).
    pub period: f64,
    /// α: weight of the position innovation on the positions, in [0, 1].
    pub position_gain: f64,
    /// β: weight of the position innovation / h on the velocities, in [0, 2].
    pub position_to_velocity_gain: f64,
    /// γ: weight of the velocity innovation on the velocities, in [0, 1].
    pub velocity_gain: f64,
    /// The measurement delay d_c the predictor compensates [s], in [0, 1].
    pub delay_s: f64,
    /// The actuator limit: the recorded torques are clamped to it [N·m].
    pub u_max: f64,
    /// RK4 steps per period of the model predictions (≥ 1).
    pub substeps: usize,
}

impl Default for EstimatorSettings {
    /// h = 0.02 s, α = β = 1, γ = 0 (velocities from the positions), no delay compensation,
    /// 5 N·m, 4 RK4 steps per period.
    fn default() -> Self {
        Self {
            period: 0.02,
            position_gain: 1.0,
            position_to_velocity_gain: 1.0,
            velocity_gain: 0.0,
            delay_s: 0.0,
            u_max: 5.0,
            substeps: 4,
        }
    }
}

impl EstimatorSettings {
    /// Every field checked; the error names the bad one.
    pub fn validate(&self) -> Result<(), EstimatorError> {
        let range = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(EstimatorError::InvalidSettings(format!("{name} = {v} must be in [{lo}, {hi}]")))
            }
        };
        if !(self.period.is_finite() && self.period > 0.0 && self.period <= 1.0) {
            return Err(EstimatorError::InvalidSettings(format!("period = {} must be in (0, 1] s", self.period)));
        }
        range("position_gain", self.position_gain, 0.0, 1.0)?;
        range("position_to_velocity_gain", self.position_to_velocity_gain, 0.0, 2.0)?;
        range("velocity_gain", self.velocity_gain, 0.0, 1.0)?;
        range("delay_s", self.delay_s, 0.0, 1.0)?;
        if !(self.u_max.is_finite() && self.u_max > 0.0) {
            return Err(EstimatorError::InvalidSettings(format!("u_max = {} must be finite and > 0", self.u_max)));
        }
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(EstimatorError::InvalidSettings(format!("substeps = {} must be in 1..=1000", self.substeps)));
        }
        Ok(())
    }
}

/// The observer + predictor (see the module docs).
#[derive(Clone, Debug)]
pub struct StateEstimator {
    model: AcrobotParams,
    settings: EstimatorSettings,
    /// x̂ and the time it refers to (t_k − d_c).
    estimate: Option<(f64, State)>,
    /// Commanded torques (t_j, u_j), oldest first; only the last d_c + 2h are kept.
    commands: Vec<(f64, f64)>,
}

impl StateEstimator {
    pub fn new(model: AcrobotParams, settings: EstimatorSettings) -> Result<Self, EstimatorError> {
        model.validate().map_err(|e| EstimatorError::InvalidModel(e.to_string()))?;
        settings.validate()?;
        Ok(Self { model, settings, estimate: None, commands: Vec::with_capacity(64) })
    }

    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// The current x̂ (of x(t_k − d_c)) and its time.
    pub fn estimate(&self) -> Option<(f64, State)> {
        self.estimate
    }

    /// The commanded torque acting at τ (0 before the first command).
    fn command_at(&self, tau: f64) -> f64 {
        let eps = 1e-9 * self.settings.period;
        let k = self.commands.partition_point(|(tj, _)| *tj <= tau + eps);
        if k == 0 {
            0.0
        } else {
            self.commands[k - 1].1
        }
    }

    /// Φ(x; t0 → t1) on the model with the commanded torques, ≤ h / substeps RK4 steps.
    fn flow(&self, x: &State, t0: f64, t1: f64) -> State {
        let span = t1 - t0;
        if span.is_nan() || span <= 0.0 {
            return *x;
        }
        let h = self.settings.period;
        let max_step = h / self.settings.substeps as f64;
        // Integrate piecewise between command switches so the torque is constant on each piece.
        let mut breaks: Vec<f64> = self.commands.iter().map(|(tj, _)| *tj).filter(|tj| *tj > t0 && *tj < t1).collect();
        breaks.push(t1);
        let (mut t, mut y) = (t0, *x);
        for b in breaks {
            let u = self.command_at(t);
            let steps = (((b - t) / max_step).ceil() as usize).max(1);
            let p = self.model;
            y = rk4_integrate(&mut |_, s: &State| dynamics(&p, s, u), t, &y, (b - t) / steps as f64, steps);
            t = b;
        }
        y
    }

    /// One estimation step with the measurement y taken at t − d (see the module docs):
    /// returns x̃ (the state the controller should act on), or `None` when no finite estimate
    /// exists yet.
    pub fn update(&mut self, t: f64, y: &State) -> Option<State> {
        if !t.is_finite() {
            return None;
        }
        let (h, d) = (self.settings.period, self.settings.delay_s);
        let t_meas = t - d;
        let finite = y.iter().all(|v| v.is_finite());
        let xhat = match self.estimate {
            None if finite => *y,
            None => return None,
            Some((te, xe)) => {
                let mut x = self.flow(&xe, te, t_meas);
                if finite {
                    let s = &self.settings;
                    for j in 0..2 {
                        let r_th = wrap_angle(y[j] - x[j]);
                        let r_w = y[j + 2] - x[j + 2];
                        x[j] += s.position_gain * r_th;
                        x[j + 2] += s.position_to_velocity_gain / h * r_th + s.velocity_gain * r_w;
                    }
                }
                x
            }
        };
        if xhat.iter().any(|v| !v.is_finite()) {
            self.estimate = None;
            return None;
        }
        self.estimate = Some((t_meas, xhat));
        let keep_from = t_meas - 2.0 * h;
        // Keep the last command before keep_from too: it acts at the start of the window.
        let drop = self.commands.partition_point(|(tj, _)| *tj < keep_from).saturating_sub(1);
        if drop > 0 {
            self.commands.drain(..drop);
        }
        let pred = self.flow(&xhat, t_meas, t);
        pred.iter().all(|v| v.is_finite()).then_some(pred)
    }

    /// Record the torque commanded at t (clamped to ±u_max; a non-finite torque records 0).
    pub fn record(&mut self, t: f64, u: f64) {
        if !t.is_finite() {
            return;
        }
        let u = if u.is_finite() { u.clamp(-self.settings.u_max, self.settings.u_max) } else { 0.0 };
        if let Some(last) = self.commands.last_mut() {
            if (last.0 - t).abs() <= 1e-9 * self.settings.period {
                last.1 = u;
                return;
            }
        }
        self.commands.push((t, u));
    }

    pub fn reset(&mut self) {
        self.estimate = None;
        self.commands.clear();
    }
}

/// A controller acting on the estimator's x̃ instead of the raw measurement.
pub struct Estimated<C: Controller> {
    pub estimator: StateEstimator,
    pub inner: C,
}

impl<C: Controller> Estimated<C> {
    pub fn new(estimator: StateEstimator, inner: C) -> Self {
        Self { estimator, inner }
    }
}

impl<C: Controller> Controller for Estimated<C> {
    fn control(&mut self, t: f64, x: &State) -> Control {
        let (c, estimated) = match self.estimator.update(t, x) {
            Some(xe) => (self.inner.control(t, &xe), true),
            None => (self.inner.control(t, x), false),
        };
        let c = if c.u.is_finite() { c } else { Control { u: 0.0, status: SolverStatus::Fallback, ..c } };
        self.estimator.record(t, c.u);
        if !estimated && c.status.is_ok() {
            return c.with_status(SolverStatus::InvalidInput, c.solve_time_s);
        }
        c
    }
    fn reset(&mut self) {
        self.estimator.reset();
        self.inner.reset();
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use acrobot_sim::{Integrator, Plant};

    /// A passive swing sampled every h with noisy velocities.
    fn swing(n: usize, h: f64) -> Vec<State> {
        let plant = Plant::new(AcrobotParams::default(), Integrator::Rk4 { substeps: 10 }).unwrap();
        let mut x = State::new(1.0, -0.5, 0.0, 0.0);
        let mut out = vec![x];
        for k in 0..n {
            x = plant.step(k as f64 * h, &x, 0.5, h).unwrap();
            out.push(x);
        }
        out
    }

    #[test]
    fn velocities_come_from_the_positions_and_ignore_velocity_noise() {
        let h = 0.02;
        let xs = swing(100, h);
        let mut est = StateEstimator::new(AcrobotParams::default(), EstimatorSettings::default()).unwrap();
        let mut worst: f64 = 0.0;
        for (k, x) in xs.iter().enumerate() {
            let t = k as f64 * h;
            // Alternating ±0.5 rad/s "noise" on the velocities.
            let noise = if k % 2 == 0 { 0.5 } else { -0.5 };
            let y = State::new(x[0], x[1], x[2] + noise, x[3] - noise);
            let xe = est.update(t, &y).unwrap();
            est.record(t, 0.5);
            if k >= 2 {
                worst = worst.max((xe - x).abs().max());
            }
        }
        // The model is exact here: only the observer's transient and O(h²) terms remain.
        assert!(worst < 1e-3, "worst estimate error {worst}");
    }

    #[test]
    fn the_predictor_compensates_a_known_delay() {
        let h = 0.02;
        let xs = swing(100, h);
        let s = EstimatorSettings { delay_s: 0.04, ..Default::default() };
        let mut est = StateEstimator::new(AcrobotParams::default(), s).unwrap();
        let mut worst: f64 = 0.0;
        for k in 2..xs.len() {
            let t = k as f64 * h;
            let xe = est.update(t, &xs[k - 2]).unwrap();
            est.record(t, 0.5);
            if k >= 6 {
                worst = worst.max((xe - xs[k]).abs().max());
            }
        }
        assert!(worst < 1e-3, "worst predicted error {worst}");
    }

    #[test]
    fn bad_input_and_settings_are_handled() {
        let mut est = StateEstimator::new(AcrobotParams::default(), EstimatorSettings::default()).unwrap();
        assert!(est.update(0.0, &State::new(f64::NAN, 0.0, 0.0, 0.0)).is_none());
        assert!(est.update(f64::NAN, &State::zeros()).is_none());
        assert_eq!(est.update(0.0, &State::zeros()), Some(State::zeros()));
        est.record(0.0, f64::NAN);
        // A NaN measurement later keeps the model prediction.
        let xe = est.update(0.02, &State::new(f64::NAN, 0.0, 0.0, 0.0)).unwrap();
        assert!(xe.iter().all(|v| v.is_finite()));
        let d = EstimatorSettings::default();
        for (s, field) in [
            (EstimatorSettings { period: 0.0, ..d }, "period"),
            (EstimatorSettings { position_gain: 1.5, ..d }, "position_gain"),
            (EstimatorSettings { position_to_velocity_gain: f64::NAN, ..d }, "position_to_velocity_gain"),
            (EstimatorSettings { velocity_gain: -0.1, ..d }, "velocity_gain"),
            (EstimatorSettings { delay_s: -0.01, ..d }, "delay_s"),
            (EstimatorSettings { u_max: 0.0, ..d }, "u_max"),
            (EstimatorSettings { substeps: 0, ..d }, "substeps"),
        ] {
            let msg = s.validate().unwrap_err().to_string();
            assert!(msg.contains(field), "{msg} does not name {field}");
        }
        let bad = AcrobotParams { m1: -1.0, ..AcrobotParams::default() };
        assert!(matches!(StateEstimator::new(bad, d), Err(EstimatorError::InvalidModel(_))));
    }

    #[test]
    fn the_wrapper_never_returns_nan() {
        let inner = acrobot_sim::FnController::new("nan", |_t, _x: &State| f64::NAN);
        let est = StateEstimator::new(AcrobotParams::default(), EstimatorSettings::default()).unwrap();
        let mut c = Estimated::new(est, inner);
        let out = c.control(0.0, &State::zeros());
        assert!(out.u.is_finite());
        let out = c.control(0.02, &State::new(f64::NAN, 0.0, 0.0, 0.0));
        assert!(out.u.is_finite());
    }
}
