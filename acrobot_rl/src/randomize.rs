//! Domain randomization (issue 14): a base env on the course plant whose plant parameters,
//! sensor and actuator change every episode over the robustness protocol's ranges.
//!
//! [`RandomizedAcrobot`] replaces [`crate::AcrobotEnv`] at the bottom of a task's stack when
//! the task has a [`Randomization`]. It integrates [`acrobot_sim::Plant`]'s dynamics (with
//! viscous damping b and Coulomb friction cf, which Gymnasium's `dsdt` does not have) with
//! RK4 substeps and applies, per control period, exactly what the study's sampled loop
//! (`acrobot_sim::simulate::simulate_sampled`) applies in a robustness run:
//!
//! * the policy at t_k sees x(t_k − d) (x0 before t = 0), linearly interpolated between the
//!   recorded RK4 substeps, with N(0, σ_v²) added to ω1, ω2;
//! * its torque goes through the actuator u_f,k = sat(u_f,k−1 + k_r (u_k − u_f,k−1)) (u_f,−1 = 0),
//!   then u_applied = sat(u_f,k + N(0, σ_u²)), held over the period.
//!
//! Per episode (on reset) every dimension is drawn uniformly from its range — with probability
//! `p_active` per dimension, else it keeps its nominal value: m1·lc1 (through lc1), I1, m2·lc2
//! (through lc2), m2, I2 as factors of the nominal values (as `acrobot_study`'s `ModelParam::apply`
//! moves them), b1, b2, cf1, cf2 as values, and σ_v, σ_u, k_r, d. The default ranges are the
//! protocol's ([`acrobot_sim::protocol`]), so training covers what the evaluation varies.
//!
//! **Curriculum** ([`Curriculum`]): with scale s ∈ [s0, 1], a range [lo, hi] around its nominal
//! value n becomes [n + s (lo − n), n + s (hi − n)]; s grows linearly from s0 to 1 over the first
//! `episodes` episodes of each env (counted per env, so a seeded run stays deterministic).
//!
//! Reward and success are computed by the wrappers above from `info.state`, the *true* state;
//! only the observation is delayed and noisy.
//!
//! **Estimator** ([`RandomizedAcrobot::with_estimator`], the task's `estimator`): the policy sees
//! the study's state estimate instead of the raw measurement, exactly as the `rl-dr` design
//! deploys it (`acrobot_control::estimator::Estimated` in front of the policies): at t_k the
//! estimator, on the nominal model, takes the measurement y_k (delayed, noisy, in f64) and the
//! torques commanded so far and gives x̃_k, whose observation the policy gets; the commanded
//! torque u_k is recorded at t_k. The estimator's period and torque limit are the env's
//! (`dt`, `u_max`), whatever the settings say.

use acrobot_control::estimator::{EstimatorSettings, StateEstimator};
use acrobot_sim::protocol;
use acrobot_sim::{AcrobotParams, Integrator, Plant, State};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::acrobot::{check_obs_buffer, observation, AcrobotConfig, StartDistribution};
use crate::env::{Action, Env, Info, ResetOptions, Space, Transition};
use crate::error::RlError;

/// Linear growth of the randomization ranges.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curriculum {
    /// Scale of every range at the first episode (0 = nominal only, 1 = full ranges).
    pub start_scale: f64,
    /// Episodes (per env) until the full ranges.
    pub episodes: u64,
}

