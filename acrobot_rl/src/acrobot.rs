//! Gymnasium's `Acrobot-v1` (`gymnasium/envs/classic_control/acrobot.py`, 1.x), ported
//! operation for operation.
//!
//! The system is chaotic, so the port follows Gymnasium's floating-point operation order:
//! `_dsdt` (book dynamics) with
//!
//! ```text
//! d1   = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos θ2) + I1 + I2
//! d2   = m2 (lc2² + l1 lc2 cos θ2) + I2
//! φ2   = m2 lc2 g cos(θ1 + θ2 − π/2)
//! φ1   = −m2 l1 lc2 θ̇2² sin θ2 − 2 m2 l1 lc2 θ̇2 θ̇1 sin θ2 + (m1 lc1 + m2 l1) g cos(θ1 − π/2) + φ2
//! θ̈2   = (a + d2/d1 φ1 − m2 l1 lc2 θ̇1² sin θ2 − φ2) / (m2 lc2² + I2 − d2²/d1)
//! θ̈1   = −(d2 θ̈2 + φ1) / d1
//! ```
//!
//! (note φ1's `θ̇2 · θ̇1` order, unlike the course's `acrobot_dynamics`), then Gymnasium's
//! single classic RK4 step over [0, dt] with the torque held, `wrap` of both angles into
//! [−π, π] (repeated ± 2π), `bound` of the velocities to ±4π and ±9π, the float32
//! observation `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]`, reward −1 until
//! `−cos θ1 − cos(θ2 + θ1) > 1`, which terminates with reward 0. The 500-step truncation
//! is [`crate::wrappers::TimeLimit`] (as `gym.make` adds it).
//!
//! Reset draws `uniform(low, high, 4)` from numpy's PCG64 ([`crate::seeding`]) and rounds
//! to float32, as Gymnasium does; [`ResetOptions::state`] starts from an explicit float64
//! state. [`StartDistribution::Box`] (around any centre, no float32 rounding) and the
//! plant / time-step fields of [`AcrobotConfig`] are the knobs later tasks use
//! (course plant g = 9.81, dt = 0.02–0.05 s, starts near upright).

use std::f64::consts::PI;

use acrobot_sim::{AcrobotParams, State};
use serde::{Deserialize, Serialize};

use crate::env::{Action, Env, Info, ResetOptions, Space, Transition};
use crate::error::RlError;
use crate::seeding::NpRandom;

/// How `reset` draws the start state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StartDistribution {
    /// Gymnasium: every component `uniform(low, high)`, then rounded to float32.
    Gym { low: f64, high: f64 },
    /// `center + uniform(−half_width, half_width)` per component (float64, no rounding).
    Box { center: [f64; 4], half_width: [f64; 4] },
}

impl Default for StartDistribution {
    fn default() -> Self {
        StartDistribution::Gym { low: -0.1, high: 0.1 }
    }
}

/// The base environment's settings; [`Default`] is exactly Gymnasium's `Acrobot-v1`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcrobotConfig {
    /// Plant (Gymnasium: [`AcrobotParams::gymnasium`], g = 9.8).
    pub params: AcrobotParams,
    /// Control period = RK4 step [s] (Gymnasium 0.2).
    pub dt: f64,
    /// Velocity bounds (Gymnasium 4π, 9π).
    pub max_vel_1: f64,
    pub max_vel_2: f64,
    /// Torques of the discrete actions (Gymnasium [−1, 0, +1]).
    pub avail_torque: Vec<f64>,
    /// Base termination: tip height strictly above this (Gymnasium 1.0). `None` disables it.
    pub terminate_height: Option<f64>,
    pub start: StartDistribution,
    /// RK4 steps per control period (Gymnasium: 1). The course tasks use the in-process
    /// plant's 10 ([`acrobot_sim::Plant`] default), so policies train on the plant they run on.
    #[serde(default = "one")]
    pub substeps: usize,
}

fn one() -> usize {
    1
}

impl Default for AcrobotConfig {
    fn default() -> Self {
        Self {
            params: AcrobotParams::gymnasium(),
            dt: 0.2,
            max_vel_1: 4.0 * PI,
            max_vel_2: 9.0 * PI,
            avail_torque: vec![-1.0, 0.0, 1.0],
            terminate_height: Some(1.0),
            start: StartDistribution::default(),
            substeps: 1,
        }
    }
}

