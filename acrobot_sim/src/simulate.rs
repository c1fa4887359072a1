//! Simulation: the plant stepper shared by every runner, the sampled-data
//! closed loop (controller called once per period, torque held in between) and
//! the course's continuous closed loop (u(t, x) evaluated inside `solve_ivp`).
//!
//! The sampled loop is what the DDS simulator node runs too: step k starts at
//! t_k = k·period (computed, not accumulated), the controller answers x_k, and
//! [`Plant::step`] advances the plant over [t_k, t_k + period] with that torque.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::controller::{Control, Controller};
use crate::error::SimError;
use crate::integrate::{rk4_integrate, Rk45, Rk45Options};
use crate::model::{dynamics, State};
use crate::params::AcrobotParams;

/// How the plant is integrated over one control period.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Integrator {
    /// Fixed-step RK4 with `substeps` steps per control period.
    Rk4 { substeps: usize },
    /// Adaptive RK45 (scipy semantics) restarted every control period.
    Rk45 { rtol: f64, atol: f64, max_step: f64 },
}

impl Default for Integrator {
    fn default() -> Self {
        Integrator::Rk4 { substeps: 10 }
    }
}

impl Integrator {
    pub fn validate(&self) -> Result<(), SimError> {
        match *self {
            Integrator::Rk4 { substeps: 0 } => Err(SimError::InvalidSettings("rk4 substeps must be >= 1".into())),
            Integrator::Rk4 { .. } => Ok(()),
            Integrator::Rk45 { rtol, atol, max_step } => {
                Rk45Options { rtol, atol, max_step, ..Default::default() }.validate()
            }
        }
    }
}

/// The plant: parameters plus how to integrate them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    pub params: AcrobotParams,
    pub integrator: Integrator,
}

impl Plant {
    pub fn new(params: AcrobotParams, integrator: Integrator) -> Result<Self, SimError> {
        params.validate()?;
        integrator.validate()?;
        Ok(Self { params, integrator })
    }

    /// Advance x over [t, t + dt] with the torque u held constant.
    pub fn step(&self, t: f64, x: &State, u: f64, dt: f64) -> Result<State, SimError> {
        if x.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite { what: "state", value: x.iter().copied().collect() });
        }
        if !u.is_finite() {
            return Err(SimError::NonFinite { what: "torque", value: vec![u] });
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SimError::InvalidSettings(format!("step dt = {dt} must be finite and > 0")));
        }
        let p = self.params;
        let next = match self.integrator {
            Integrator::Rk4 { substeps } => {
                let h = dt / substeps as f64;
                rk4_integrate(&mut |_t, y: &State| dynamics(&p, y, u), t, x, h, substeps)
            }
            Integrator::Rk45 { rtol, atol, max_step } => {
                let solver = Rk45::new(Rk45Options { rtol, atol, max_step, ..Default::default() })?;
                solver.solve_final(|_t, y: &State| dynamics(&p, y, u), t, x, t + dt)?
            }
        };
        if next.iter().any(|v| !v.is_finite()) {
            return Err(SimError::IntegrationFailed { t, reason: "state became non-finite".into() });
        }
        Ok(next)
    }
}

/// A simulated run: `t[k]`, `x[k]` at each sample; `u[k]` and `controls[k]` are what
/// was applied on [t[k], t[k+1]) (so `u` has one entry fewer than `x` in sampled runs).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Trajectory {
    pub t: Vec<f64>,
    pub x: Vec<State>,
    pub u: Vec<f64>,
    #[serde(skip)]
    pub controls: Vec<Control>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.t.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    pub fn final_state(&self) -> Option<&State> {
        self.x.last()
    }
    /// ∫u² dt with u piecewise constant on the sample intervals (sampled runs) or by
    /// the trapezoid rule when u is given at every sample (continuous runs).
    pub fn control_energy(&self) -> f64 {
        if self.u.len() + 1 == self.t.len() {
            self.u.iter().enumerate().map(|(k, u)| u * u * (self.t[k + 1] - self.t[k])).sum()
        } else {
            (1..self.u.len().min(self.t.len()))
                .map(|k| 0.5 * (self.u[k] * self.u[k] + self.u[k - 1] * self.u[k - 1]) * (self.t[k] - self.t[k - 1]))
                .sum()
        }
    }
    pub fn peak_abs_u(&self) -> f64 {
        self.u.iter().fold(0.0_f64, |m, u| m.max(u.abs()))
    }
}

