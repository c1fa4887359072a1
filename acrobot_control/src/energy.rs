//! Energy-based swing-up (Spong 1994/1995) in the form of Drake's
//! `examples/acrobot/spong_controller.h` (`AcrobotSpongController::CalcControlTorque`,
//! RobotLocomotion/drake): energy shaping plus collocated partial feedback
//! linearization (PFL) of the elbow. Swing-up only: the switch to a balancing
//! controller belongs to [`crate::hybrid`].
//!
//! With the manipulator form M(q) q̈ + h(q, q̇) = [0, u]ᵀ of [`acrobot_sim::model`]
//! (Drake's `MassMatrix` and `DynamicsBiasTerm` have the same sign convention) and
//! M⁻¹ = [[a1, a2], [a2, a3]], the elbow acceleration is
//! θ̈2 = −a2 h1 + a3 (u − h2). The law is
//!
//! ```text
//! E          = ½ q̇ᵀ M q̇ − (m1 lc1 + m2 l1) g cos θ1 − m2 lc2 g cos(θ1 + θ2)
//! E_desired  = (m1 lc1 + m2 (l1 + lc2)) g                          (E at x* = [π, 0, 0, 0])
//! Ẽ          = E − E_desired
//! u_e        = −k_e Ẽ ω2                                           (energy shaping)
//! y          = −k_p wrap(θ2) − k_d ω2                              (desired θ̈2)
//! u_p        = (a2 h1 + y) / a3 + h2                               (PFL: θ̈2 = y when u = u_p)
//! u          = sat(u_e + u_p, ±u_max)
//! ```
//!
//! so that, unsaturated, θ̈2 = y + a3 u_e = −k_p θ2 − k_d ω2 + ū with ū = −a3 k_e Ẽ ω2,
//! and since the passive dynamics conserve E, Ė = ω2 u. Drake's gains are
//! k_e = 5, k_p = 50, k_d = 5 with |u| ≤ 20 on its own Acrobot parameters; the
//! defaults here are tuned for the course model and |u| ≤ 5 ([`EnergySettings`]).
//! Differences from Drake: θ2 is wrapped to [−π, π) in y (Drake uses the raw angle),
//! and a documented kick (below).
//!
//! **The resting equilibrium.** Hanging straight down at rest, θ2 = ω2 = 0 and h = 0,
//! so u = 0: hanging at rest is an equilibrium of the law (an unstable one: near it
//! u_e ≈ 2 k_e E_desired ω2 is negative damping). Drake's simulation starts off it.
//! Here, when the energy is within [`EnergySettings::kick_energy`] of the hanging-rest
//! minimum E_min = −(m1 lc1 + m2 l1 + m2 lc2) g, the constant
//! [`EnergySettings::kick_torque`] is added (before saturation), which moves the
//! state off the equilibrium; set it to 0 for Drake's exact law. (On the simulated
//! plant even the unkicked law leaves rest, by rounding alone: the notebook dynamics
//! evaluate cos(−π/2) ≈ 6.1e-17 ≠ 0, which the negative damping amplifies to 1e-3 in
//! ≈ 1.3 s; the kick does not rely on that.)
//!
//! **Gains.** With Drake's gains and |u| ≤ 5 on the course model (I1 = I2 = 1, much
//! heavier than Drake's Acrobot) the energy error stalls near 4 J and the state never
//! comes closer than 3.0 to x* in 30 s (`tests/energy_swingup.rs`). The defaults
//! k_e = 0.5, k_p = 15, k_d = 1.5 come from a grid scan (`examples/energy_gain_scan.rs`:
//! k_e ∈ 0.2…5, k_p ∈ 5…50, k_d ∈ 0.5…5, five starts near hanging down, 30 s sampled
//! runs at 0.02 s): they are one of the 15 of 336 triples that reach the capture region from
//! all five starts (first entry after 5–13 s). The motion is irregular: entry times
//! jump between neighbouring gains, so this is an empirical choice, not a design.
//!
//! A non-finite state returns u = 0 with [`SolverStatus::InvalidInput`]; it never
//! panics and never returns NaN.

use acrobot_sim::model::{bias, energy, mass_matrix, wrap_angle, State};
use acrobot_sim::{AcrobotParams, Control, Controller, Mode, SolverStatus};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why no energy swing-up could be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EnergyError {
    #[error("invalid energy swing-up settings: {0}")]
    InvalidSettings(String),
    #[error("invalid plant: {0}")]
    InvalidPlant(String),
}

