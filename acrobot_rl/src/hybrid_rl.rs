//! The RL hybrid (course Task 5.4, issue 8): the course swing-up policy until the switching
//! condition, then the balancing policy — with the *same* [`Switcher`] /
//! [`HybridController`] as the model-based hybrid (`acrobot_control::hybrid`), only the
//! entry level differs and is chosen from the balancing policy's measured basin.
//!
//! **Switching condition.** With e = wrap(x − x*) and V(x) = eᵀ S e, S the upright LQR's
//! Riccati matrix (by default the model-based hybrid's Q = diag(10, 10, 1, 1), R = 1 — used only as the shape of the
//! level sets): `swingup → stabilize` when x is in the course region **and**
//! V(x) ≤ c_in. c_in comes from [`estimate_basin`] run on the balancing *policy*: the
//! largest V-sublevel set holding no failed sample, × the safety factor.
//!
//! Runs of the hybrid are made and judged by the study (`acrobot_study`: its runner and its
//! one success definition); this module only loads the policies and builds the controller.

use std::f64::consts::PI;
use std::path::Path;

use acrobot_control::estimator::{Estimated, EstimatorSettings};
use acrobot_control::hybrid::{
    basin_slice, estimate_basin, BasinEstimate, BasinSettings, HybridController, HybridError, Mode, Switcher,
    SwitcherSettings,
};
use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_control::robust;
use acrobot_sim::metrics::UprightRegion;
use acrobot_sim::simulate::{simulate_sampled, Integrator, Plant, SampledOptions};
use acrobot_sim::{AcrobotParams, State};
use nalgebra::Matrix4;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::course_task::{CaptureJudge, JudgeFactory, COURSE_U_MAX};
use crate::env::EpisodeDraw;
use crate::error::RlError;
use crate::policy_file::{Policy, PolicyController};
use crate::task::TaskConfig;

/// Errors of the RL hybrid.
#[derive(Debug, Error)]
pub enum RlHybridError {
    #[error(transparent)]
    Policy(#[from] RlError),
    #[error(transparent)]
    Hybrid(#[from] HybridError),
    #[error("LQR design failed: {0}")]
    Lqr(String),
    #[error("simulation: {0}")]
    Sim(#[from] acrobot_sim::SimError),
    #[error("the policies do not fit together: {0}")]
    Mismatch(String),
    #[error("invalid RL hybrid settings: {0}")]
    InvalidSettings(String),
}

/// Settings of the RL hybrid runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlHybridSettings {
    /// diag(Q), R of the LQR whose S shapes V.
    pub lqr_q: [f64; 4],
    pub lqr_r: f64,
    /// The inner entry level c_in (from [`balancer_basin`]).
    pub enter_level: f64,
    /// Leave `stabilize` when V > exit_factor · c_in or outside exit_region_scale × region.
    pub exit_factor: f64,
    pub exit_region_scale: f64,
    pub min_dwell_s: f64,
    /// Actuator limit [N·m].
    pub u_max: f64,
    /// Run length [s] (for the arrival states).
    pub duration: f64,
    /// RK4 substeps of the plant per control period.
    pub substeps: usize,
}

impl Default for RlHybridSettings {
    fn default() -> Self {
        Self {
            lqr_q: [10.0, 10.0, 1.0, 1.0],
            lqr_r: 1.0,
            enter_level: 1.0,
            exit_factor: 4.0,
            exit_region_scale: 1.5,
            min_dwell_s: 0.5,
            u_max: 5.0,
            duration: 30.0,
            substeps: 10,
        }
    }
}

impl RlHybridSettings {
    pub fn validate(&self) -> Result<(), RlHybridError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let ok = self.lqr_q.iter().all(|q| q.is_finite() && *q >= 0.0)
            && pos(self.lqr_r)
            && pos(self.enter_level)
            && self.exit_factor.is_finite()
            && self.exit_factor >= 1.0
            && self.exit_region_scale.is_finite()
            && self.exit_region_scale >= 1.0
            && self.min_dwell_s.is_finite()
            && self.min_dwell_s >= 0.0
            && pos(self.u_max)
            && pos(self.duration)
            && self.substeps > 0;
        if ok {
            Ok(())
        } else {
            Err(RlHybridError::InvalidSettings(format!("{self:?}")))
        }
    }
}

/// The upright LQR's Riccati S for `params` (the shape of V).
pub fn lqr_s(params: &AcrobotParams, q: &[f64; 4], r: f64) -> Result<Matrix4<f64>, RlHybridError> {
    let qm = diag_q(q).map_err(|e| RlHybridError::Lqr(e.to_string()))?;
    let (_, sol) =
        LqrController::upright_with_solution(params, &qm, r, None).map_err(|e| RlHybridError::Lqr(e.to_string()))?;
    Ok(sol.s)
}

/// The saturated upright LQR (the model-based balancer) with the same Q, R.
pub fn lqr_balancer(params: &AcrobotParams, q: &[f64; 4], r: f64, u_max: f64) -> Result<LqrController, RlHybridError> {
    let qm = diag_q(q).map_err(|e| RlHybridError::Lqr(e.to_string()))?;
    LqrController::upright(params, &qm, r, Some(u_max)).map_err(|e| RlHybridError::Lqr(e.to_string()))
}

/// The two loaded policies, checked to share plant and control period.
pub struct RlPolicies {
    pub swingup: Policy,
    pub balance: Policy,
}

impl RlPolicies {
    /// Load both policy directories; they must run on the same plant at the same period
    /// with a continuous torque action.
    pub fn load(swingup: &Path, balance: &Path) -> Result<Self, RlHybridError> {
        let (s, _) = Policy::load(swingup)?;
        let (b, _) = Policy::load(balance)?;
        Self::new(s, b)
    }
    pub fn new(swingup: Policy, balance: Policy) -> Result<Self, RlHybridError> {
        let (ts, tb) = (&swingup.task, &balance.task);
        if ts.acrobot.params != tb.acrobot.params {
            return Err(RlHybridError::Mismatch(format!(
                "plants differ: {:?} vs {:?}",
                ts.acrobot.params, tb.acrobot.params
            )));
        }
        if (ts.acrobot.dt - tb.acrobot.dt).abs() > 1e-12 {
            return Err(RlHybridError::Mismatch(format!(
                "control periods differ: {} vs {} s",
                ts.acrobot.dt, tb.acrobot.dt
            )));
        }
        if !(ts.is_continuous() && tb.is_continuous()) {
            return Err(RlHybridError::Mismatch("both policies need a continuous torque action".into()));
        }
        Ok(Self { swingup, balance })
    }
    pub fn params(&self) -> AcrobotParams {
        self.swingup.task.acrobot.params
    }
    /// The common control period [s].
    pub fn period(&self) -> f64 {
        self.swingup.task.acrobot.dt
    }
    pub fn plant(&self, substeps: usize) -> Result<Plant, RlHybridError> {
        Ok(Plant::new(self.params(), Integrator::Rk4 { substeps })?)
    }
    pub fn balancer(&self) -> PolicyController {
        PolicyController::new(self.balance.clone(), Mode::Stabilize)
    }
    pub fn swinger(&self) -> PolicyController {
        PolicyController::new(self.swingup.clone(), Mode::Swingup)
    }