/// Settings of a sampled-data closed-loop run.
///
/// Besides the period, length and actuator limit, the options carry the disturbances of
/// the RealAIGym robustness protocol (all off by default):
/// * `torque_noise` (σ, seed): u_applied = sat(u_filtered + N(0, σ²)) on every period;
/// * `torque_response` k: the actuator follows u_filtered,k = u_filtered,k−1 + k (u_cmd,k − u_filtered,k−1)
///   (k = 1 is an ideal actuator, k < 1 lags, k > 1 overshoots; u_filtered,−1 = 0);
/// * `velocity_noise` (σ, seed): the controller sees ω1, ω2 plus N(0, σ²) (positions exact);
/// * `delay_s` d ≥ 0: the controller at t_k sees x(t_k − d) (x0 before t = 0), interpolated
///   linearly between the plant's RK4 substeps (so d need not be a multiple of the period).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampledOptions {
    /// Control period [s].
    pub period: f64,
    /// Run length [s]; the number of steps is round(duration / period).
    pub duration: f64,
    /// Torque saturation applied by the plant (actuator limit).
    pub u_max: Option<f64>,
    /// Additive Gaussian torque noise: (standard deviation [N·m], seed).
    pub torque_noise: Option<(f64, u64)>,
    /// First-order actuator response factor k (`None` = 1, ideal).
    #[serde(default)]
    pub torque_response: Option<f64>,
    /// Additive Gaussian noise on the measured velocities: (standard deviation [rad/s], seed).
    #[serde(default)]
    pub velocity_noise: Option<(f64, u64)>,
    /// Measurement delay [s].
    #[serde(default)]
    pub delay_s: f64,
}

impl SampledOptions {
    pub fn new(period: f64, duration: f64) -> Self {
        Self {
            period,
            duration,
            u_max: None,
            torque_noise: None,
            torque_response: None,
            velocity_noise: None,
            delay_s: 0.0,
        }
    }
    pub fn with_u_max(mut self, u_max: f64) -> Self {
        self.u_max = Some(u_max);
        self
    }
    pub fn steps(&self) -> usize {
        (self.duration / self.period).round() as usize
    }
    pub fn validate(&self) -> Result<(), SimError> {
        let bad =
            |field: &str, v: f64, need: &str| Err(SimError::InvalidSettings(format!("{field} = {v} must be {need}")));
        if !(self.period.is_finite() && self.period > 0.0) {
            return bad("period", self.period, "finite and > 0");
        }
        if !(self.duration.is_finite() && self.duration >= 0.0) {
            return bad("duration", self.duration, "finite and >= 0");
        }
        if let Some(u) = self.u_max {
            if !(u.is_finite() && u > 0.0) {
                return bad("u_max", u, "finite and > 0");
            }
        }
        if let Some((s, _)) = self.torque_noise {
            if !(s.is_finite() && s >= 0.0) {
                return bad("torque noise std", s, "finite and >= 0");
            }
        }
        if let Some((s, _)) = self.velocity_noise {
            if !(s.is_finite() && s >= 0.0) {
                return bad("velocity noise std", s, "finite and >= 0");
            }
        }
        if let Some(k) = self.torque_response {
            if !(k.is_finite() && k > 0.0) {
                return bad("torque_response", k, "finite and > 0");
            }
        }
        if !(self.delay_s.is_finite() && self.delay_s >= 0.0) {
            return bad("delay_s", self.delay_s, "finite and >= 0");
        }
        Ok(())
    }
}

/// Applies the actuator limit to a controller's torque, as the simulator node does.
pub fn actuate(u: f64, u_max: Option<f64>) -> f64 {
    match u_max {
        Some(m) => u.clamp(-m, m),
        None => u,
    }
}

/// Gaussian noise source of one disturbance (None when σ = 0 or unset).
fn noise_source(spec: Option<(f64, u64)>) -> Option<(Normal<f64>, Pcg64)> {
    spec.filter(|(std, _)| *std > 0.0)
        .map(|(std, seed)| (Normal::new(0.0, std).expect("std validated"), Pcg64::seed_from_u64(seed)))
}

/// The states the plant passed through, for delayed measurements: (t, x) at every RK4
/// substep, oldest first (only the last `delay + period` seconds are needed, but runs
/// are short and the history is kept whole).
struct History {
    t: Vec<f64>,
    x: Vec<State>,
}

impl History {
    /// x(t) by linear interpolation between recorded substeps (x0 before the first).
    fn at(&self, t: f64) -> State {
        let k = self.t.partition_point(|tk| *tk <= t);
        if k == 0 {
            return self.x[0];
        }
        if k == self.t.len() {
            return self.x[k - 1];
        }
        let (t0, t1) = (self.t[k - 1], self.t[k]);
        let a = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        self.x[k - 1] + (self.x[k] - self.x[k - 1]) * a
    }
}