/// Gains and limits of [`EnergySwingUp`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnergySettings {
    /// Energy-shaping gain k_e ≥ 0 [N·m·s/J].
    pub k_e: f64,
    /// Elbow PFL stiffness k_p ≥ 0 [1/s²].
    pub k_p: f64,
    /// Elbow PFL damping k_d ≥ 0 [1/s].
    pub k_d: f64,
    /// Torque limit |u| ≤ u_max [N·m].
    pub u_max: f64,
    /// Torque added while E − E_min < kick_energy (leaves the resting equilibrium) [N·m].
    pub kick_torque: f64,
    /// Energy band above the hanging-rest minimum where the kick acts [J] (≥ 0).
    pub kick_energy: f64,
}

impl Default for EnergySettings {
    fn default() -> Self {
        Self { k_e: 0.5, k_p: 15.0, k_d: 1.5, u_max: 5.0, kick_torque: 1.0, kick_energy: 1e-6 }
    }
}

impl EnergySettings {
    /// Drake's gains (k_e = 5, k_p = 50, k_d = 5) with the given torque limit and no kick.
    pub fn drake(u_max: f64) -> Self {
        Self { k_e: 5.0, k_p: 50.0, k_d: 5.0, u_max, kick_torque: 0.0, kick_energy: 0.0 }
    }

    /// Every field checked; the error names the bad one.
    pub fn validate(&self) -> Result<(), EnergyError> {
        for (name, v) in [("k_e", self.k_e), ("k_p", self.k_p), ("k_d", self.k_d), ("kick_energy", self.kick_energy)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EnergyError::InvalidSettings(format!("{name} = {v} must be finite and >= 0")));
            }
        }
        if !(self.u_max.is_finite() && self.u_max > 0.0) {
            return Err(EnergyError::InvalidSettings(format!("u_max = {} must be finite and > 0", self.u_max)));
        }
        if !self.kick_torque.is_finite() {
            return Err(EnergyError::InvalidSettings(format!("kick_torque = {} must be finite", self.kick_torque)));
        }
        Ok(())
    }
}

/// The energy-shaping + PFL swing-up law (mode `Swingup`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergySwingUp {
    params: AcrobotParams,
    settings: EnergySettings,
    e_desired: f64,
    e_min: f64,
}

impl EnergySwingUp {
    pub fn new(params: AcrobotParams, settings: EnergySettings) -> Result<Self, EnergyError> {
        params.validate().map_err(|e| EnergyError::InvalidPlant(e.to_string()))?;
        settings.validate()?;
        let p = &params;
        let e_desired = (p.m1 * p.lc1 + p.m2 * (p.l1 + p.lc2)) * p.g;
        Ok(Self { params, settings, e_desired, e_min: -e_desired })
    }

    pub fn settings(&self) -> &EnergySettings {
        &self.settings
    }
    pub fn params(&self) -> &AcrobotParams {
        &self.params
    }
    pub fn u_max(&self) -> f64 {
        self.settings.u_max
    }
    /// E_desired = E(x*).
    pub fn desired_energy(&self) -> f64 {
        self.e_desired
    }
    /// Ẽ = E(x) − E_desired.
    pub fn energy_error(&self, x: &State) -> f64 {
        energy(&self.params, x) - self.e_desired
    }

    /// The unsaturated torque u_e + u_p (+ kick); `None` for a non-finite state or result.
    pub fn unsaturated(&self, x: &State) -> Option<f64> {
        if x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let s = &self.settings;
        let e = energy(&self.params, x);
        let u_e = -s.k_e * (e - self.e_desired) * x[3];
        let y = -s.k_p * wrap_angle(x[1]) - s.k_d * x[3];
        let m = mass_matrix(&self.params, x);
        let h = bias(&self.params, x);
        // M⁻¹ = [[a1, a2], [a2, a3]] for the symmetric positive definite M.
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        let (a2, a3) = (-m[(0, 1)] / det, m[(0, 0)] / det);
        let u_p = (a2 * h[0] + y) / a3 + h[1];
        let kick = if e - self.e_min < s.kick_energy { s.kick_torque } else { 0.0 };
        let u = u_e + u_p + kick;
        u.is_finite().then_some(u)
    }

    /// sat(u_e + u_p (+ kick)); 0 for a non-finite state.
    pub fn law(&self, x: &State) -> f64 {
        self.unsaturated(x).map_or(0.0, |u| u.clamp(-self.settings.u_max, self.settings.u_max))
    }
}

impl Controller for EnergySwingUp {
    fn control(&mut self, _t: f64, x: &State) -> Control {
        match self.unsaturated(x) {
            Some(u) => Control::new(u, Mode::Swingup).saturated(self.settings.u_max),
            None => Control::new(0.0, Mode::Swingup).with_status(SolverStatus::InvalidInput, 0.0),
        }
    }

