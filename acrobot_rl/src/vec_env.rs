//! Vectorized environments with stable-baselines3's `VecEnv` semantics, and `VecNormalize`.
//!
//! [`VecEnv::step`] steps every env (in parallel over the rayon pool when there are enough
//! of them); an env whose episode ends (`terminated || truncated`) reports its last
//! observation as `terminal_obs`, `time_limit_truncated = truncated && !terminated` (SB3's
//! `info["TimeLimit.truncated"]`), and is reset at once, so the returned observation is the
//! first one of the next episode (DummyVecEnv's auto-reset). Per-env episode return and
//! length are accumulated as SB3's `Monitor` does (raw, unnormalized rewards).
//!
//! [`VecNormalize`] is SB3's: running mean/variance of observations (parallel-update
//! formula, initial count 1e-4), `clip((o − μ)/√(σ² + 1e-8), ±10)`; rewards divided by
//! √(Var[R] + 1e-8) of the running discounted return R ← γR + r (reset at episode ends),
//! clipped to ±10.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::{Action, Env, ResetOptions};
use crate::error::RlError;
use crate::policy::normalize_with;

/// One finished episode (SB3 `Monitor`'s `info["episode"]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    pub env_index: usize,
    /// Sum of the raw rewards.
    pub reward: f64,
    pub length: usize,
    /// The wrapper's success flag on the last step.
    pub success: bool,
    pub terminated: bool,
}

/// Per-step outputs of [`VecEnv::step`] (reused buffers).
#[derive(Clone, Debug, Default)]
pub struct VecStep {
    pub rewards: Vec<f64>,
    pub dones: Vec<bool>,
    pub time_limit_truncated: Vec<bool>,
    /// `(env index, last observation)` for every env that finished this step.
    pub terminal_obs: Vec<(usize, Vec<f32>)>,
    pub episodes: Vec<EpisodeStats>,
}

struct Slot {
    env: Box<dyn Env>,
    ep_rew: f64,
    ep_len: usize,
}

/// n environments stepped together, auto-reset.
pub struct VecEnv {
    slots: Vec<Slot>,
    obs_dim: usize,
    /// Current observations, `n × obs_dim` row-major.
    pub obs: Vec<f32>,
    /// Step in parallel when at least this many envs (rayon overhead beats a 1 µs step below).
    pub parallel_min_envs: usize,
}

struct SlotOut {
    reward: f64,
    done: bool,
    tlt: bool,
    terminal: Option<Vec<f32>>,
    episode: Option<EpisodeStats>,
}

impl VecEnv {
    /// Envs from a factory; `make(i)` builds env i.
    pub fn new(n: usize, mut make: impl FnMut(usize) -> Result<Box<dyn Env>, RlError>) -> Result<Self, RlError> {
        if n == 0 {
            return Err(RlError::InvalidConfig("n_envs must be > 0".into()));
        }
        let mut slots = Vec::with_capacity(n);
        for i in 0..n {
            slots.push(Slot { env: make(i)?, ep_rew: 0.0, ep_len: 0 });
        }
        let obs_dim = slots[0].env.obs_dim();
        if slots.iter().any(|s| s.env.obs_dim() != obs_dim) {
            return Err(RlError::InvalidConfig("all envs must have the same observation size".into()));
        }
        Ok(Self { obs: vec![0.0; n * obs_dim], slots, obs_dim, parallel_min_envs: 8 })
    }
    pub fn len(&self) -> usize {
        self.slots.len()
    }
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn env(&self, i: usize) -> &dyn Env {
        self.slots[i].env.as_ref()
    }

    /// SB3 `VecEnv.seed(seed)` + `reset()`: env i is reset with seed `seed + i` (or unseeded).
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), RlError> {
        let d = self.obs_dim;
        for (i, (slot, o)) in self.slots.iter_mut().zip(self.obs.chunks_mut(d)).enumerate() {
            slot.env.reset_into(seed.map(|s| s + i as u64), &ResetOptions::default(), o)?;
            slot.ep_rew = 0.0;
            slot.ep_len = 0;
        }
        Ok(())
    }

    /// Step every env with its action; auto-reset finished ones.
    pub fn step(&mut self, actions: &[Action], out: &mut VecStep) -> Result<(), RlError> {
        let n = self.slots.len();
        if actions.len() != n {
            return Err(RlError::InvalidAction(format!("{} actions for {n} envs", actions.len())));
        }
        let d = self.obs_dim;
        let one = |(i, ((slot, o), a)): (usize, ((&mut Slot, &mut [f32]), &Action))| -> Result<SlotOut, RlError> {
            let t = slot.env.step_into(*a, o)?;
            slot.ep_rew += t.reward;
            slot.ep_len += 1;
            let done = t.terminated || t.truncated;
            let mut r =
                SlotOut { reward: t.reward, done, tlt: t.truncated && !t.terminated, terminal: None, episode: None };
            if done {
                r.episode = Some(EpisodeStats {
                    env_index: i,
                    reward: slot.ep_rew,
                    length: slot.ep_len,
                    success: t.info.success,
                    terminated: t.terminated,
                });
                r.terminal = Some(o.to_vec());
                slot.ep_rew = 0.0;
                slot.ep_len = 0;
                slot.env.reset_into(None, &ResetOptions::default(), o)?;
            }
            Ok(r)
        };
        let results: Vec<Result<SlotOut, RlError>> = if n >= self.parallel_min_envs {
            let chunk = n.div_ceil(rayon::current_num_threads().max(1));
            self.slots
                .par_iter_mut()
                .zip(self.obs.par_chunks_mut(d))
                .zip(actions.par_iter())
                .enumerate()
                .with_min_len(chunk)
                .map(one)
                .collect()
        } else {
            self.slots.iter_mut().zip(self.obs.chunks_mut(d)).zip(actions.iter()).enumerate().map(one).collect()
        };
        out.rewards.clear();
        out.dones.clear();
        out.time_limit_truncated.clear();
        out.terminal_obs.clear();
        out.episodes.clear();
        for (i, r) in results.into_iter().enumerate() {
            let r = r?;
            out.rewards.push(r.reward);
            out.dones.push(r.done);
            out.time_limit_truncated.push(r.tlt);
            if let Some(t) = r.terminal {
                out.terminal_obs.push((i, t));
            }
            if let Some(e) = r.episode {
                out.episodes.push(e);
            }
        }
        Ok(())
    }
}