/// What is randomized per episode, and over which ranges (`[lo, hi]`, `lo ≤ hi`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Randomization {
    /// Factors of m1·lc1 (moved through lc1), I1, m2·lc2 (through lc2), m2, I2.
    pub m1_lc1: Vec<f64>,
    #[serde(rename = "I1")]
    pub i1: Vec<f64>,
    pub m2_lc2: Vec<f64>,
    pub m2: Vec<f64>,
    #[serde(rename = "I2")]
    pub i2: Vec<f64>,
    /// Viscous damping b1, b2 [N·m·s] and Coulomb friction cf1, cf2 [N·m] (values).
    pub b1: Vec<f64>,
    pub b2: Vec<f64>,
    pub cf1: Vec<f64>,
    pub cf2: Vec<f64>,
    /// σ of the velocity measurement noise [rad/s].
    pub velocity_noise: Vec<f64>,
    /// σ of the torque noise [N·m].
    pub torque_noise: Vec<f64>,
    /// Actuator response factor k_r (1 = ideal).
    pub torque_response: Vec<f64>,
    /// Measurement delay d [s].
    pub delay_s: Vec<f64>,
    /// Probability that a dimension is drawn in an episode (else it stays nominal).
    pub p_active: f64,
    /// Move at most one dimension per episode, as the robustness protocol does: with probability
    /// `p_active` the episode draws one dimension, chosen uniformly among the 13, over its range and
    /// keeps the others nominal; otherwise the whole episode is nominal. (false: every dimension
    /// is drawn independently with probability `p_active`.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub one_at_a_time: bool,
    /// Actuator limit of the randomized actuator [N·m].
    pub u_max: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub curriculum: Option<Curriculum>,
}

impl Default for Randomization {
    /// The robustness protocol's ranges, every dimension active.
    fn default() -> Self {
        let r = |v: (f64, f64)| vec![v.0, v.1];
        Self {
            m1_lc1: r(protocol::MODEL_FACTOR),
            i1: r(protocol::MODEL_FACTOR),
            m2_lc2: r(protocol::MODEL_FACTOR),
            m2: r(protocol::MODEL_FACTOR),
            i2: r(protocol::MODEL_FACTOR),
            b1: r(protocol::DAMPING),
            b2: r(protocol::DAMPING),
            cf1: r(protocol::FRICTION),
            cf2: r(protocol::FRICTION),
            velocity_noise: r(protocol::VELOCITY_NOISE),
            torque_noise: r(protocol::TORQUE_NOISE),
            torque_response: r(protocol::TORQUE_RESPONSE),
            delay_s: r(protocol::DELAY),
            p_active: 1.0,
            one_at_a_time: false,
            u_max: 5.0,
            curriculum: None,
        }
    }
}

/// The per-episode draw (defined with the env interface, which hands it up the stack).
pub use crate::env::EpisodeDraw;

