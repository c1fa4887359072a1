//! The hybrid swing-up → stabilize controller (course Task 4) and the estimate of
//! the saturated LQR's region of attraction that decides where switching is safe.
//!
//! **One switching rule for every hybrid.** [`Switcher`] is a pure state machine:
//! it sees (t, x) (and whether the stabilizing candidate is available) and returns
//! a [`Mode`]; it owns no controller. The in-process [`HybridController`], the DDS
//! hybrid switcher node (which receives candidate efforts on topics) and the RL
//! hybrid all drive the same `Switcher`, so they switch identically.
//!
//! **The rule.** With e = wrap(x − x*) and V(x) = eᵀ S e (S the LQR's Riccati matrix):
//! * `swingup → stabilize` when x is in the course's capture region
//!   ([`UprightRegion`], the outer gate) **and** V(x) ≤ c_in (the inner condition);
//! * `stabilize → swingup` (optional) when x leaves the region scaled by
//!   `exit_region_scale` ≥ 1 **or** V(x) > c_out ≥ c_in, and only after a minimum dwell
//!   time — the gap between the entry and exit sets is the hysteresis that stops chatter.
//!
//! The course's region alone is not safe: with |u| ≤ 5 N·m the saturated LQR does not
//! recover most of it. c_in is therefore chosen from a simulation estimate of the
//! saturated LQR's basin ([`estimate_basin`]): sample states uniformly in the region,
//! run the sampled-data closed loop with saturation, and take
//! c_in = safety · min{V(x₀) : x₀ not captured} — the largest sublevel set of V that
//! contained no failed sample, shrunk by a safety factor.
//!
//! **Perturbed plants** ([`PlantSpread`], [`switch_level_on_plants`]). The basin above is the
//! nominal plant's; a robust hybrid may instead measure it on plants drawn from a model-error
//! range: sample i of each set runs on plant i mod K of K plants drawn with the seed, each the
//! nominal plant with **one** parameter moved (as the robustness protocol moves them): m1·lc1
//! (through lc1), I1, m2·lc2 (through lc2), m2 or I2 by a factor in `factor`, b1 or b2 set in
//! `damping`, cf1 or cf2 set in `friction`, parameter and level uniform. The failed sample of
//! lowest V now includes failures caused by the model error, so c_in shrinks to the set the
//! nominal LQR recovers on those plants too. Same number of simulations as the nominal estimate
//! (the plants share the samples), deterministic for a seed.
//!
//! [`HybridController`] = `Switcher` + swing-up controller + stabilizing controller,
//! torque saturated at ±u_max (5 N·m).

use std::f64::consts::PI;

pub use acrobot_sim::controller::Mode;
use acrobot_sim::controller::{Control, Controller, SolverStatus};
use acrobot_sim::metrics::{state_error, UprightRegion};
use acrobot_sim::model::{upright, State};
use acrobot_sim::simulate::{actuate, Plant};
use acrobot_sim::{AcrobotParams, Integrator};
use nalgebra::Matrix4;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::lqr::{diag_q, LqrController};

/// A recorded mode change: from time `t` on, the hybrid is in `mode`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SwitchEvent {
    pub t: f64,
    pub mode: Mode,
}

#[derive(Debug, Error, PartialEq)]
pub enum HybridError {
    #[error("invalid switcher settings: {0}")]
    InvalidSettings(String),
    #[error("invalid basin-estimate settings: {0}")]
    InvalidBasinSettings(String),
    #[error("switching-level design: {0}")]
    Design(String),
}

/// Settings of the switching rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SwitcherSettings {
    /// Outer gate (the course's capture region).
    pub region: UprightRegion,
    /// The stabilized equilibrium x*.
    pub x_eq: [f64; 4],
    /// Weight of V(x) = eᵀ S e (the LQR's Riccati S).
    pub s: Matrix4<f64>,
    /// Enter `stabilize` only when V ≤ enter_level (inner condition).
    pub enter_level: f64,
    /// Allow the return to `swingup`.
    pub return_to_swingup: bool,
    /// Leave `stabilize` when V > exit_level (≥ enter_level) …
    pub exit_level: f64,
    /// … or when x is outside the region scaled by this factor (≥ 1).
    pub exit_region_scale: f64,
    /// Minimum time in a mode before switching back [s].
    pub min_dwell_s: f64,
}

