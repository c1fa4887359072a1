//! Wrappers, one concern each, with the course notebook's semantics (and [`ObsHistory`], the
//! stack of the last k observations and actions of issue 14).
//!
//! * [`TimeLimit`]: Gymnasium's — `truncated` once `max_episode_steps` steps have elapsed.
//! * [`ContinuousAction`]: `ContinuousAcrobotActionWrapper` — a Box(−L, L) action, clipped,
//!   handed to the base env as the torque (the AVAIL_TORQUE hack: every discrete torque set to
//!   u, then `step(1)`), recorded as `last_u`. Observation, reward and termination still come
//!   from the base env.
//! * [`OcpReward`]: `AcrobotOCPRewardWrapper` — with h = −c1 − (c1 c2 − s1 s2) computed from the
//!   float32 observation,
//!   `r = w_h h − Q_u u² − 0.01 (θ̇1² + θ̇2²)`, `terminated = h ≥ h_s` (overriding the base
//!   env's termination; + terminal bonus on success), − failure penalty on truncation.
//! * [`SwingUpReward`]: `AcrobotSwingUpWrapper` — `r = w_h h − p_down·[|θ1| < 0.5] − c u²`,
//!   plus a bonus and `terminated` when h ≥ h_s; the base termination passes through (as in
//!   the notebook, where the base Acrobot-v1 still ends the episode at h > 1) unless
//!   `keep_base_termination` is false.
//!
//! The notebook evaluates these formulas in numpy with float32 observations and Python-float
//! weights (NEP 50: a Python float meeting a float32 is cast to float32,
//! and `u = float(...)` a Python float too), so every reward is float32 arithmetic here as
//! well, and the threshold comparisons are float32 — that is what makes rewards equal
//! Gymnasium's bit for bit.

use serde::{Deserialize, Serialize};

use crate::acrobot::{py_sq, py_sq_f32};
use crate::env::{forward_env, Action, Env, Info, ResetOptions, Space, Transition};
use crate::error::RlError;

/// Gymnasium `TimeLimit`.
pub struct TimeLimit<E> {
    env: E,
    max_episode_steps: usize,
    elapsed: usize,
}

impl<E: Env> TimeLimit<E> {
    pub fn new(env: E, max_episode_steps: usize) -> Result<Self, RlError> {
        if max_episode_steps == 0 {
            return Err(RlError::InvalidConfig("max_episode_steps must be > 0".into()));
        }
        Ok(Self { env, max_episode_steps, elapsed: 0 })
    }
}

impl<E: Env> Env for TimeLimit<E> {
    forward_env!(env: observation_space, action_space, obs_dim, state, last_torque, episode);
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info, RlError> {
        self.elapsed = 0;
        self.env.reset_into(seed, options, obs)
    }
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let mut t = self.env.step_into(action, obs)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_episode_steps {
            t.truncated = true;
        }
        Ok(t)
    }
}

/// `ContinuousAcrobotActionWrapper(env, torque_limit)`.
pub struct ContinuousAction<E> {
    env: E,
    torque_limit: f64,
}

impl<E: Env> ContinuousAction<E> {
    pub fn new(env: E, torque_limit: f64) -> Result<Self, RlError> {
        if !(torque_limit.is_finite() && torque_limit > 0.0) {
            return Err(RlError::InvalidConfig(format!("torque_limit = {torque_limit} must be > 0")));
        }
        Ok(Self { env, torque_limit })
    }
}

impl<E: Env> Env for ContinuousAction<E> {
    forward_env!(env: observation_space, obs_dim, reset_into, state, last_torque, episode);
    fn action_space(&self) -> Space {
        let l = self.torque_limit as f32 as f64;
        Space::Box { low: vec![-l], high: vec![l] }
    }
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let u = match action {
            Action::Continuous(u) if u.is_finite() => u.clamp(-self.torque_limit, self.torque_limit),
            Action::Continuous(u) => return Err(RlError::InvalidAction(format!("torque {u} is not finite"))),
            Action::Discrete(a) => {
                return Err(RlError::InvalidAction(format!("discrete action {a} given to a continuous-action env")))
            }
        };
        self.env.step_into(Action::Continuous(u), obs)
    }
}

/// Tip height from the float32 observation, in float32, the notebook's formula.
#[inline]
pub fn obs_height(obs: &[f32]) -> f32 {
    let (c1, s1, c2, s2) = (obs[0], obs[1], obs[2], obs[3]);
    -c1 - (c1 * c2 - s1 * s2)
}

/// `AcrobotOCPRewardWrapper` settings (notebook defaults; Task 5.2 uses Q_u = 0.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OcpRewardConfig {
    pub q_u: f64,
    pub height_weight: f64,
    pub terminal_bonus: f64,
    pub failure_penalty: f64,
    pub success_height_threshold: f64,
    /// The notebook's fixed 0.01 velocity penalty weight.
    pub velocity_weight: f64,
}