impl Randomization {
    /// The ranges with their field names, nominal values and lower bounds (`lo` must be
    /// `> bound` when strict, `>= bound` otherwise).
    fn ranges(&self) -> [(&'static str, &Vec<f64>, f64, f64, bool); 13] {
        [
            ("m1_lc1", &self.m1_lc1, 1.0, 0.0, true),
            ("I1", &self.i1, 1.0, 0.0, true),
            ("m2_lc2", &self.m2_lc2, 1.0, 0.0, true),
            ("m2", &self.m2, 1.0, 0.0, true),
            ("I2", &self.i2, 1.0, 0.0, true),
            ("b1", &self.b1, 0.0, f64::NEG_INFINITY, false),
            ("b2", &self.b2, 0.0, f64::NEG_INFINITY, false),
            ("cf1", &self.cf1, 0.0, f64::NEG_INFINITY, false),
            ("cf2", &self.cf2, 0.0, f64::NEG_INFINITY, false),
            ("velocity_noise", &self.velocity_noise, 0.0, 0.0, false),
            ("torque_noise", &self.torque_noise, 0.0, 0.0, false),
            ("torque_response", &self.torque_response, 1.0, 0.0, true),
            ("delay_s", &self.delay_s, 0.0, 0.0, false),
        ]
    }

    /// Every range non-empty, `[lo, hi]` with lo ≤ hi, finite and within its bound; an error
    /// names the field (`randomization.<field>`).
    pub fn validate(&self) -> Result<(), RlError> {
        let bad = |f: &str, m: String| Err(RlError::InvalidConfig(format!("randomization.{f}: {m}")));
        for (name, r, _, bound, strict) in self.ranges() {
            if r.is_empty() {
                return bad(name, "the range is empty (expected [lo, hi])".into());
            }
            if r.len() != 2 {
                return bad(name, format!("expected [lo, hi], got {} values", r.len()));
            }
            if !(r[0].is_finite() && r[1].is_finite()) {
                return bad(name, format!("range [{}, {}] is not finite", r[0], r[1]));
            }
            if r[0] > r[1] {
                return bad(name, format!("range [{}, {}] is inverted (lo > hi)", r[0], r[1]));
            }
            if (strict && r[0] <= bound) || (!strict && r[0] < bound) {
                return bad(name, format!("lo = {} must be {} {bound}", r[0], if strict { ">" } else { ">=" }));
            }
        }
        if !(self.p_active.is_finite() && (0.0..=1.0).contains(&self.p_active)) {
            return bad("p_active", format!("{} must be in [0, 1]", self.p_active));
        }
        if !(self.u_max.is_finite() && self.u_max > 0.0) {
            return bad("u_max", format!("{} must be finite and > 0", self.u_max));
        }
        if let Some(c) = &self.curriculum {
            if !(c.start_scale.is_finite() && (0.0..=1.0).contains(&c.start_scale)) {
                return bad("curriculum.start_scale", format!("{} must be in [0, 1]", c.start_scale));
            }
        }
        Ok(())
    }

    /// The range scale at episode `n` (counted from 0).
    pub fn scale(&self, n: u64) -> f64 {
        match &self.curriculum {
            None => 1.0,
            Some(c) if c.episodes == 0 => 1.0,
            Some(c) => (c.start_scale + (1.0 - c.start_scale) * n as f64 / c.episodes as f64).min(1.0),
        }
    }

    /// Draw one episode's plant and disturbances around `nominal` at range scale `s`.
    pub fn draw(&self, nominal: &AcrobotParams, s: f64, rng: &mut Pcg64) -> EpisodeDraw {
        let mut v = [0.0; 13];
        let single = self.one_at_a_time.then(|| (rng.gen_bool(self.p_active), rng.gen_range(0..v.len())));
        for (k, (_, r, nom, _, _)) in self.ranges().into_iter().enumerate() {
            let (lo, hi) = (nom + s * (r[0] - nom), nom + s * (r[1] - nom));
            // Both draws happen every episode so that the stream does not depend on p_active.
            let active = rng.gen_bool(self.p_active);
            let x = if hi > lo { rng.gen_range(lo..=hi) } else { lo };
            let active = match single {
                Some((moved, j)) => moved && j == k,
                None => active,
            };
            v[k] = if active { x } else { nom };
        }
        let mut p = *nominal;
        p.lc1 *= v[0];
        p.i1 *= v[1];
        p.lc2 *= v[2];
        p.m2 *= v[3];
        p.i2 *= v[4];
        p.b1 = v[5];
        p.b2 = v[6];
        p.cf1 = v[7];
        p.cf2 = v[8];
        EpisodeDraw { params: p, velocity_noise: v[9], torque_noise: v[10], torque_response: v[11], delay_s: v[12] }
    }
}

/// The randomized base env (see the module docs). Continuous actions only (the torque).
pub struct RandomizedAcrobot {
    cfg: AcrobotConfig,
    rand: Randomization,
    rng: Pcg64,
    episodes: u64,
    draw: EpisodeDraw,
    plant: Plant,
    x: Option<State>,
    t: f64,
    u_filtered: f64,
    last_u: f64,
    hist_t: Vec<f64>,
    hist_x: Vec<State>,
    estimator: Option<StateEstimator>,
}

impl RandomizedAcrobot {
    pub fn new(cfg: AcrobotConfig, rand: Randomization) -> Result<Self, RlError> {
        cfg.validate()?;
        rand.validate()?;
        let plant = Plant::new(cfg.params, Integrator::Rk4 { substeps: 1 })?;
        let draw = EpisodeDraw {
            params: cfg.params,
            velocity_noise: 0.0,
            torque_noise: 0.0,
            torque_response: 1.0,
            delay_s: 0.0,
        };
        Ok(Self {
            cfg,
            rand,
            rng: Pcg64::seed_from_u64(0),
            episodes: 0,
            draw,
            plant,
            x: None,
            t: 0.0,
            u_filtered: 0.0,
            last_u: 0.0,
            hist_t: vec![],
            hist_x: vec![],
            estimator: None,
        })
    }