impl SwitcherSettings {
    /// The course region as the gate, x* = upright, the given S and inner level;
    /// return to swing-up enabled with exit level 4·c_in, exit region 1.5× the
    /// course region, 0.5 s dwell.
    pub fn new(s: Matrix4<f64>, enter_level: f64) -> Self {
        Self {
            region: UprightRegion::default(),
            x_eq: [PI, 0.0, 0.0, 0.0],
            s,
            enter_level,
            return_to_swingup: true,
            exit_level: 4.0 * enter_level,
            exit_region_scale: 1.5,
            min_dwell_s: 0.5,
        }
    }

    pub fn validate(&self) -> Result<(), HybridError> {
        let bad = |m: String| Err(HybridError::InvalidSettings(m));
        let r = &self.region;
        if ![r.th1, r.th2, r.w1, r.w2].iter().all(|v| v.is_finite() && *v > 0.0) {
            return bad(format!("region thresholds must be finite and > 0: {r:?}"));
        }
        if self.x_eq.iter().any(|v| !v.is_finite()) {
            return bad("x_eq not finite".into());
        }
        if self.s.iter().any(|v| !v.is_finite())
            || (self.s - self.s.transpose()).abs().max() > 1e-9 * (1.0 + self.s.abs().max())
        {
            return bad("S must be finite and symmetric".into());
        }
        if self.s.symmetric_eigenvalues().min() <= 0.0 {
            return bad("S must be positive definite".into());
        }
        if !(self.enter_level.is_finite() && self.enter_level > 0.0) {
            return bad(format!("enter_level = {} must be finite and > 0", self.enter_level));
        }
        if !(self.exit_level.is_finite() && self.exit_level >= self.enter_level) {
            return bad(format!(
                "exit_level = {} must be finite and >= enter_level = {}",
                self.exit_level, self.enter_level
            ));
        }
        if !(self.exit_region_scale.is_finite() && self.exit_region_scale >= 1.0) {
            return bad(format!("exit_region_scale = {} must be finite and >= 1", self.exit_region_scale));
        }
        if !(self.min_dwell_s.is_finite() && self.min_dwell_s >= 0.0) {
            return bad(format!("min_dwell_s = {} must be finite and >= 0", self.min_dwell_s));
        }
        Ok(())
    }
}

/// The pure switching state machine.
#[derive(Clone, Debug)]
pub struct Switcher {
    settings: SwitcherSettings,
    x_eq: State,
    mode: Mode,
    last_switch_t: Option<f64>,
    first_in_region: Option<f64>,
    events: Vec<SwitchEvent>,
}

impl Switcher {
    pub fn new(settings: SwitcherSettings) -> Result<Self, HybridError> {
        settings.validate()?;
        let x_eq = State::from_row_slice(&settings.x_eq);
        Ok(Self {
            settings,
            x_eq,
            mode: Mode::Swingup,
            last_switch_t: None,
            first_in_region: None,
            events: Vec::with_capacity(16),
        })
    }

    pub fn settings(&self) -> &SwitcherSettings {
        &self.settings
    }
    /// Change the inner switching level c_in between two decisions (a live parameter); the
    /// outer level keeps its ratio to c_in (c_out = c_in · c_out,old / c_in,old), the mode and the
    /// event history are kept. Invalid levels leave the switcher unchanged.
    pub fn set_enter_level(&mut self, enter_level: f64) -> Result<(), HybridError> {
        let mut s = self.settings.clone();
        s.exit_level = enter_level * (s.exit_level / s.enter_level);
        s.enter_level = enter_level;
        s.validate()?;
        self.settings = s;
        Ok(())
    }
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// The recorded mode changes (the initial `swingup` is not an event).
    pub fn events(&self) -> &[SwitchEvent] {
        &self.events
    }
    /// First time a decided state was inside the course region.
    pub fn first_in_region(&self) -> Option<f64> {
        self.first_in_region
    }

    /// V(x) = eᵀ S e with e = wrap(x − x*).
    pub fn lyapunov(&self, x: &State) -> f64 {
        let e = state_error(x, &self.x_eq);
        e.dot(&(self.settings.s * e))
    }