/// SB3 `RunningMeanStd` (float64, parallel-update formula).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
}

impl RunningMeanStd {
    pub fn new(dim: usize) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 1e-4 }
    }
    /// Update with a batch of `rows` rows of `dim` values.
    pub fn update(&mut self, batch: &[f64], rows: usize) {
        let dim = self.mean.len();
        if rows == 0 {
            return;
        }
        let bc = rows as f64;
        for j in 0..dim {
            let bm = (0..rows).map(|r| batch[r * dim + j]).sum::<f64>() / bc;
            let bv = (0..rows).map(|r| (batch[r * dim + j] - bm).powi(2)).sum::<f64>() / bc;
            let delta = bm - self.mean[j];
            let tot = self.count + bc;
            let new_mean = self.mean[j] + delta * bc / tot;
            let m2 = self.var[j] * self.count + bv * bc + delta * delta * self.count * bc / tot;
            self.mean[j] = new_mean;
            self.var[j] = m2 / tot;
        }
        self.count += bc;
    }
}

/// SB3 `VecNormalize` state and settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VecNormalize {
    pub norm_obs: bool,
    pub norm_reward: bool,
    pub clip_obs: f64,
    pub clip_reward: f64,
    pub gamma: f64,
    pub epsilon: f64,
    pub obs_rms: RunningMeanStd,
    pub ret_rms: RunningMeanStd,
    #[serde(skip)]
    returns: Vec<f64>,
}

impl VecNormalize {
    pub fn new(obs_dim: usize, n_envs: usize, gamma: f64, norm_obs: bool, norm_reward: bool) -> Self {
        Self {
            norm_obs,
            norm_reward,
            clip_obs: 10.0,
            clip_reward: 10.0,
            gamma,
            epsilon: 1e-8,
            obs_rms: RunningMeanStd::new(obs_dim),
            ret_rms: RunningMeanStd::new(1),
            returns: vec![0.0; n_envs],
        }
    }
    /// After `reset`: returns ← 0, update the obs statistics with the reset observations.
    pub fn on_reset(&mut self, obs: &[f32], training: bool) {
        self.returns.iter_mut().for_each(|r| *r = 0.0);
        if training && self.norm_obs {
            let d = self.obs_rms.mean.len();
            let b: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
            self.obs_rms.update(&b, b.len() / d);
        }
    }
    /// After a step (training mode): update obs statistics with the new observations and the
    /// return statistics with the raw rewards; returns the normalized rewards.
    pub fn on_step(&mut self, obs: &[f32], rewards: &[f64], dones: &[bool], training: bool) -> Vec<f64> {
        let d = self.obs_rms.mean.len();
        if self.returns.len() != rewards.len() {
            self.returns = vec![0.0; rewards.len()];
        }
        if training && self.norm_obs {
            let b: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
            self.obs_rms.update(&b, b.len() / d);
        }
        if training && self.norm_reward {
            for (r, &x) in self.returns.iter_mut().zip(rewards) {
                *r = *r * self.gamma + x;
            }
            let ret = self.returns.clone();
            self.ret_rms.update(&ret, ret.len());
        }
        let out = if self.norm_reward {
            let s = (self.ret_rms.var[0] + self.epsilon).sqrt();
            rewards.iter().map(|r| (r / s).clamp(-self.clip_reward, self.clip_reward)).collect()
        } else {
            rewards.to_vec()
        };
        for (r, &dn) in self.returns.iter_mut().zip(dones) {
            if dn {
                *r = 0.0;
            }
        }
        out
    }
    /// Normalize observations in place (rows of `obs_dim`), as float32 like SB3's buffer.
    pub fn normalize_obs(&self, obs: &[f32], out: &mut [f32]) {
        if !self.norm_obs {
            out.copy_from_slice(obs);
            return;
        }
        normalize_with(&self.obs_rms.mean, &self.obs_rms.var, self.epsilon, self.clip_obs, obs, out);
    }
}