    /// The policy observes the state estimate (see the module docs); the error names the bad
    /// setting.
    pub fn with_estimator(mut self, settings: EstimatorSettings) -> Result<Self, RlError> {
        let s = EstimatorSettings { period: self.cfg.dt, u_max: self.rand.u_max, ..settings };
        let e =
            StateEstimator::new(self.cfg.params, s).map_err(|e| RlError::InvalidConfig(format!("estimator: {e}")))?;
        self.estimator = Some(e);
        Ok(self)
    }

    /// This episode's plant and disturbances.
    pub fn episode(&self) -> &EpisodeDraw {
        &self.draw
    }

    /// x(t) from the recorded substeps (x0 before the first), linearly interpolated.
    fn state_at(&self, t: f64) -> State {
        let k = self.hist_t.partition_point(|tk| *tk <= t);
        if k == 0 {
            return self.hist_x[0];
        }
        if k == self.hist_t.len() {
            return self.hist_x[k - 1];
        }
        let (t0, t1) = (self.hist_t[k - 1], self.hist_t[k]);
        let a = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        self.hist_x[k - 1] + (self.hist_x[k] - self.hist_x[k - 1]) * a
    }

    fn measure(&mut self, obs: &mut [f32]) {
        let mut m = self.state_at(self.t - self.draw.delay_s);
        if self.draw.velocity_noise > 0.0 {
            let n = Normal::new(0.0, self.draw.velocity_noise).expect("sigma validated >= 0");
            m[2] += n.sample(&mut self.rng);
            m[3] += n.sample(&mut self.rng);
        }
        if let Some(x) = self.estimator.as_mut().and_then(|e| e.update(self.t, &m)) {
            m = x;
        }
        observation(&[m[0], m[1], m[2], m[3]], obs);
    }
}

impl Env for RandomizedAcrobot {
    fn observation_space(&self) -> Space {
        self.cfg.observation_space()
    }
    fn action_space(&self) -> Space {
        self.cfg.action_space()
    }
    fn obs_dim(&self) -> usize {
        6
    }
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info, RlError> {
        check_obs_buffer(obs)?;
        if let Some(s) = seed {
            self.rng = Pcg64::seed_from_u64(s ^ 0xd0_3a1e);
        }
        let scale = self.rand.scale(self.episodes);
        self.episodes += 1;
        self.draw = self.rand.draw(&self.cfg.params, scale, &mut self.rng);
        self.plant = Plant::new(self.draw.params, Integrator::Rk4 { substeps: 1 })?;
        let x0 = match (options.state, &self.cfg.start) {
            (Some(s), _) => s,
            (None, StartDistribution::Box { center, half_width }) => {
                let mut s = *center;
                for i in 0..4 {
                    if half_width[i] > 0.0 {
                        s[i] += self.rng.gen_range(-half_width[i]..half_width[i]);
                    }
                }
                s
            }
            (None, StartDistribution::Gym { low, high }) => {
                let (lo, hi) = (options.low.unwrap_or(*low), options.high.unwrap_or(*high));
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(RlError::InvalidInput(format!("reset bounds low = {lo}, high = {hi}")));
                }
                let mut s = [0.0; 4];
                for v in s.iter_mut() {
                    *v = if hi > lo { self.rng.gen_range(lo..hi) } else { lo };
                }
                s
            }
        };
        if x0.iter().any(|v| !v.is_finite()) {
            return Err(RlError::InvalidInput(format!("state {x0:?} is not finite")));
        }
        let x = State::from(x0);
        self.x = Some(x);
        self.t = 0.0;
        self.u_filtered = 0.0;
        self.last_u = 0.0;
        self.hist_t.clear();
        self.hist_x.clear();
        self.hist_t.push(0.0);
        self.hist_x.push(x);
        if let Some(e) = self.estimator.as_mut() {
            e.reset();
        }
        self.measure(obs);
        Ok(Info::new(&x, 0.0))
    }
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let mut x = self.x.ok_or(RlError::NotReset)?;
        check_obs_buffer(obs)?;
        let u = match action {
            Action::Continuous(u) if u.is_finite() => u,
            other => {
                return Err(RlError::InvalidAction(format!("{other:?}: the randomized env takes a finite torque")))
            }
        };
        self.last_u = u;
        if let Some(e) = self.estimator.as_mut() {
            e.record(self.t, u);
        }
        let m = self.rand.u_max;
        self.u_filtered = (self.u_filtered + self.draw.torque_response * (u - self.u_filtered)).clamp(-m, m);
        let mut applied = self.u_filtered;
        if self.draw.torque_noise > 0.0 {
            applied += Normal::new(0.0, self.draw.torque_noise).expect("sigma validated >= 0").sample(&mut self.rng);
        }
        let applied = applied.clamp(-m, m);
        let n = self.cfg.substeps;
        let h = self.cfg.dt / n as f64;
        for i in 0..n {
            x = self.plant.step(self.t + i as f64 * h, &x, applied, h)?;
            self.hist_t.push(self.t + (i + 1) as f64 * h);
            self.hist_x.push(x);
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(RlError::InvalidInput(format!("state became non-finite: {x:?}")));
        }
        self.t += self.cfg.dt;
        self.x = Some(x);
        // Keep only what the delay can reach (plus one period).
        let keep_from = self.t - self.draw.delay_s - 2.0 * self.cfg.dt;
        let cut = self.hist_t.partition_point(|tk| *tk < keep_from).saturating_sub(1);
        if cut > 64 {
            self.hist_t.drain(..cut);
            self.hist_x.drain(..cut);
        }
        self.measure(obs);
        Ok(Transition { reward: -1.0, terminated: false, truncated: false, info: Info::new(&x, u) })
    }
    fn state(&self) -> State {
        self.x.unwrap_or_else(State::zeros)
    }
    fn episode(&self) -> Option<EpisodeDraw> {
        Some(self.draw)
    }
    fn last_torque(&self) -> f64 {
        self.last_u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::course_task::course_acrobot;

    fn env(r: Randomization) -> RandomizedAcrobot {
        let start = StartDistribution::Box { center: [0.0; 4], half_width: [0.0; 4] };
        RandomizedAcrobot::new(course_acrobot(start), r).expect("env")
    }

    #[test]
    fn nominal_draw_matches_the_plant_simulation() {
        // All ranges collapsed onto the nominal values: the env is the study's sampled loop.
        let nominal = Randomization {
            m1_lc1: vec![1.0, 1.0],
            i1: vec![1.0, 1.0],
            m2_lc2: vec![1.0, 1.0],
            m2: vec![1.0, 1.0],
            i2: vec![1.0, 1.0],
            b1: vec![0.0, 0.0],
            b2: vec![0.0, 0.0],
            cf1: vec![0.0, 0.0],
            cf2: vec![0.0, 0.0],
            velocity_noise: vec![0.0, 0.0],
            torque_noise: vec![0.0, 0.0],
            torque_response: vec![1.0, 1.0],
            delay_s: vec![0.0, 0.0],
            ..Default::default()
        };
        let mut e = env(nominal);
        let x0 = [0.1, -0.2, 0.3, 0.0];
        e.reset(Some(1), &ResetOptions::at(x0)).expect("reset");
        let plant = Plant::new(AcrobotParams::course(), Integrator::Rk4 { substeps: 10 }).expect("plant");
        let mut x = State::from(x0);
        for k in 0..20 {
            let u = (k as f64 * 0.7).sin() * 4.0;
            let t = e.step_into(Action::Continuous(u), &mut [0.0; 6]).expect("step");
            x = plant.step(k as f64 * 0.05, &x, u, 0.05).expect("plant step");
            let d = (State::from(t.info.state) - x).norm();
            assert!(d < 1e-9, "step {k}: {d}");
        }
    }

    #[test]
    fn one_at_a_time_moves_a_single_dimension_like_the_protocol() {
        let r = Randomization { p_active: 0.8, one_at_a_time: true, ..Randomization::default() };
        let p = AcrobotParams::course();
        let mut rng = Pcg64::seed_from_u64(9);
        let nominal = Randomization { p_active: 0.0, ..r.clone() }.draw(&p, 1.0, &mut Pcg64::seed_from_u64(0));
        let moved = |d: &EpisodeDraw| {
            let q = d.params;
            [
                q.lc1 != p.lc1,
                q.i1 != p.i1,
                q.lc2 != p.lc2,
                q.m2 != p.m2,
                q.i2 != p.i2,
                q.b1 != p.b1,
                q.b2 != p.b2,
                q.cf1 != p.cf1,
                q.cf2 != p.cf2,
                d.velocity_noise != nominal.velocity_noise,
                d.torque_noise != nominal.torque_noise,
                d.torque_response != nominal.torque_response,
                d.delay_s != nominal.delay_s,
            ]
        };
        let (mut per_dim, mut untouched) = ([0usize; 13], 0);
        for _ in 0..2000 {
            let m = moved(&r.draw(&p, 1.0, &mut rng));
            let n = m.iter().filter(|b| **b).count();
            assert!(n <= 1, "{m:?}");
            untouched += (n == 0) as usize;
            m.iter().enumerate().for_each(|(k, b)| per_dim[k] += *b as usize);
        }
        assert!((300..500).contains(&untouched), "≈ 20 % nominal episodes: {untouched}");
        assert!(per_dim.iter().all(|c| (80..170).contains(c)), "every dimension ≈ 1/13 of 80 %: {per_dim:?}");
        let json = serde_json::to_string(&r).expect("json");
        assert!(json.contains("one_at_a_time"));
        let plain = serde_json::to_string(&Randomization::default()).expect("json");
        assert!(!plain.contains("one_at_a_time"), "the default stays out of older task files");
    }

    #[test]
    fn draws_cover_the_ranges_and_are_seeded() {
        let r = Randomization::default();
        let p = AcrobotParams::course();
        let mut rng = Pcg64::seed_from_u64(3);
        let draws: Vec<EpisodeDraw> = (0..200).map(|_| r.draw(&p, 1.0, &mut rng)).collect();
        let f: Vec<f64> = draws.iter().map(|d| d.params.m2 / p.m2).collect();
        assert!(f.iter().all(|v| (0.75..=1.25).contains(v)));
        assert!(f.iter().any(|v| *v < 0.8) && f.iter().any(|v| *v > 1.2));
        assert!(draws.iter().all(|d| (0.0..=0.04).contains(&d.delay_s)));
        let mut rng2 = Pcg64::seed_from_u64(3);
        assert_eq!(r.draw(&p, 1.0, &mut rng2), draws[0]);
        // a curriculum starts narrow
        let c = Randomization { curriculum: Some(Curriculum { start_scale: 0.0, episodes: 10 }), ..r.clone() };
        assert_eq!(c.scale(0), 0.0);
        assert_eq!(c.draw(&p, c.scale(0), &mut rng).params, p);
        assert_eq!(c.scale(20), 1.0);
    }

    #[test]
    fn bad_ranges_name_the_field() {
        type Case = (fn(&mut Randomization), &'static str, &'static str);
        let cases: [Case; 5] = [
            (|r| r.m2 = vec![], "randomization.m2", "empty"),
            (|r| r.delay_s = vec![0.04, 0.0], "randomization.delay_s", "inverted"),
            (|r| r.torque_noise = vec![0.0, f64::NAN], "randomization.torque_noise", "not finite"),
            (|r| r.i1 = vec![0.0, 1.2], "randomization.I1", "must be >"),
            (|r| r.p_active = 2.0, "randomization.p_active", "[0, 1]"),
        ];
        for (f, field, what) in cases {
            let mut r = Randomization::default();
            f(&mut r);
            let e = r.validate().expect_err(field).to_string();
            assert!(e.contains(field) && e.contains(what), "{e}");
        }
        assert!(Randomization::default().validate().is_ok());
    }
}