    /// The entry condition: in the gate region and V ≤ c_in.
    pub fn can_capture(&self, x: &State) -> bool {
        self.settings.region.contains(x) && self.lyapunov(x) <= self.settings.enter_level
    }

    /// The exit condition (ignores the dwell time and the enable flag).
    pub fn should_release(&self, x: &State) -> bool {
        !self.settings.region.scaled(self.settings.exit_region_scale).contains(x)
            || self.lyapunov(x) > self.settings.exit_level
    }

    /// Decide the mode at (t, x) with the stabilizer available.
    pub fn decide(&mut self, t: f64, x: &State) -> Mode {
        self.decide_with(t, x, true)
    }

    /// Decide the mode at (t, x). `stabilizer_available = false` (e.g. no recent
    /// candidate effort on its topic) forbids entering `stabilize` and forces the
    /// return to `swingup`. A non-finite state keeps the current mode.
    pub fn decide_with(&mut self, t: f64, x: &State, stabilizer_available: bool) -> Mode {
        if !t.is_finite() || x.iter().any(|v| !v.is_finite()) {
            return self.mode;
        }
        if self.first_in_region.is_none() && self.settings.region.contains(x) {
            self.first_in_region = Some(t);
        }
        let dwell_ok = self.last_switch_t.is_none_or(|ts| t - ts >= self.settings.min_dwell_s);
        let next = match self.mode {
            Mode::Swingup if stabilizer_available && self.can_capture(x) => Mode::Stabilize,
            Mode::Stabilize if !stabilizer_available => Mode::Swingup,
            Mode::Stabilize if self.settings.return_to_swingup && dwell_ok && self.should_release(x) => Mode::Swingup,
            m => m,
        };
        if next != self.mode {
            self.mode = next;
            self.last_switch_t = Some(t);
            self.events.push(SwitchEvent { t, mode: next });
        }
        self.mode
    }

    /// Back to `swingup` with no events.
    pub fn reset(&mut self) {
        self.mode = Mode::Swingup;
        self.last_switch_t = None;
        self.first_in_region = None;
        self.events.clear();
    }
}

/// Swing-up controller + stabilizer + [`Switcher`], torque saturated at ±u_max.
pub struct HybridController<A: Controller, B: Controller> {
    pub switcher: Switcher,
    pub swingup: A,
    pub stabilize: B,
    u_max: f64,
}

impl<A: Controller, B: Controller> HybridController<A, B> {
    pub fn new(switcher: Switcher, swingup: A, stabilize: B, u_max: f64) -> Result<Self, HybridError> {
        if !(u_max.is_finite() && u_max > 0.0) {
            return Err(HybridError::InvalidSettings(format!("u_max = {u_max} must be finite and > 0")));
        }
        Ok(Self { switcher, swingup, stabilize, u_max })
    }
    pub fn events(&self) -> &[SwitchEvent] {
        self.switcher.events()
    }
    pub fn u_max(&self) -> f64 {
        self.u_max
    }
}

impl<A: Controller, B: Controller> Controller for HybridController<A, B> {
    fn control(&mut self, t: f64, x: &State) -> Control {
        let mode = self.switcher.decide(t, x);
        let c = match mode {
            Mode::Stabilize => self.stabilize.control(t, x),
            // The switcher only decides between the two; anything else swings up.
            _ => self.swingup.control(t, x),
        };
        let (u, status) = if c.u.is_finite() { (c.u, c.status) } else { (0.0, SolverStatus::Fallback) };
        Control { u: u.clamp(-self.u_max, self.u_max), mode, status, ..c }
    }
    fn reset(&mut self) {
        self.switcher.reset();
        self.swingup.reset();
        self.stabilize.reset();
    }
    fn name(&self) -> &str {
        "hybrid"
    }
}

/// Settings of the region-of-attraction estimate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BasinSettings {
    /// Closed-loop run length from each start [s].
    pub duration: f64,
    /// Control period [s] (sampled-data loop, as the hybrid runs).
    pub period: f64,
    /// Actuator limit [N·m].
    pub u_max: f64,
    /// Captured when ‖wrap(x − x*)‖₂ < tol at the end of the run.
    pub tol: f64,
    /// Abandon a run (not captured) when |wrap(θ1 − π)| exceeds this [rad].
    pub give_up_th1: f64,
}

