//! A study scenario: what the plant really is, where runs start, how long they last, and the
//! disturbances between controller and plant. The controller keeps its own model (the
//! [`crate::design::Design`] it was built from); a scenario whose plant differs from that
//! model is a model-error experiment.
//!
//! Disturbances follow the RealAIGym `double_pendulum` simulator: velocity measurement noise
//! (σ on ω1, ω2), torque noise (σ on the applied torque), a first-order torque response
//! u_k = u_{k−1} + k (u_des − u_{k−1}) and a measurement delay of positions and velocities.

use acrobot_sim::model::State;
use acrobot_sim::{AcrobotParams, Integrator, Plant, SampledOptions};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, Result, StudyError};
use crate::success::{check_duration, SuccessCriterion, DEFAULT_DURATION_S};

/// Where the runs of a batch start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Starts {
    /// Every run from the controller's nominal start (hanging down; the LQR: a perturbed upright).
    Nominal,
    /// Every run from this state.
    Fixed { x0: [f64; 4] },
    /// The nominal start plus a uniform perturbation of ±`amplitude` in every component
    /// (run 0 of seed s draws first; the draw of `acrobot hybrid --starts N --seed s`).
    Perturbed { amplitude: f64 },
}

impl Default for Starts {
    fn default() -> Self {
        Starts::Perturbed { amplitude: 0.05 }
    }
}

/// The disturbances of a run (all zero / ideal by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Disturbances {
    /// σ of the noise on the measured velocities [rad/s].
    pub velocity_noise: f64,
    /// σ of the noise on the applied torque [N·m].
    pub torque_noise: f64,
    /// Torque response factor k (1 = ideal actuator).
    pub torque_response: f64,
    /// Measurement delay [s].
    pub delay_s: f64,
}

impl Default for Disturbances {
    fn default() -> Self {
        Self { velocity_noise: 0.0, torque_noise: 0.0, torque_response: 1.0, delay_s: 0.0 }
    }
}

impl Disturbances {
    pub fn validate(&self) -> Result<()> {
        non_negative("velocity_noise", self.velocity_noise)?;
        non_negative("torque_noise", self.torque_noise)?;
        positive("torque_response", self.torque_response)?;
        non_negative("delay_s", self.delay_s)?;
        Ok(())
    }
}

/// A scenario of the study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// The true plant (None: the controller's own model, i.e. no model error).
    pub plant: Option<AcrobotParams>,
    pub starts: Starts,
    /// Run length [s].
    pub duration: f64,
    /// Control period [s] (None: the controller's own; a policy only runs at its own).
    pub period: Option<f64>,
    pub disturbances: Disturbances,
    /// RK4 substeps of the plant per control period.
    pub substeps: usize,
    pub criterion: SuccessCriterion,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            plant: None,
            starts: Starts::default(),
            duration: DEFAULT_DURATION_S,
            period: None,
            disturbances: Disturbances::default(),
            substeps: 10,
            criterion: SuccessCriterion::default(),
        }
    }
}

impl Scenario {
    /// Every field in range; a run must be long enough to succeed.
    pub fn validate(&self) -> Result<()> {
        if let Some(p) = &self.plant {
            p.validate().map_err(|e| StudyError::bad("plant", e.to_string()))?;
        }
        match self.starts {
            Starts::Fixed { x0 } if x0.iter().any(|v| !v.is_finite()) => {
                return Err(StudyError::bad("starts.x0", "must be finite"))
            }
            Starts::Perturbed { amplitude } => {
                non_negative("starts.amplitude", amplitude)?;
            }
            _ => {}
        }
        self.criterion.validate()?;
        check_duration(self.duration, &self.criterion)?;
        if let Some(p) = self.period {
            positive("period", p)?;
        }
        self.disturbances.validate()?;
        if self.substeps == 0 {
            return Err(StudyError::bad("substeps", "must be >= 1"));
        }
        Ok(())
    }

    /// The same scenario with another run length.
    pub fn with_duration(mut self, duration: f64) -> Self {
        self.duration = duration;
        self
    }

    /// Parse a scenario from TOML (unknown or mistyped fields are errors naming the field).
    pub fn from_toml(text: &str) -> Result<Self> {
        let s: Scenario = toml::from_str(text).map_err(|e| StudyError::bad("scenario", e.message().to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// `n` start states for a controller whose nominal start is `nominal`.
    pub fn start_states(&self, nominal: &State, n: usize, seed: u64) -> Vec<State> {
        match self.starts {
            Starts::Nominal => vec![*nominal; n],
            Starts::Fixed { x0 } => vec![State::from(x0); n],
            Starts::Perturbed { amplitude } => perturbed(nominal, n, seed, amplitude),
        }
    }

    /// The true plant for a controller designed on `model`.
    pub fn plant(&self, model: &AcrobotParams) -> Result<Plant> {
        Ok(Plant::new(self.plant.unwrap_or(*model), Integrator::Rk4 { substeps: self.substeps })?)
    }

    /// The sampled loop's options for run `run` of seed `seed` (independent noise streams).
    pub fn sampled_options(&self, period: f64, u_max: f64, seed: u64, run: usize) -> SampledOptions {
        let d = &self.disturbances;
        let base = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(run as u64);
        let mut o = SampledOptions::new(period, self.duration).with_u_max(u_max);
        o.torque_noise = (d.torque_noise > 0.0).then_some((d.torque_noise, base.wrapping_mul(2)));
        o.velocity_noise = (d.velocity_noise > 0.0).then_some((d.velocity_noise, base.wrapping_mul(2).wrapping_add(1)));
        o.torque_response = (d.torque_response != 1.0).then_some(d.torque_response);
        o.delay_s = d.delay_s;
        o
    }
}

/// `n` starts around `center`, each component uniform in ±`amp` (drawn in order from one
/// PCG64 stream of `seed`).
pub fn perturbed(center: &State, n: usize, seed: u64, amp: f64) -> Vec<State> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let d = State::new(
                rng.gen_range(-amp..=amp),
                rng.gen_range(-amp..=amp),
                rng.gen_range(-amp..=amp),
                rng.gen_range(-amp..=amp),
            );
            center + d
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_fields_are_named() {
        let e = Scenario::from_toml("duration = 5.0").unwrap_err().to_string();
        assert!(e.starts_with("duration"), "{e}");
        let e = Scenario::from_toml("[disturbances]\ndelay_s = -1.0").unwrap_err().to_string();
        assert!(e.starts_with("delay_s"), "{e}");
        let e = Scenario::from_toml("durration = 30.0").unwrap_err().to_string();
        assert!(e.contains("durration"), "{e}");
        let ok = Scenario::from_toml("duration = 30.0\n[starts]\nkind = \"fixed\"\nx0 = [0.1, 0.0, 0.0, 0.0]").unwrap();
        assert_eq!(ok.start_states(&State::zeros(), 2, 0)[1], State::new(0.1, 0.0, 0.0, 0.0));
    }

    #[test]
    fn perturbed_starts_are_the_old_draw() {
        // The draw acrobot hybrid always made: four uniform components per start, in order.
        let a = perturbed(&State::zeros(), 3, 7, 0.05);
        let mut rng = Pcg64::seed_from_u64(7);
        let first = State::new(
            rng.gen_range(-0.05..=0.05),
            rng.gen_range(-0.05..=0.05),
            rng.gen_range(-0.05..=0.05),
            rng.gen_range(-0.05..=0.05),
        );
        assert_eq!(a[0], first);
        assert!(a.iter().all(|x| x.iter().all(|v| v.abs() <= 0.05)));
    }
}