    /// The hybrid: the same switcher as the model-based one, entry level from `settings`.
    pub fn hybrid(
        &self,
        settings: &RlHybridSettings,
    ) -> Result<HybridController<PolicyController, PolicyController>, RlHybridError> {
        self.hybrid_with(settings, self.balancer())
    }

    /// [`Self::hybrid`] with another stabilizing controller in place of the balance policy (a
    /// diagnosis: the swing-up policy handing over to, e.g., the saturated LQR).
    pub fn hybrid_with<B: acrobot_sim::Controller>(
        &self,
        settings: &RlHybridSettings,
        stabilize: B,
    ) -> Result<HybridController<PolicyController, B>, RlHybridError> {
        settings.validate()?;
        let s = lqr_s(&self.params(), &settings.lqr_q, settings.lqr_r)?;
        let mut sw = SwitcherSettings::new(s, settings.enter_level);
        sw.exit_level = settings.exit_factor * settings.enter_level;
        sw.exit_region_scale = settings.exit_region_scale;
        sw.min_dwell_s = settings.min_dwell_s;
        let switcher = Switcher::new(sw)?;
        Ok(HybridController::new(switcher, self.swinger(), stabilize, settings.u_max)?)
    }
}

/// Basin-estimate settings for a policy at its period: 5 s runs, ±u_max, captured when
/// ‖wrap(x − x*)‖ < 0.05 at the end (a policy holds with a small offset; the LQR side of
/// the comparison uses the same settings).
pub fn basin_settings(period: f64, u_max: f64) -> BasinSettings {
    BasinSettings { duration: 5.0, period, u_max, tol: 0.05, give_up_th1: 1.5 }
}

/// The balancing policy's basin (and, with the same samples, S and settings, the
/// saturated LQR's): `n` uniform samples in the course region and `n` in its quarter.
pub fn balancer_basin(
    p: &RlPolicies,
    s: &Matrix4<f64>,
    n: usize,
    seed: u64,
    u_max: f64,
) -> Result<BasinEstimate, RlHybridError> {
    let plant = p.plant(10)?;
    let mut bal = p.balancer();
    Ok(estimate_basin(
        &plant,
        &mut bal,
        &UprightRegion::default(),
        &upright_state(),
        s,
        n,
        seed,
        &basin_settings(p.period(), u_max),
    )?)
}

/// θ1–θ2 slice (ω = 0) of a controller's basin at the policies' plant and period.
pub fn slice(
    plant: &Plant,
    controller: &mut dyn acrobot_sim::Controller,
    period: f64,
    u_max: f64,
    grid: usize,
) -> Result<Vec<(f64, f64, bool)>, RlHybridError> {
    Ok(basin_slice(plant, controller, &upright_state(), 0.5, 1.0, grid, &basin_settings(period, u_max))?)
}

fn upright_state() -> State {
    State::new(PI, 0.0, 0.0, 0.0)
}

/// Starts from hanging down with uniform perturbations of ±`amp` in every component — the
/// same draw as `acrobot hybrid --starts N --seed S --perturbation amp`.
pub fn perturbed_starts(n: usize, seed: u64, amp: f64) -> Vec<State> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            State::new(
                rng.gen_range(-amp..=amp),
                rng.gen_range(-amp..=amp),
                rng.gen_range(-amp..=amp),
                rng.gen_range(-amp..=amp),
            )
        })
        .collect()
}