impl Default for BasinSettings {
    fn default() -> Self {
        Self { duration: 5.0, period: 0.02, u_max: 5.0, tol: 1e-2, give_up_th1: 1.5 }
    }
}

impl BasinSettings {
    pub fn validate(&self) -> Result<(), HybridError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(self.duration) && ok(self.period) && ok(self.u_max) && ok(self.tol) && ok(self.give_up_th1))
            || self.period > self.duration
        {
            return Err(HybridError::InvalidBasinSettings(format!("{self:?}")));
        }
        Ok(())
    }
}

/// Does the (saturated) controller bring x0 to x* within the run?
pub fn is_captured(
    plant: &Plant,
    controller: &mut dyn Controller,
    x0: &State,
    x_eq: &State,
    s: &BasinSettings,
) -> bool {
    controller.reset();
    let n = (s.duration / s.period).round() as usize;
    let mut x = *x0;
    for k in 0..n {
        let t = k as f64 * s.period;
        let c = controller.control(t, &x);
        let u = actuate(if c.u.is_finite() { c.u } else { 0.0 }, Some(s.u_max));
        x = match plant.step(t, &x, u, s.period) {
            Ok(v) => v,
            Err(_) => return false,
        };
        let e = state_error(&x, x_eq);
        if e[0].abs() > s.give_up_th1 {
            return false;
        }
        if e.norm() < 1e-3 * s.tol {
            return true;
        }
    }
    state_error(&x, x_eq).norm() < s.tol
}

/// One simulated start of the basin estimate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BasinSample {
    pub x0: [f64; 4],
    /// V(x0) = eᵀ S e.
    pub v: f64,
    pub captured: bool,
}

/// The result of [`estimate_basin`].
#[derive(Clone, Debug, Serialize)]
pub struct BasinEstimate {
    /// Captured fraction of states drawn uniformly from the course region.
    pub fraction_region: f64,
    /// … from the region scaled by `quarter_scale` in every direction.
    pub fraction_quarter: f64,
    pub quarter_scale: f64,
    /// min V(x0) over the failed samples (∞ when none failed).
    pub min_failed_v: f64,
    /// The recommended inner level c_in = safety · min_failed_v (or max V sampled when none failed).
    pub level: f64,
    pub safety: f64,
    pub samples_region: Vec<BasinSample>,
    pub samples_quarter: Vec<BasinSample>,
}

/// The model-error range of [`switch_level_on_plants`]: plants with one parameter moved.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSpread {
    /// Number of plants K (≥ 1).
    pub plants: usize,
    /// Factor range (lo, hi) of m1·lc1, I1, m2·lc2, m2, I2 (0 < lo ≤ hi).
    pub factor: (f64, f64),
    /// Value range of the viscous damping b1, b2 [N·m·s].
    pub damping: (f64, f64),
    /// Value range of the Coulomb friction cf1, cf2 [N·m].
    pub friction: (f64, f64),
    /// Seed of the plant draws.
    pub seed: u64,
}

impl Default for PlantSpread {
    /// 16 plants over the robustness protocol's ranges (factor 0.75–1.25, b ∈ ±0.1, cf ∈ ±0.2).
    fn default() -> Self {
        Self { plants: 16, factor: (0.75, 1.25), damping: (-0.1, 0.1), friction: (-0.2, 0.2), seed: 0 }
    }
}

impl PlantSpread {
    pub fn validate(&self) -> Result<(), HybridError> {
        let bad = |m: String| Err(HybridError::InvalidBasinSettings(m));
        if self.plants == 0 {
            return bad("plant_spread.plants must be >= 1".into());
        }
        let fin = |r: (f64, f64)| r.0.is_finite() && r.1.is_finite() && r.0 <= r.1;
        if !(fin(self.factor) && self.factor.0 > 0.0) {
            return bad(format!("plant_spread.factor = {:?} must be finite with 0 < lo <= hi", self.factor));
        }
        if !fin(self.damping) {
            return bad(format!("plant_spread.damping = {:?} must be finite with lo <= hi", self.damping));
        }
        if !fin(self.friction) {
            return bad(format!("plant_spread.friction = {:?} must be finite with lo <= hi", self.friction));
        }
        Ok(())
    }