    fn name(&self) -> &str {
        "energy_swingup"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use acrobot_sim::model::{dynamics, hanging_down, upright};

    #[test]
    fn desired_energy_is_the_upright_energy() {
        let c = EnergySwingUp::new(AcrobotParams::default(), EnergySettings::default()).unwrap();
        assert!((energy(&AcrobotParams::default(), &upright()) - c.desired_energy()).abs() < 1e-12);
        assert!(c.energy_error(&upright()).abs() < 1e-12);
        assert!((c.energy_error(&hanging_down()) + 2.0 * c.desired_energy()).abs() < 1e-12);
    }

    #[test]
    fn pfl_gives_the_desired_elbow_acceleration() {
        // Without the energy term and saturation, θ̈2 = −k_p θ2 − k_d ω2 on the model.
        let p = AcrobotParams::default();
        let s = EnergySettings { k_e: 0.0, u_max: 1e9, kick_torque: 0.0, ..EnergySettings::default() };
        let c = EnergySwingUp::new(p, s).unwrap();
        for x in [State::new(0.3, -0.4, 1.0, 2.0), State::new(2.0, 1.0, -3.0, 0.5), State::new(-1.0, 2.5, 0.2, -1.5)] {
            let u = c.unsaturated(&x).unwrap();
            let th2_dd = dynamics(&p, &x, u)[3];
            let want = -s.k_p * x[1] - s.k_d * x[3];
            assert!((th2_dd - want).abs() < 1e-10 * (1.0 + want.abs()), "{th2_dd} vs {want}");
        }
        // With the energy term: θ̈2 = y + a3 u_e.
        let s = EnergySettings { u_max: 1e9, kick_torque: 0.0, ..EnergySettings::default() };
        let c = EnergySwingUp::new(p, s).unwrap();
        let x = State::new(0.3, -0.4, 1.0, 2.0);
        let m = mass_matrix(&p, &x);
        let a3 = m[(0, 0)] / m.determinant();
        let u_e = -s.k_e * c.energy_error(&x) * x[3];
        let want = -s.k_p * x[1] - s.k_d * x[3] + a3 * u_e;
        let th2_dd = dynamics(&p, &x, c.unsaturated(&x).unwrap())[3];
        assert!((th2_dd - want).abs() < 1e-10 * (1.0 + want.abs()));
    }

    #[test]
    fn rest_is_an_equilibrium_without_the_kick_and_the_kick_leaves_it() {
        let p = AcrobotParams::default();
        let drake = EnergySwingUp::new(p, EnergySettings::drake(5.0)).unwrap();
        assert_eq!(drake.law(&hanging_down()), 0.0);
        let kicked = EnergySwingUp::new(p, EnergySettings::default()).unwrap();
        assert_eq!(kicked.law(&hanging_down()), 1.0);
        // Away from rest the kick is off.
        assert_eq!(kicked.law(&State::new(0.3, 0.0, 0.0, 0.0)), drake.law(&State::new(0.3, 0.0, 0.0, 0.0)));
    }

    #[test]
    fn bad_input_and_settings_are_handled() {
        let mut c = EnergySwingUp::new(AcrobotParams::default(), EnergySettings::default()).unwrap();
        let out = c.control(0.0, &State::new(0.0, f64::NAN, 0.0, 0.0));
        assert_eq!((out.u, out.status), (0.0, SolverStatus::InvalidInput));
        let out = c.control(0.0, &State::new(1e300, 1e300, 1e300, -1e300));
        assert!(out.u.is_finite() && out.u.abs() <= 5.0);
        let d = EnergySettings::default();
        for (s, field) in [
            (EnergySettings { k_e: -1.0, ..d }, "k_e"),
            (EnergySettings { k_p: f64::NAN, ..d }, "k_p"),
            (EnergySettings { k_d: f64::INFINITY, ..d }, "k_d"),
            (EnergySettings { u_max: 0.0, ..d }, "u_max"),
            (EnergySettings { kick_torque: f64::NAN, ..d }, "kick_torque"),
            (EnergySettings { kick_energy: -1.0, ..d }, "kick_energy"),
        ] {
            let msg = s.validate().unwrap_err().to_string();
            assert!(msg.contains(field), "{msg} does not name {field}");
        }
        let bad = AcrobotParams { m2: 0.0, ..AcrobotParams::default() };
        assert!(matches!(EnergySwingUp::new(bad, d), Err(EnergyError::InvalidPlant(_))));
    }
}