impl AcrobotConfig {
    pub fn validate(&self) -> Result<(), RlError> {
        self.params.validate()?;
        let bad = |m: String| Err(RlError::InvalidConfig(m));
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 1.0) {
            return bad(format!("dt = {} must be in (0, 1] s", self.dt));
        }
        if !(self.max_vel_1 > 0.0 && self.max_vel_2 > 0.0) {
            return bad("velocity bounds must be > 0".into());
        }
        if self.substeps == 0 {
            return bad("substeps must be >= 1".into());
        }
        if self.avail_torque.is_empty() || self.avail_torque.iter().any(|u| !u.is_finite()) {
            return bad("avail_torque must be non-empty and finite".into());
        }
        if let Some(h) = self.terminate_height {
            if !h.is_finite() {
                return bad("terminate_height must be finite".into());
            }
        }
        match &self.start {
            StartDistribution::Gym { low, high } if !(low.is_finite() && high.is_finite() && low <= high) => {
                bad(format!("start bounds low = {low}, high = {high} invalid"))
            }
            StartDistribution::Box { center, half_width }
                if center.iter().chain(half_width.iter()).any(|v| !v.is_finite())
                    || half_width.iter().any(|h| *h < 0.0) =>
            {
                bad("start box must be finite with non-negative half widths".into())
            }
            _ => Ok(()),
        }
    }
}

/// `x ** 2` as Python/numpy evaluate it: C `pow(x, 2.0)` (glibc), which is not always the
/// correctly rounded `x * x` (≈ 0.1 % of arguments differ by one ulp — enough to make a chaotic
/// trajectory drift). Fast path: with the exact residual of `x * x` (Dekker's two-product),
/// when the exact square is within 0.47 ulp of `x * x`, glibc's pow (error < 0.52 ulp) must
/// return `x * x`; otherwise call `pow` itself.
#[inline]
pub fn py_sq(x: f64) -> f64 {
    let p = x * x;
    if !p.is_normal() || p > 1e300 {
        return x.powf(std::hint::black_box(2.0));
    }
    let c = 134_217_729.0 * x;
    let hi = c - (c - x);
    let lo = x - hi;
    let err = ((hi * hi - p) + 2.0 * hi * lo) + lo * lo;
    let bits = p.to_bits();
    let ulp = f64::from_bits(bits & 0x7ff0_0000_0000_0000) * f64::EPSILON;
    if bits & 0x000f_ffff_ffff_ffff != 0 && err.abs() <= 0.47 * ulp {
        p
    } else {
        x.powf(std::hint::black_box(2.0))
    }
}

/// `x ** 2` for a numpy float32 scalar: C `powf(x, 2)`.
#[inline]
pub fn py_sq_f32(x: f32) -> f32 {
    x.powf(std::hint::black_box(2.0))
}