    /// The K plants: each `nominal` with one of the nine parameters moved (uniform choice and level).
    pub fn draw(&self, nominal: &AcrobotParams) -> Vec<AcrobotParams> {
        let mut rng = Pcg64::seed_from_u64(self.seed);
        let mut u = |r: (f64, f64)| if r.0 < r.1 { rng.gen_range(r.0..r.1) } else { r.0 };
        (0..self.plants)
            .map(|_| {
                let mut p = *nominal;
                let which = u((0.0, 9.0)).floor() as usize;
                let (f, b, c) = (u(self.factor), u(self.damping), u(self.friction));
                match which {
                    0 => p.lc1 *= f,
                    1 => p.i1 *= f,
                    2 => p.lc2 *= f,
                    3 => p.m2 *= f,
                    4 => p.i2 *= f,
                    5 => p.b1 = b,
                    6 => p.b2 = b,
                    7 => p.cf1 = c,
                    _ => p.cf2 = c,
                }
                p
            })
            .collect()
    }
}

/// Uniform sample in the region around x*.
fn sample_in(region: &UprightRegion, x_eq: &State, rng: &mut Pcg64) -> State {
    State::new(
        x_eq[0] + rng.gen_range(-region.th1..region.th1),
        x_eq[1] + rng.gen_range(-region.th2..region.th2),
        x_eq[2] + rng.gen_range(-region.w1..region.w1),
        x_eq[3] + rng.gen_range(-region.w2..region.w2),
    )
}

/// Estimate the saturated controller's basin by simulation: `n` uniform starts in
/// `region` and `n` in `region.scaled(quarter_scale)`; the level
/// c_in = safety · min{V(x0) : failed} over both sets.
#[allow(clippy::too_many_arguments)]
pub fn estimate_basin(
    plant: &Plant,
    controller: &mut dyn Controller,
    region: &UprightRegion,
    x_eq: &State,
    s_mat: &Matrix4<f64>,
    n: usize,
    seed: u64,
    settings: &BasinSettings,
) -> Result<BasinEstimate, HybridError> {
    estimate_basin_over(std::slice::from_ref(plant), controller, region, x_eq, s_mat, n, seed, settings)
}

/// [`estimate_basin`] with sample i of each set run on `plants[i % plants.len()]`.
#[allow(clippy::too_many_arguments)]
pub fn estimate_basin_over(
    plants: &[Plant],
    controller: &mut dyn Controller,
    region: &UprightRegion,
    x_eq: &State,
    s_mat: &Matrix4<f64>,
    n: usize,
    seed: u64,
    settings: &BasinSettings,
) -> Result<BasinEstimate, HybridError> {
    settings.validate()?;
    if n == 0 || plants.is_empty() {
        return Err(HybridError::InvalidBasinSettings("need at least one sample and one plant".into()));
    }
    let quarter_scale = 0.25;
    let safety = 0.9;
    let mut rng = Pcg64::seed_from_u64(seed);
    let v_of = |x: &State| {
        let e = state_error(x, x_eq);
        e.dot(&(s_mat * e))
    };
    let mut run = |reg: &UprightRegion, rng: &mut Pcg64| -> Vec<BasinSample> {
        (0..n)
            .map(|i| {
                let x0 = sample_in(reg, x_eq, rng);
                let captured = is_captured(&plants[i % plants.len()], controller, &x0, x_eq, settings);
                BasinSample { x0: [x0[0], x0[1], x0[2], x0[3]], v: v_of(&x0), captured }
            })
            .collect()
    };
    let samples_region = run(region, &mut rng);
    let samples_quarter = run(&region.scaled(quarter_scale), &mut rng);
    let frac = |v: &[BasinSample]| v.iter().filter(|s| s.captured).count() as f64 / v.len() as f64;
    let all = samples_region.iter().chain(&samples_quarter);
    let min_failed_v = all.clone().filter(|s| !s.captured).map(|s| s.v).fold(f64::INFINITY, f64::min);
    let level = if min_failed_v.is_finite() { safety * min_failed_v } else { all.map(|s| s.v).fold(0.0, f64::max) };
    Ok(BasinEstimate {
        fraction_region: frac(&samples_region),
        fraction_quarter: frac(&samples_quarter),
        quarter_scale,
        min_failed_v,
        level,
        safety,
        samples_region,
        samples_quarter,
    })
}