/// The first `per_start` states the swing-up policy (alone, no switch) passes through inside
/// `scale` × the course region from each start: the balancer's training starts "where the swing-up arrives".
pub fn arrival_states(
    p: &RlPolicies,
    starts: &[State],
    duration: f64,
    per_start: usize,
    scale: f64,
) -> Result<Vec<[f64; 4]>, RlHybridError> {
    let plant = p.plant(10)?;
    let region = UprightRegion::default();
    let mut out = vec![];
    for x0 in starts {
        let mut c = p.swinger();
        let opts = SampledOptions::new(p.period(), duration).with_u_max(5.0);
        let traj = simulate_sampled(&plant, &mut c, x0, &opts)?;
        let hits: Vec<[f64; 4]> = traj
            .x
            .iter()
            .filter(|x| region.scaled(scale).contains(x))
            .take(per_start)
            .map(|x| [x[0], x[1], x[2], x[3]])
            .collect();
        out.extend(hits);
    }
    Ok(out)
}

/// Strict capture (what the hybrid's success needs after a switch): the controller,
/// started at x0, keeps the state inside the course region for the whole run
/// (`settings.duration`) and ends within `settings.tol` of upright.
pub fn holds_in_region(
    plant: &Plant,
    controller: &mut dyn acrobot_sim::Controller,
    x0: &State,
    settings: &BasinSettings,
) -> bool {
    let region = UprightRegion::default();
    controller.reset();
    let n = (settings.duration / settings.period).round() as usize;
    let mut x = *x0;
    for k in 0..n {
        let t = k as f64 * settings.period;
        let c = controller.control(t, &x);
        let u = if c.u.is_finite() { c.u.clamp(-settings.u_max, settings.u_max) } else { 0.0 };
        x = match plant.step(t, &x, u, settings.period) {
            Ok(v) => v,
            Err(_) => return false,
        };
        if !region.contains(&x) {
            return false;
        }
    }
    acrobot_sim::metrics::state_error(&x, &upright_state()).norm() < settings.tol
}

/// The balancer's basin measured on the states where the switch can happen: swing-up
/// arrival states inside the course region. Returns (level, captured fraction, samples):
/// level = safety · min V over the arrivals the balancer does not capture (max V over the
/// arrivals when it captures all), with the same basin settings as [`balancer_basin`].
pub fn arrival_level(
    p: &RlPolicies,
    s: &Matrix4<f64>,
    arrivals: &[[f64; 4]],
    u_max: f64,
    safety: f64,
) -> Result<(f64, f64, usize), RlHybridError> {
    let plant = p.plant(10)?;
    let region = UprightRegion::default();
    let x_eq = upright_state();
    let bs = basin_settings(p.period(), u_max);
    let mut bal = p.balancer();
    let mut min_failed = f64::INFINITY;
    let mut max_v: f64 = 0.0;
    let (mut n, mut ok) = (0usize, 0usize);
    for a in arrivals {
        let x0 = State::from(*a);
        if !region.contains(&x0) {
            continue;
        }
        let e = acrobot_sim::metrics::state_error(&x0, &x_eq);
        let v = e.dot(&(s * e));
        n += 1;
        if holds_in_region(&plant, &mut bal, &x0, &bs) {
            ok += 1;
            max_v = max_v.max(v);
        } else {
            min_failed = min_failed.min(v);
        }
    }
    if n == 0 {
        return Err(RlHybridError::InvalidSettings("no arrival state inside the course region".into()));
    }
    let level = if min_failed.is_finite() { safety * min_failed } else { max_v };
    Ok((level, ok as f64 / n as f64, n))
}