impl Default for OcpRewardConfig {
    fn default() -> Self {
        Self {
            q_u: 1.0,
            height_weight: 5.0,
            terminal_bonus: 200.0,
            failure_penalty: 0.0,
            success_height_threshold: 1.8,
            velocity_weight: 0.01,
        }
    }
}

impl OcpRewardConfig {
    pub fn validate(&self) -> Result<(), RlError> {
        let v = [
            self.q_u,
            self.height_weight,
            self.terminal_bonus,
            self.failure_penalty,
            self.success_height_threshold,
            self.velocity_weight,
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(RlError::InvalidConfig("OCP reward settings must be finite".into()));
        }
        Ok(())
    }
}

/// `AcrobotOCPRewardWrapper`.
pub struct OcpReward<E> {
    env: E,
    cfg: OcpRewardConfig,
}

impl<E: Env> OcpReward<E> {
    pub fn new(env: E, cfg: OcpRewardConfig) -> Result<Self, RlError> {
        cfg.validate()?;
        Ok(Self { env, cfg })
    }
}

impl<E: Env> Env for OcpReward<E> {
    forward_env!(env: observation_space, action_space, obs_dim, reset_into, state, last_torque, episode);
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let mut t = self.env.step_into(action, obs)?;
        let u = self.env.last_torque();
        let height = obs_height(obs);
        let height_reward = self.cfg.height_weight as f32 * height;
        let control_cost = self.cfg.q_u * py_sq(u);
        let velocity_penalty = self.cfg.velocity_weight as f32 * (py_sq_f32(obs[4]) + py_sq_f32(obs[5]));
        // `u` is a Python float in the notebook, so the whole sum stays float32 (NEP 50)
        let mut reward: f32 = height_reward - control_cost as f32 - velocity_penalty;
        if height >= self.cfg.success_height_threshold as f32 {
            t.terminated = true;
            reward += self.cfg.terminal_bonus as f32;
            t.info.success = true;
        } else {
            t.terminated = false;
            t.info.success = false;
        }
        if t.truncated && self.cfg.failure_penalty != 0.0 {
            reward -= self.cfg.failure_penalty as f32;
        }
        t.reward = reward as f64;
        Ok(t)
    }
}

/// `AcrobotSwingUpWrapper` settings (notebook defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SwingUpRewardConfig {
    pub height_weight: f64,
    pub control_cost: f64,
    pub success_height: f64,
    pub success_bonus: f64,
    pub downward_penalty: f64,
    /// |θ1| (or |θ1 − 2π|) below this counts as "downward" (notebook 0.5 rad).
    pub downward_angle: f64,
    /// Let the base env's own termination (Acrobot-v1: h > 1) end the episode, as the
    /// notebook's wrapper does.
    pub keep_base_termination: bool,
}

impl Default for SwingUpRewardConfig {
    fn default() -> Self {
        Self {
            height_weight: 10.0,
            control_cost: 0.1,
            success_height: 1.8,
            success_bonus: 100.0,
            downward_penalty: 5.0,
            downward_angle: 0.5,
            keep_base_termination: true,
        }
    }
}

impl SwingUpRewardConfig {
    pub fn validate(&self) -> Result<(), RlError> {
        let v = [
            self.height_weight,
            self.control_cost,
            self.success_height,
            self.success_bonus,
            self.downward_penalty,
            self.downward_angle,
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(RlError::InvalidConfig("swing-up reward settings must be finite".into()));
        }
        Ok(())
    }
}

/// `AcrobotSwingUpWrapper`.
pub struct SwingUpReward<E> {
    env: E,
    cfg: SwingUpRewardConfig,
}

impl<E: Env> SwingUpReward<E> {
    pub fn new(env: E, cfg: SwingUpRewardConfig) -> Result<Self, RlError> {
        cfg.validate()?;
        Ok(Self { env, cfg })
    }
}

impl<E: Env> Env for SwingUpReward<E> {
    forward_env!(env: observation_space, action_space, obs_dim, reset_into, state, last_torque, episode);
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let mut t = self.env.step_into(action, obs)?;
        let th1 = obs[1].atan2(obs[0]);
        let height = obs_height(obs);
        let u = self.env.last_torque();
        let height_reward = self.cfg.height_weight as f32 * height;
        let e_down = th1.abs().min((th1 - (2.0 * std::f64::consts::PI) as f32).abs());
        let downward_cost =
            if e_down < self.cfg.downward_angle as f32 { self.cfg.downward_penalty as f32 } else { 0.0 };
        let control_penalty = self.cfg.control_cost * py_sq(u);
        let mut reward: f32 = height_reward - downward_cost - control_penalty as f32;
        if !self.cfg.keep_base_termination {
            t.terminated = false;
        }
        t.info.success = false;
        if height >= self.cfg.success_height as f32 {
            t.terminated = true;
            t.info.success = true;
            reward += self.cfg.success_bonus as f32;
        }
        t.reward = reward as f64;
        Ok(t)
    }
}