/// A θ1–θ2 slice of the basin (ω1 = ω2 = 0): `grid × grid` starts over
/// |θ1 − π| ≤ span1, |θ2| ≤ span2. Returns (θ1 − π, θ2, captured) rows.
pub fn basin_slice(
    plant: &Plant,
    controller: &mut dyn Controller,
    x_eq: &State,
    span1: f64,
    span2: f64,
    grid: usize,
    settings: &BasinSettings,
) -> Result<Vec<(f64, f64, bool)>, HybridError> {
    settings.validate()?;
    if grid < 2 || !(span1.is_finite() && span1 > 0.0 && span2.is_finite() && span2 > 0.0) {
        return Err(HybridError::InvalidBasinSettings(format!("grid = {grid}, spans = ({span1}, {span2})")));
    }
    let mut out = Vec::with_capacity(grid * grid);
    for i in 0..grid {
        let e1 = -span1 + 2.0 * span1 * i as f64 / (grid - 1) as f64;
        for j in 0..grid {
            let e2 = -span2 + 2.0 * span2 * j as f64 / (grid - 1) as f64;
            let x0 = State::new(x_eq[0] + e1, x_eq[1] + e2, x_eq[2], x_eq[3]);
            out.push((e1, e2, is_captured(plant, controller, &x0, x_eq, settings)));
        }
    }
    Ok(out)
}

/// The switching level of the model-based hybrid and how it was found ([`switch_level`]).
#[derive(Clone, Debug)]
pub struct SwitchLevel {
    pub s: Matrix4<f64>,
    pub lqr: LqrController,
    pub basin: BasinEstimate,
    /// The ω = 0 slice: (θ1 − π, θ2, captured).
    pub slice: Vec<(f64, f64, bool)>,
    pub level: f64,
    /// `samples`, `slice` or `fixed`.
    pub level_from: &'static str,
}

/// V = eᵀ S e at a slice point (ω = 0).
pub fn v_slice(s: &Matrix4<f64>, e1: f64, e2: f64) -> f64 {
    let e = nalgebra::Vector4::new(e1, e2, 0.0, 0.0);
    e.dot(&(s * e))
}

/// The saturated LQR at upright (Q = diag(`q`), R = `r`, |u| ≤ `u_max`) and the hybrid's entry level
/// c_in: `safety` · the lowest V of a failed basin sample (course region and its quarter, `samples`
/// each, drawn with `seed`), lowered further when a point of the `grid × grid` ω = 0 slice inside the
/// course region fails below it; `fixed` overrides the estimate. The study's designs and the DDS
/// switcher node both call this, so they switch at the same level.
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
) -> Result<SwitchLevel, HybridError> {
    switch_level_on_plants(params, &SwitchLevelInputs { q, r, period, u_max, samples, seed, grid, fixed, spread: None })
}

/// The inputs of [`switch_level_on_plants`]: the arguments of [`switch_level`] by name, and the
/// perturbed plants.
#[derive(Clone, Copy, Debug)]
pub struct SwitchLevelInputs<'a> {
    /// The LQR's Q = diag(`q`) and R = `r`.
    pub q: &'a [f64; 4],
    pub r: f64,
    pub period: f64,
    pub u_max: f64,
    /// Basin samples per set, their seed, and the ω = 0 slice's grid.
    pub samples: usize,
    pub seed: u64,
    pub grid: usize,
    /// A fixed c_in instead of the estimate.
    pub fixed: Option<f64>,
    /// Run the basin samples on these plants (None: the nominal plant).
    pub spread: Option<&'a PlantSpread>,
}