/// Gymnasium's `_dsdt` with the torque `a`, in its operation order (`**2` as [`py_sq`]).
#[inline]
pub fn dsdt(p: &AcrobotParams, s: &[f64; 4], a: f64) -> [f64; 4] {
    let AcrobotParams { m1, m2, l1, lc1, lc2, i1, i2, g, .. } = *p;
    let (theta1, theta2, dtheta1, dtheta2) = (s[0], s[1], s[2], s[3]);
    let (s2, c2) = (theta2.sin(), theta2.cos());
    let (lc1_2, l1_2, lc2_2) = (py_sq(lc1), py_sq(l1), py_sq(lc2));
    let d1 = m1 * lc1_2 + m2 * (l1_2 + lc2_2 + 2.0 * l1 * lc2 * c2) + i1 + i2;
    let d2 = m2 * (lc2_2 + l1 * lc2 * c2) + i2;
    let phi2 = m2 * lc2 * g * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * py_sq(dtheta2) * s2 - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * s2
        + (m1 * lc1 + m2 * l1) * g * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 =
        (a + d2 / d1 * phi1 - m2 * l1 * lc2 * py_sq(dtheta1) * s2 - phi2) / (m2 * lc2_2 + i2 - py_sq(d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2]
}

/// Gymnasium's `rk4(_dsdt, [s, a], [0, dt])` (one classic RK4 step, torque held).
#[inline]
pub fn rk4(p: &AcrobotParams, y0: &[f64; 4], a: f64, dt: f64) -> [f64; 4] {
    let dt2 = dt / 2.0;
    let add = |y: &[f64; 4], h: f64, k: &[f64; 4]| [y[0] + h * k[0], y[1] + h * k[1], y[2] + h * k[2], y[3] + h * k[3]];
    let k1 = dsdt(p, y0, a);
    let k2 = dsdt(p, &add(y0, dt2, &k1), a);
    let k3 = dsdt(p, &add(y0, dt2, &k2), a);
    let k4 = dsdt(p, &add(y0, dt, &k3), a);
    let h = dt / 6.0;
    let mut out = [0.0; 4];
    for i in 0..4 {
        out[i] = y0[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

/// Gymnasium's `wrap(x, m, M)`: add or subtract (M − m) until m ≤ x ≤ M.
pub fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    if !x.is_finite() {
        return x;
    }
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// Gymnasium's `bound(x, m, M)` = min(max(x, m), M).
pub fn bound(x: f64, m: f64, big_m: f64) -> f64 {
    // Python's max/min return the first argument on ties and never produce NaN from a
    // NaN second argument; our inputs are finite, so f64::max/min agree.
    x.max(m).min(big_m)
}

/// The Acrobot observation of a state: float32 `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]`.
pub fn observation(s: &[f64; 4], obs: &mut [f32]) {
    obs[0] = s[0].cos() as f32;
    obs[1] = s[0].sin() as f32;
    obs[2] = s[1].cos() as f32;
    obs[3] = s[1].sin() as f32;
    obs[4] = s[2] as f32;
    obs[5] = s[3] as f32;
}

/// Tip height −cos θ1 − cos(θ2 + θ1), Gymnasium's order.
pub fn tip_height(s: &[f64; 4]) -> f64 {
    -s[0].cos() - (s[1] + s[0]).cos()
}

/// `AcrobotEnv`.
#[derive(Clone, Debug)]
pub struct AcrobotEnv {
    cfg: AcrobotConfig,
    rng: NpRandom,
    state: Option<[f64; 4]>,
    last_u: f64,
}

impl AcrobotEnv {
    pub fn new(cfg: AcrobotConfig) -> Result<Self, RlError> {
        cfg.validate()?;
        Ok(Self { cfg, rng: NpRandom::from_seed(0), state: None, last_u: 0.0 })
    }
    pub fn gymnasium() -> Self {
        Self::new(AcrobotConfig::default()).expect("default config is valid")
    }
    pub fn config(&self) -> &AcrobotConfig {
        &self.cfg
    }
    /// Set the state directly (Gymnasium `env.unwrapped.state = s`).
    pub fn set_state(&mut self, s: [f64; 4]) -> Result<(), RlError> {
        if s.iter().any(|v| !v.is_finite()) {
            return Err(RlError::InvalidInput(format!("state {s:?} is not finite")));
        }
        self.state = Some(s);
        Ok(())
    }
    fn terminal(&self, s: &[f64; 4]) -> bool {
        match self.cfg.terminate_height {
            Some(h) => tip_height(s) > h,
            None => false,
        }
    }
}

impl AcrobotConfig {
    /// The observation space [cos θ1, sin θ1, cos θ2, sin θ2, ω1, ω2] (bounds as float32, as Gymnasium's).
    pub fn observation_space(&self) -> Space {
        let high = vec![1.0, 1.0, 1.0, 1.0, self.max_vel_1 as f32 as f64, self.max_vel_2 as f32 as f64];
        Space::Box { low: high.iter().map(|h| -h).collect(), high }
    }

    /// One discrete action per available torque.
    pub fn action_space(&self) -> Space {
        Space::Discrete { n: self.avail_torque.len() }
    }
}

/// The 6-slot observation buffer check of every acrobot env's `reset_into` / `step_into`.
pub(crate) fn check_obs_buffer(obs: &[f32]) -> Result<(), RlError> {
    if obs.len() != 6 {
        return Err(RlError::InvalidInput(format!("observation buffer has {} slots, need 6", obs.len())));
    }
    Ok(())
}

impl Env for AcrobotEnv {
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
        if let Some(seed) = seed {
            self.rng = NpRandom::from_seed(seed);
        }
        self.last_u = 0.0;
        let s = if let Some(s) = options.state {
            s
        } else {
            match &self.cfg.start {
                StartDistribution::Gym { low, high } => {
                    let (lo, hi) = (options.low.unwrap_or(*low), options.high.unwrap_or(*high));
                    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                        return Err(RlError::InvalidInput(format!("reset bounds low = {lo}, high = {hi}")));
                    }
                    let mut s = [0.0; 4];
                    for v in s.iter_mut() {
                        *v = self.rng.uniform(lo, hi) as f32 as f64;
                    }
                    s
                }
                StartDistribution::Box { center, half_width } => {
                    let mut s = [0.0; 4];
                    for i in 0..4 {
                        s[i] = center[i] + self.rng.uniform(-half_width[i], half_width[i]);
                    }
                    s
                }
            }
        };
        self.set_state(s)?;
        observation(&s, obs);
        Ok(Info::new(&State::from(s), 0.0))
    }
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let s = self.state.ok_or(RlError::NotReset)?;
        check_obs_buffer(obs)?;
        let torque = match action {
            Action::Discrete(a) => *self.cfg.avail_torque.get(a).ok_or_else(|| {
                RlError::InvalidAction(format!("discrete action {a} not in 0..{}", self.cfg.avail_torque.len()))
            })?,
            Action::Continuous(u) if u.is_finite() => {
                self.last_u = u;
                u
            }
            Action::Continuous(u) => return Err(RlError::InvalidAction(format!("torque {u} is not finite"))),
        };
        let mut ns = rk4(&self.cfg.params, &s, torque, self.cfg.dt / self.cfg.substeps as f64);
        for _ in 1..self.cfg.substeps {
            ns = rk4(&self.cfg.params, &ns, torque, self.cfg.dt / self.cfg.substeps as f64);
        }
        ns[0] = wrap(ns[0], -PI, PI);
        ns[1] = wrap(ns[1], -PI, PI);
        ns[2] = bound(ns[2], -self.cfg.max_vel_1, self.cfg.max_vel_1);
        ns[3] = bound(ns[3], -self.cfg.max_vel_2, self.cfg.max_vel_2);
        if ns.iter().any(|v| !v.is_finite()) {
            return Err(RlError::InvalidInput(format!("state became non-finite: {ns:?}")));
        }
        self.state = Some(ns);
        let terminated = self.terminal(&ns);
        observation(&ns, obs);
        let mut info = Info::new(&State::from(ns), torque);
        info.success = terminated;
        Ok(Transition { reward: if terminated { 0.0 } else { -1.0 }, terminated, truncated: false, info })
    }
    fn state(&self) -> State {
        State::from(self.state.unwrap_or([0.0; 4]))
    }
    fn last_torque(&self) -> f64 {
        self.last_u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dsdt_matches_course_dynamics_on_gym_params() {
        let p = AcrobotParams::gymnasium();
        let mut worst: f64 = 0.0;
        for k in 0..200 {
            let f = k as f64;
            let s = [(f * 0.37).sin() * 3.0, (f * 0.91).cos() * 3.0, (f * 1.3).sin() * 10.0, (f * 0.7).cos() * 25.0];
            let u = (f * 0.11).sin() * 5.0;
            let a = dsdt(&p, &s, u);
            let b = acrobot_sim::model::dynamics(&p, &State::from(s), u);
            for i in 0..4 {
                worst = worst.max((a[i] - b[i]).abs() / (1.0 + b[i].abs()));
            }
        }
        assert!(worst < 1e-12, "worst relative difference {worst}");
    }

    #[test]
    fn py_sq_is_pow() {
        let mut x = 0.123_456_789_f64;
        for _ in 0..100_000 {
            x = (x * 7.31 + 0.17).rem_euclid(60.0) - 30.0;
            assert_eq!(py_sq(x).to_bits(), x.powf(std::hint::black_box(2.0)).to_bits(), "x = {x}");
        }
    }

    #[test]
    fn wrap_and_bound() {
        assert!((wrap(3.5, -PI, PI) - (3.5 - 2.0 * PI)).abs() < 1e-15);
        assert!((wrap(-7.0, -PI, PI) - (-7.0 + 2.0 * PI)).abs() < 1e-15);
        assert_eq!(bound(20.0, -4.0 * PI, 4.0 * PI), 4.0 * PI);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut e = AcrobotEnv::gymnasium();
        let mut o = [0f32; 6];
        assert!(matches!(e.step_into(Action::Discrete(0), &mut o), Err(RlError::NotReset)));
        e.reset_into(Some(1), &ResetOptions::default(), &mut o).unwrap();
        assert!(e.step_into(Action::Discrete(3), &mut o).is_err());
        assert!(e.step_into(Action::Continuous(f64::NAN), &mut o).is_err());
        assert!(e.reset_into(None, &ResetOptions::at([f64::NAN, 0.0, 0.0, 0.0]), &mut o).is_err());
        let cfg = AcrobotConfig { dt: -1.0, ..Default::default() };
        assert!(AcrobotEnv::new(cfg).is_err());
    }
}