/// The stack of the last k observations and actions a history policy sees (issue 14):
/// `[o_t, o_{t−1}, …, o_{t−k+1}, u_{t−1}, u_{t−2}, …, u_{t−k}]` — k observations newest first,
/// then the k torques commanded before each of them (u_{t−1} led to o_t). After a reset every
/// slot holds the first observation and the torques are 0. Size k·(d + 1).
#[derive(Clone, Debug, PartialEq)]
pub struct HistoryStack {
    k: usize,
    d: usize,
    obs: std::collections::VecDeque<Vec<f32>>,
    acts: std::collections::VecDeque<f32>,
}

impl HistoryStack {
    pub fn new(k: usize, d: usize) -> Result<Self, RlError> {
        if k == 0 {
            return Err(RlError::InvalidConfig("observation_history: the history length must be >= 1".into()));
        }
        Ok(Self { k, d, obs: Default::default(), acts: Default::default() })
    }
    pub fn dim(&self) -> usize {
        self.k * (self.d + 1)
    }
    /// Start a new episode at observation `o`.
    pub fn reset(&mut self, o: &[f32]) {
        self.obs.clear();
        self.acts.clear();
        for _ in 0..self.k {
            self.obs.push_back(o.to_vec());
            self.acts.push_back(0.0);
        }
    }
    /// Record the torque `u` just commanded and the observation `o` that followed it.
    pub fn push(&mut self, u: f32, o: &[f32]) {
        self.obs.pop_back();
        self.acts.pop_back();
        self.obs.push_front(o.to_vec());
        self.acts.push_front(u);
    }
    /// Write the stacked observation (`dim()` values).
    pub fn write(&self, out: &mut [f32]) {
        for (j, o) in self.obs.iter().enumerate() {
            out[j * self.d..(j + 1) * self.d].copy_from_slice(o);
        }
        for (j, a) in self.acts.iter().enumerate() {
            out[self.k * self.d + j] = *a;
        }
    }
}

/// Stacks the last k observations and actions ([`HistoryStack`]); the outermost wrapper.
///
/// The torques stacked are the ones the env applies: a continuous action clipped to the action
/// space (as a deployed [`crate::PolicyController`] records its clipped deterministic torque),
/// not the raw Gaussian sample PPO drew.
pub struct ObsHistory<E> {
    env: E,
    stack: HistoryStack,
    inner: Vec<f32>,
    u_limit: f64,
}

impl<E: Env> ObsHistory<E> {
    pub fn new(env: E, k: usize) -> Result<Self, RlError> {
        let d = env.obs_dim();
        let u_limit = match env.action_space() {
            Space::Box { high, .. } => high.first().copied().unwrap_or(f64::INFINITY),
            Space::Discrete { .. } => f64::INFINITY,
        };
        Ok(Self { stack: HistoryStack::new(k, d)?, inner: vec![0.0; d], env, u_limit })
    }
}

impl<E: Env> Env for ObsHistory<E> {
    forward_env!(env: action_space, state, last_torque, episode);
    fn observation_space(&self) -> Space {
        let (lo, hi) = match self.env.observation_space() {
            Space::Box { low, high } => (low, high),
            Space::Discrete { .. } => (vec![f64::NEG_INFINITY; self.stack.d], vec![f64::INFINITY; self.stack.d]),
        };
        let (k, u) = (self.stack.k, self.u_limit);
        let mut low: Vec<f64> = lo.iter().cycle().take(k * lo.len()).copied().collect();
        let mut high: Vec<f64> = hi.iter().cycle().take(k * hi.len()).copied().collect();
        low.extend(std::iter::repeat_n(-u, k));
        high.extend(std::iter::repeat_n(u, k));
        Space::Box { low, high }
    }
    fn obs_dim(&self) -> usize {
        self.stack.dim()
    }
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info, RlError> {
        let info = self.env.reset_into(seed, options, &mut self.inner)?;
        self.stack.reset(&self.inner);
        self.stack.write(obs);
        Ok(info)
    }
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let u = match action {
            Action::Continuous(u) => u.clamp(-self.u_limit, self.u_limit) as f32,
            Action::Discrete(i) => i as f32,
        };
        let t = self.env.step_into(action, &mut self.inner)?;
        self.stack.push(u, &self.inner);
        self.stack.write(obs);
        Ok(t)
    }
}