/// [`switch_level`] with the basin samples run on the plants of `w.spread` (None: the nominal
/// plant, i.e. [`switch_level`]); the LQR is still designed on `params`, and the ω = 0 slice
/// stays the nominal plant's.
pub fn switch_level_on_plants(params: &AcrobotParams, w: &SwitchLevelInputs) -> Result<SwitchLevel, HybridError> {
    let SwitchLevelInputs { q, r, period, u_max, samples, seed, grid, fixed, spread } = *w;
    let err = |e: &dyn std::fmt::Display| HybridError::Design(e.to_string());
    let qm = diag_q(q).map_err(|e| err(&e))?;
    let (mut lqr, sol) = LqrController::upright_with_solution(params, &qm, r, Some(u_max)).map_err(|e| err(&e))?;
    let integrator = Integrator::Rk4 { substeps: 10 };
    let plant = Plant::new(*params, integrator).map_err(|e| err(&e))?;
    let plants = match spread {
        None => vec![plant],
        Some(sp) => {
            sp.validate()?;
            let drawn = sp.draw(params).into_iter().map(|p| Plant::new(p, integrator).map_err(|e| err(&e)));
            drawn.collect::<Result<Vec<_>, _>>()?
        }
    };
    let bs = BasinSettings { period, u_max, ..Default::default() };
    let region = UprightRegion::default();
    let basin = estimate_basin_over(&plants, &mut lqr, &region, &upright(), &sol.s, samples.max(1), seed, &bs)?;
    let slice = basin_slice(&plant, &mut lqr, &upright(), 2.0 * region.th1, 2.0 * region.th2, grid.max(2), &bs)?;
    let min_failed_slice = slice
        .iter()
        .filter(|(a, b, c)| !*c && a.abs() < region.th1 && b.abs() < region.th2)
        .map(|(a, b, _)| v_slice(&sol.s, *a, *b))
        .fold(f64::INFINITY, f64::min);
    let (level, level_from) = match fixed {
        Some(l) if !(l.is_finite() && l > 0.0) => {
            return Err(HybridError::InvalidSettings(format!("enter_level = {l} must be finite and > 0")))
        }
        Some(l) => (l, "fixed"),
        None if basin.safety * min_failed_slice < basin.level => (basin.safety * min_failed_slice, "slice"),
        None => (basin.level, "samples"),
    };
    lqr.reset();
    Ok(SwitchLevel { s: sol.s, lqr, basin, slice, level, level_from })
}

#[cfg(test)]
mod tests {
    use super::*;
    use acrobot_sim::model::upright;

    fn switcher() -> Switcher {
        let mut s = SwitcherSettings::new(Matrix4::identity(), 0.05);
        s.min_dwell_s = 0.1;
        Switcher::new(s).unwrap()
    }

    #[test]
    fn switches_in_only_inside_gate_and_level_with_hysteresis_out() {
        let mut sw = switcher();
        // In the course region but V = 0.2² + 0.4² = 0.2 > 0.05: stays in swing-up.
        assert_eq!(sw.decide(0.0, &State::new(PI + 0.2, 0.4, 0.0, 0.0)), Mode::Swingup);
        assert_eq!(sw.first_in_region(), Some(0.0));
        // Outside the gate even with small V (ω1 = 1.0 is not < 1).
        assert_eq!(sw.decide(0.1, &State::new(PI, 0.0, 1.0, 0.0)), Mode::Swingup);
        assert_eq!(sw.decide(0.2, &State::new(PI + 0.1, 0.1, 0.0, 0.0)), Mode::Stabilize);
        // Between the entry and exit sets (V = 0.13 < 0.2): stays (hysteresis).
        assert_eq!(sw.decide(0.5, &State::new(PI + 0.3, 0.2, 0.0, 0.0)), Mode::Stabilize);
        // Beyond the exit level: back to swing-up.
        assert_eq!(sw.decide(0.6, &State::new(PI + 0.3, 0.5, 0.0, 0.0)), Mode::Swingup);
        assert_eq!(
            sw.events(),
            &[SwitchEvent { t: 0.2, mode: Mode::Stabilize }, SwitchEvent { t: 0.6, mode: Mode::Swingup }]
        );
        // NaN keeps the mode; an unavailable stabilizer forces swing-up.
        assert_eq!(sw.decide(0.7, &State::new(f64::NAN, 0.0, 0.0, 0.0)), Mode::Swingup);
        assert_eq!(sw.decide_with(0.8, &upright(), false), Mode::Swingup);
        sw.reset();
        assert!(sw.events().is_empty());
    }

    #[test]
    fn dwell_time_blocks_an_immediate_return() {
        let mut sw = switcher();
        assert_eq!(sw.decide(1.0, &upright()), Mode::Stabilize);
        assert_eq!(sw.decide(1.05, &State::new(PI + 1.0, 0.0, 0.0, 0.0)), Mode::Stabilize);
        assert_eq!(sw.decide(1.2, &State::new(PI + 1.0, 0.0, 0.0, 0.0)), Mode::Swingup);
    }