/// Advance the plant over one period, recording the substeps in `hist` when delays need them.
fn advance(
    plant: &Plant,
    t: f64,
    x: &State,
    u: f64,
    period: f64,
    hist: Option<&mut History>,
) -> Result<State, SimError> {
    let Some(h) = hist else { return plant.step(t, x, u, period) };
    let n = match plant.integrator {
        Integrator::Rk4 { substeps } => substeps,
        Integrator::Rk45 { .. } => 1,
    };
    let fine = Plant { integrator: if n > 1 { Integrator::Rk4 { substeps: 1 } } else { plant.integrator }, ..*plant };
    let dt = period / n as f64;
    let mut y = *x;
    for i in 0..n {
        let ti = t + i as f64 * dt;
        y = fine.step(ti, &y, u, dt)?;
        h.t.push(t + (i + 1) as f64 * dt);
        h.x.push(y);
    }
    Ok(y)
}

/// Sampled-data closed loop: the controller is called at t_k = k·period with the measured
/// state (exact, or delayed and noisy as `opts` says) and its torque (through the actuator
/// response, plus noise, saturated) is held over the period. The trajectory records the
/// true states and the applied torques.
pub fn simulate_sampled(
    plant: &Plant,
    controller: &mut dyn Controller,
    x0: &State,
    opts: &SampledOptions,
) -> Result<Trajectory, SimError> {
    simulate_sampled_until(plant, controller, x0, opts, &mut |_, _| false)
}

/// [`simulate_sampled`] that stops early, after the step whose end state makes
/// `stop(t, x)` true (e.g. once a run can no longer succeed); the trajectory ends there.
pub fn simulate_sampled_until(
    plant: &Plant,
    controller: &mut dyn Controller,
    x0: &State,
    opts: &SampledOptions,
    stop: &mut dyn FnMut(f64, &State) -> bool,
) -> Result<Trajectory, SimError> {
    opts.validate()?;
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(SimError::NonFinite { what: "initial state", value: x0.iter().copied().collect() });
    }
    let n = opts.steps();
    let mut torque_noise = noise_source(opts.torque_noise);
    let mut velocity_noise = noise_source(opts.velocity_noise);
    let mut hist = (opts.delay_s > 0.0).then(|| History { t: vec![0.0], x: vec![*x0] });
    let mut traj = Trajectory {
        t: Vec::with_capacity(n + 1),
        x: Vec::with_capacity(n + 1),
        u: Vec::with_capacity(n),
        controls: Vec::with_capacity(n),
    };
    let mut x = *x0;
    let mut u_filtered = 0.0;
    traj.t.push(0.0);
    traj.x.push(x);
    for k in 0..n {
        let t = k as f64 * opts.period;
        let mut measured = match &hist {
            Some(h) => h.at(t - opts.delay_s),
            None => x,
        };
        if let Some((dist, rng)) = velocity_noise.as_mut() {
            measured[2] += dist.sample(rng);
            measured[3] += dist.sample(rng);
        }
        let c = controller.control(t, &measured);
        let mut u = if c.u.is_finite() { c.u } else { 0.0 };
        if let Some(gain) = opts.torque_response {
            u_filtered = actuate(u_filtered + gain * (u - u_filtered), opts.u_max);
            u = u_filtered;
        }
        if let Some((dist, rng)) = torque_noise.as_mut() {
            u += dist.sample(rng);
        }
        let u = actuate(u, opts.u_max);
        x = advance(plant, t, &x, u, opts.period, hist.as_mut())?;
        traj.t.push((k + 1) as f64 * opts.period);
        traj.x.push(x);
        traj.u.push(u);
        traj.controls.push(c);
        if stop((k + 1) as f64 * opts.period, &x) {
            break;
        }
    }
    Ok(traj)
}

/// The course's `simulate_acrobot`: `solve_ivp(f(t, x, u(t, x)), [0, T], x0, ...)`
/// with the feedback evaluated inside every right-hand-side call. Returns every
/// accepted step and u re-evaluated at those points.
pub fn simulate_continuous<F>(
    params: &AcrobotParams,
    mut u_fn: F,
    x0: &State,
    duration: f64,
    opts: Rk45Options,
) -> Result<Trajectory, SimError>
where
    F: FnMut(f64, &State) -> f64,
{
    params.validate()?;
    let p = *params;
    let solver = Rk45::new(opts)?;
    let sol = solver.solve(|t, x: &State| dynamics(&p, x, u_fn(t, x)), 0.0, x0, duration)?;
    let u = sol.t.iter().zip(&sol.y).map(|(t, x)| u_fn(*t, x)).collect();
    Ok(Trajectory { t: sol.t, x: sol.y, u, controls: Vec::new() })
}