/// The capture judge of the `swingup-held` tasks: the balancing policy, started at the
/// captured state, keeps it inside the course region for 5 s and ends within 0.05 of upright
/// ([`holds_in_region`], ±5 N·m, the plant with 10 RK4 substeps).
///
/// Handed an episode's draw ([`CaptureJudge::holds`] with `Some`), it judges on that episode
/// instead: the draw's plant, the balancer behind the study's state estimator (the default
/// [`EstimatorSettings`] on the nominal model, as `rl-dr` deploys it), the draw's delay,
/// velocity and torque noise (seeded streams from a per-judge counter, so a seeded training
/// run stays deterministic) and actuator response, for the same 5 s inside the course region,
/// ending inside the study's final tolerance ε = (0.1, 0.1, 0.5, 0.5).
pub struct PolicyJudge {
    controller: PolicyController,
    params: AcrobotParams,
    plant: Plant,
    settings: BasinSettings,
    calls: u64,
}

impl PolicyJudge {
    pub fn new(balancer: Policy, params: AcrobotParams) -> Result<Self, RlError> {
        let settings = basin_settings(balancer.task.acrobot.dt, COURSE_U_MAX);
        let plant = Plant::new(params, Integrator::Rk4 { substeps: 10 })?;
        Ok(Self { controller: PolicyController::new(balancer, Mode::Stabilize), params, plant, settings, calls: 0 })
    }

    /// The episode judgement (see the type's docs).
    fn holds_on(&mut self, x: &State, d: &EpisodeDraw) -> bool {
        const FINAL_TOLERANCE: [f64; 4] = [0.1, 0.1, 0.5, 0.5];
        let (h, u_max) = (self.settings.period, self.settings.u_max);
        let Ok(plant) = Plant::new(d.params, Integrator::Rk4 { substeps: 10 }) else { return false };
        let Ok(estimator) = robust::estimator(&self.params, &EstimatorSettings::default(), h, u_max) else {
            return false;
        };
        self.calls += 1;
        let seed = self.calls.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut o = SampledOptions::new(h, self.settings.duration).with_u_max(u_max);
        o.torque_noise = (d.torque_noise > 0.0).then_some((d.torque_noise, seed));
        o.velocity_noise = (d.velocity_noise > 0.0).then_some((d.velocity_noise, seed.wrapping_add(1)));
        o.torque_response = (d.torque_response != 1.0).then_some(d.torque_response);
        o.delay_s = d.delay_s;
        acrobot_sim::Controller::reset(&mut self.controller);
        let mut c = Estimated::new(estimator, &mut self.controller);
        let Ok(tr) = simulate_sampled(&plant, &mut c, x, &o) else { return false };
        let region = UprightRegion::default();
        let last = tr.x.last().copied().unwrap_or(*x);
        let e = acrobot_sim::metrics::state_error(&last, &upright_state());
        tr.x.iter().all(|s| region.contains(s)) && e.iter().zip(FINAL_TOLERANCE).all(|(e, tol)| e.abs() < tol)
    }
}

impl CaptureJudge for PolicyJudge {
    fn holds(&mut self, x: &State, episode: Option<&EpisodeDraw>) -> bool {
        match episode {
            Some(d) => self.holds_on(x, d),
            None => holds_in_region(&self.plant, &mut self.controller, x, &self.settings),
        }
    }
}

/// The judge factory a task needs (None when it judges no captures): the policy directory
/// `course.objective.capture_policy` is loaded once, as given when it exists from the working
/// directory, else relative to `root` (the caller's base for relative paths).
pub fn judge_factory(task: &TaskConfig, root: Option<&Path>) -> Result<Option<JudgeFactory>, RlError> {
    let Some(dir) = task.course.as_ref().and_then(|c| c.capture_policy()) else { return Ok(None) };
    let mut path = std::path::PathBuf::from(dir);
    if let (true, Some(r)) = (path.is_relative() && !path.exists(), root) {
        path = r.join(dir);
    }
    let (balancer, _) = Policy::load(&path)?;
    let params = task.acrobot.params;
    PolicyJudge::new(balancer.clone(), params)?;
    Ok(Some(std::sync::Arc::new(move || {
        Box::new(PolicyJudge::new(balancer.clone(), params).expect("checked when the factory was made"))
            as Box<dyn CaptureJudge>
    })))
}

/// Builds `task`'s env stack with a judge from `judges` when there is one.
pub fn build_env(task: &TaskConfig, judges: Option<&JudgeFactory>) -> Result<Box<dyn crate::env::Env>, RlError> {
    match judges {
        Some(f) => task.build_judged(f()),
        None => task.build(),
    }
}