    #[test]
    fn plant_spread_moves_one_parameter_within_its_range_and_is_seeded() {
        let nom = AcrobotParams::default();
        let sp = PlantSpread { plants: 200, ..Default::default() };
        let plants = sp.draw(&nom);
        assert_eq!(plants, sp.draw(&nom));
        assert_ne!(plants, PlantSpread { seed: 1, ..sp }.draw(&nom));
        let mut moved_kinds = std::collections::BTreeSet::new();
        for p in &plants {
            let ratios = [p.lc1 / nom.lc1, p.i1 / nom.i1, p.lc2 / nom.lc2, p.m2 / nom.m2, p.i2 / nom.i2];
            let values = [p.b1, p.b2, p.cf1, p.cf2];
            let moved: Vec<usize> =
                (0..9).filter(|&k| if k < 5 { ratios[k] != 1.0 } else { values[k - 5] != 0.0 }).collect();
            assert_eq!(moved.len(), 1, "{p:?}");
            let k = moved[0];
            moved_kinds.insert(k);
            match k {
                0..=4 => assert!((0.75..=1.25).contains(&ratios[k])),
                5 | 6 => assert!(values[k - 5].abs() <= 0.1),
                _ => assert!(values[k - 5].abs() <= 0.2),
            }
            assert_eq!((p.m1, p.l1, p.l2, p.g), (nom.m1, nom.l1, nom.l2, nom.g));
        }
        assert_eq!(moved_kinds.len(), 9);
        for bad in [
            PlantSpread { plants: 0, ..sp },
            PlantSpread { factor: (0.0, 1.0), ..sp },
            PlantSpread { damping: (0.1, -0.1), ..sp },
            PlantSpread { friction: (f64::NAN, 0.1), ..sp },
        ] {
            assert!(matches!(bad.validate(), Err(HybridError::InvalidBasinSettings(_))));
        }
    }

    #[test]
    fn switch_level_on_plants_none_is_the_nominal_level_and_a_spread_changes_the_samples() {
        let p = AcrobotParams::default();
        let q = [10.0, 10.0, 1.0, 1.0];
        let nominal = switch_level(&p, &q, 1.0, 0.02, 5.0, 40, 0, 2, None).unwrap();
        let w = SwitchLevelInputs {
            q: &q,
            r: 1.0,
            period: 0.02,
            u_max: 5.0,
            samples: 40,
            seed: 0,
            grid: 2,
            fixed: None,
            spread: None,
        };
        let none = switch_level_on_plants(&p, &w).unwrap();
        assert_eq!(nominal.level, none.level);
        let sp = PlantSpread { plants: 8, ..Default::default() };
        let spread = switch_level_on_plants(&p, &SwitchLevelInputs { spread: Some(&sp), ..w }).unwrap();
        // Same states (same seed), other plants: the verdicts differ somewhere.
        let pairs = nominal.basin.samples_region.iter().zip(&spread.basin.samples_region);
        assert!(pairs.clone().all(|(a, b)| a.x0 == b.x0));
        assert!(pairs.clone().any(|(a, b)| a.captured != b.captured));
        let bad = PlantSpread { plants: 0, ..sp };
        let r = switch_level_on_plants(&p, &SwitchLevelInputs { spread: Some(&bad), ..w });
        assert!(matches!(r, Err(HybridError::InvalidBasinSettings(_))));
    }

    #[test]
    fn bad_settings_are_typed_errors() {
        let base = SwitcherSettings::new(Matrix4::identity(), 0.05);
        let cases = [
            SwitcherSettings { enter_level: 0.0, ..base.clone() },
            SwitcherSettings { exit_level: 0.01, ..base.clone() },
            SwitcherSettings { exit_region_scale: 0.5, ..base.clone() },
            SwitcherSettings { s: -Matrix4::identity(), ..base.clone() },
            SwitcherSettings { region: UprightRegion { th1: f64::NAN, ..Default::default() }, ..base.clone() },
            SwitcherSettings { min_dwell_s: -1.0, ..base.clone() },
        ];
        for c in cases {
            assert!(matches!(Switcher::new(c), Err(HybridError::InvalidSettings(_))));
        }
        assert!(BasinSettings { period: 0.0, ..Default::default() }.validate().is_err());
    }
}
