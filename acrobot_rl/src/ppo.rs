//! PPO with stable-baselines3's semantics and defaults (`stable_baselines3.PPO`, MlpPolicy).
//!
//! Rollout (SB3 `collect_rollouts`): n_steps × n_envs transitions; continuous actions are
//! clipped before the env and stored unclipped; on a time-limit truncation the reward gets
//! `+ γ V(terminal_obs)` (SB3's bootstrap); episode starts are recorded. Returns and
//! advantages by GAE (SB3 `compute_returns_and_advantage`):
//! `δ_t = r_t + γ V_{t+1} (1 − start_{t+1}) − V_t`, `A_t = δ_t + γλ (1 − start_{t+1}) A_{t+1}`,
//! `R_t = A_t + V_t`. Training: n_epochs passes over a random permutation in minibatches of
//! `batch_size`, per-minibatch advantage normalization (unbiased std + 1e-8), the clipped
//! surrogate + value + entropy loss ([`crate::policy`]), `clip_grad_norm_(max_grad_norm)`,
//! Adam (eps 1e-5). Optional [`VecNormalize`] (rl-zoo3's `normalize: true`).
//!
//! Deterministic for a seed: one PCG64 stream for init, sampling and shuffling; envs are
//! seeded `seed + i`; the minibatch gradient is split in two fixed halves computed on the
//! two cores (rayon) and summed in a fixed order. The result does not depend on the number of
//! rayon threads: the halves are the same rows whether they run on one thread or two, and the
//! other parallel work (env steps, the Adam update split at π's last parameter) is elementwise.
//!
//! Where the time goes (SB3 defaults, 8 envs: 2 560 minibatch updates per 16 384 env steps) and
//! what is done about it:
//! * the update is ≥ 90 % of the work. Per minibatch: gather (serial), both halves' forward, loss
//!   and backward (`rayon::join`, each half zeroing its own gradient buffer), the halves summed
//!   together with the clipping norm in one pass (serial: the f64 norm is summed in index order),
//!   then Adam in two parts on the two threads, each followed by the transposes `Wᵀ` of its net's
//!   new weights ([`crate::policy::WeightsT`]) that both halves of the next minibatch share;
//! * the rollout runs the batched forward over the n_envs observations with the weights
//!   transposed once per rollout ([`ActorCritic::freeze`]), then `VecEnv::step`;
//! * a whole iteration runs on a rayon worker thread, so the 2 560 joins per iteration are pushes
//!   onto a worker's deque, not injections from outside the pool that block the caller.
//!
//! [`PhaseTimes`] (`Ppo::phases`) has the wall time of each phase; `examples/ppo_phases.rs`
//! prints it.

use std::collections::VecDeque;
use std::time::Instant;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::error::RlError;
use crate::policy::{ActionDist, ActorCritic, LossCoefs, LossSums, Minibatch, Workspace};
use crate::task::TaskConfig;
use crate::vec_env::{EpisodeStats, VecEnv, VecNormalize, VecStep};

/// PPO hyperparameters; [`Default`] is SB3's `PPO("MlpPolicy", env)` with one env.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    pub n_envs: usize,
    pub learning_rate: f64,
    pub n_steps: usize,
    pub batch_size: usize,
    pub n_epochs: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub clip_range: f64,
    pub ent_coef: f64,
    pub vf_coef: f64,
    pub max_grad_norm: f64,
    pub normalize_advantage: bool,
    pub target_kl: Option<f64>,
    pub adam_eps: f64,
    pub net_arch_pi: Vec<usize>,
    pub net_arch_vf: Vec<usize>,
    pub log_std_init: f64,
    /// On a warm start (`acrobot rl train --init-policy`), set the Gaussian head's `log_std` to
    /// this value instead of copying the init policy's: a policy fine-tuned to near-determinism
    /// (σ = e^log_std ≈ 0.03 N·m) explores too little to learn a new task distribution. `None`
    /// (the default) keeps the init policy's `log_std`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warm_start_log_std: Option<f64>,
    /// rl-zoo3 `normalize: true` → VecNormalize(norm_obs, norm_reward).
    pub normalize: bool,
    pub norm_reward: bool,
    pub total_timesteps: u64,
    pub seed: u64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            n_envs: 1,
            learning_rate: 3e-4,
            n_steps: 2048,
            batch_size: 64,
            n_epochs: 10,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            normalize_advantage: true,
            target_kl: None,
            adam_eps: 1e-5,
            net_arch_pi: vec![64, 64],
            net_arch_vf: vec![64, 64],
            log_std_init: 0.0,
            warm_start_log_std: None,
            normalize: false,
            norm_reward: true,
            total_timesteps: 1_000_000,
            seed: 0,
        }
    }
}

impl PpoConfig {
    /// rl-zoo3 `hyperparams/ppo.yml` `Acrobot-v1`: normalize true, n_envs 16, MlpPolicy,
    /// n_timesteps 1e6, n_steps 256, gae_lambda 0.94, gamma 0.99, n_epochs 4, ent_coef 0.
    pub fn rl_zoo_acrobot() -> Self {
        Self {
            normalize: true,
            n_envs: 16,
            total_timesteps: 1_000_000,
            n_steps: 256,
            gae_lambda: 0.94,
            gamma: 0.99,
            n_epochs: 4,
            ent_coef: 0.0,
            ..Self::default()
        }
    }
    /// `sb3` (defaults) or `rl-zoo` (the Acrobot-v1 set).
    pub fn preset(name: &str) -> Result<Self, RlError> {
        match name {
            "sb3" | "default" => Ok(Self::default()),
            "rl-zoo" | "rl-zoo-acrobot" | "zoo" => Ok(Self::rl_zoo_acrobot()),
            o => Err(RlError::InvalidConfig(format!("unknown PPO preset `{o}` (sb3, rl-zoo)"))),
        }
    }
    pub fn validate(&self) -> Result<(), RlError> {
        let bad = |m: &str| Err(RlError::InvalidConfig(m.into()));
        if self.n_envs == 0 || self.n_steps == 0 || self.batch_size == 0 || self.n_epochs == 0 {
            return bad("n_envs, n_steps, batch_size and n_epochs must be > 0");
        }
        if self.n_steps * self.n_envs < 2 {
            return bad("n_steps * n_envs must be > 1");
        }
        let f = [
            self.learning_rate,
            self.gamma,
            self.gae_lambda,
            self.clip_range,
            self.ent_coef,
            self.vf_coef,
            self.max_grad_norm,
            self.adam_eps,
            self.log_std_init,
        ];
        if f.iter().any(|v| !v.is_finite()) {
            return bad("hyperparameters must be finite");
        }
        if let Some(v) = self.warm_start_log_std {
            if !(v.is_finite() && (-20.0..=2.0).contains(&v)) {
                return bad(&format!("warm_start_log_std = {v} must be finite and in [-20, 2]"));
            }
        }
        if !(self.learning_rate > 0.0
            && (0.0..=1.0).contains(&self.gamma)
            && (0.0..=1.0).contains(&self.gae_lambda)
            && self.clip_range > 0.0
            && self.max_grad_norm > 0.0)
        {
            return bad("learning_rate > 0, gamma and gae_lambda in [0, 1], clip_range > 0, max_grad_norm > 0");
        }
        if self.net_arch_pi.is_empty()
            || self.net_arch_vf.is_empty()
            || self.net_arch_pi.contains(&0)
            || self.net_arch_vf.contains(&0)
        {
            return bad("net_arch layers must be non-empty and > 0");
        }
        Ok(())
    }
    /// Read a TOML or JSON file (by extension), missing keys taking these defaults.
    pub fn from_file(path: &std::path::Path) -> Result<Self, RlError> {
        let text = std::fs::read_to_string(path).map_err(|e| RlError::io(path, e))?;
        let cfg: Self = if path.extension().is_some_and(|e| e == "json") {
            serde_json::from_str(&text).map_err(|e| RlError::InvalidConfig(format!("{}: {e}", path.display())))?
        } else {
            toml::from_str(&text).map_err(|e| RlError::InvalidConfig(format!("{}: {e}", path.display())))?
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

/// One row of the training log (SB3's logger keys).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct LogRow {
    pub timesteps: u64,
    pub ep_rew_mean: f64,
    pub ep_len_mean: f64,
    pub success_rate: f64,
    pub policy_gradient_loss: f64,
    pub value_loss: f64,
    pub entropy_loss: f64,
    pub loss: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub explained_variance: f64,
    pub fps: f64,
    pub wall_s: f64,
}

impl LogRow {
    pub const CSV_HEADER: &'static str = "timesteps,ep_rew_mean,ep_len_mean,success_rate,policy_gradient_loss,value_loss,entropy_loss,loss,approx_kl,clip_fraction,explained_variance,fps,wall_s";
    pub fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.timesteps,
            self.ep_rew_mean,
            self.ep_len_mean,
            self.success_rate,
            self.policy_gradient_loss,
            self.value_loss,
            self.entropy_loss,
            self.loss,
            self.approx_kl,
            self.clip_fraction,
            self.explained_variance,
            self.fps,
            self.wall_s
        )
    }
}

/// Wall time of each phase of [`Ppo::learn`], summed over iterations (seconds): the profile that
/// `examples/ppo_phases.rs` prints. Taking the times costs a few `Instant::now` calls per env step
/// and per minibatch (≈ 25 ns each), nothing next to the work they time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// Rollout: policy forward over the n_envs observations and action sampling, per step.
    pub rollout_policy_s: f64,
    /// Rollout: `VecEnv::step` (env steps, auto-reset, episode bookkeeping).
    pub rollout_env_s: f64,
    /// Rollout: the rest (VecNormalize, time-limit bootstrap, buffer writes).
    pub rollout_other_s: f64,
    /// Last values and GAE.
    pub gae_s: f64,
    /// Update: minibatch gather, advantage statistics, zeroing the gradient buffers.
    pub update_gather_s: f64,
    /// Update: forward, loss and backward of both nets (both halves of each minibatch).
    pub update_grad_s: f64,
    /// Update: summing the halves, gradient clipping and Adam.
    pub update_step_s: f64,
    /// PPO iterations timed.
    pub iterations: u64,
}

impl PhaseTimes {
    pub fn rollout_s(&self) -> f64 {
        self.rollout_policy_s + self.rollout_env_s + self.rollout_other_s
    }
    pub fn update_s(&self) -> f64 {
        self.update_gather_s + self.update_grad_s + self.update_step_s
    }
}

/// Run `f` on a thread of the current rayon pool (directly if already on one).
fn on_worker<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        f()
    } else {
        rayon::scope(|_| f())
    }
}

/// A PPO learner on a task.
pub struct Ppo {
    pub cfg: PpoConfig,
    pub task: TaskConfig,
    pub policy: ActorCritic<f32>,
    pub norm: Option<VecNormalize>,
    pub num_timesteps: u64,
    pub log: Vec<LogRow>,
    pub ep_buffer: VecDeque<EpisodeStats>,
    /// Where the wall time of [`Ppo::learn`] went.
    pub phases: PhaseTimes,
    adam: crate::nn::Adam<f32>,
    venv: VecEnv,
    rng: Pcg64,
    last_obs: Vec<f32>,
    last_starts: Vec<bool>,
    ws: [Workspace<f32>; 2],
    /// The rollout's workspace, frozen (transposed weights cached) during each rollout.
    ws_roll: Workspace<f32>,
    started: Option<Instant>,
}

struct Buffer {
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    starts: Vec<bool>,
    values: Vec<f32>,
    log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
}

impl Ppo {
    pub fn new(cfg: PpoConfig, task: TaskConfig) -> Result<Self, RlError> {
        let t = task.clone();
        Self::with_envs(cfg, task, move |_| t.build())
    }

    /// [`Ppo::new`] with the caller building env `i` of the vectorized env (e.g. a task whose
    /// captures are judged by a policy: `task.build_judged(judge())`).
    pub fn with_envs(
        cfg: PpoConfig,
        task: TaskConfig,
        make_env: impl FnMut(usize) -> Result<Box<dyn crate::env::Env>, RlError>,
    ) -> Result<Self, RlError> {
        cfg.validate()?;
        task.validate()?;
        let mut rng = Pcg64::seed_from_u64(cfg.seed);
        let mut venv = VecEnv::new(cfg.n_envs, make_env)?;
        let d = venv.obs_dim();
        let dist = ActionDist::for_space(&venv.env(0).action_space());
        if let ActionDist::DiagGaussian { low, .. } = &dist {
            if low.len() != 1 {
                return Err(RlError::InvalidConfig("only 1-D continuous actions are supported".into()));
            }
        }
        let policy = ActorCritic::<f32>::new(d, &cfg.net_arch_pi, &cfg.net_arch_vf, dist, cfg.log_std_init, &mut rng)?;
        let adam = crate::nn::Adam::new(policy.n_params(), cfg.learning_rate, cfg.adam_eps);
        venv.reset(Some(cfg.seed))?;
        let mut norm = cfg.normalize.then(|| VecNormalize::new(d, cfg.n_envs, cfg.gamma, true, cfg.norm_reward));
        let mut last_obs = venv.obs.clone();
        if let Some(n) = norm.as_mut() {
            n.on_reset(&venv.obs, true);
            n.normalize_obs(&venv.obs, &mut last_obs);
        }
        let ws = [policy.workspace(), policy.workspace()];
        let ws_roll = policy.workspace();
        Ok(Self {
            last_starts: vec![true; cfg.n_envs],
            cfg,
            task,
            policy,
            norm,
            num_timesteps: 0,
            log: vec![],
            ep_buffer: VecDeque::new(),
            phases: PhaseTimes::default(),
            adam,
            venv,
            rng,
            last_obs,
            ws,
            ws_roll,
            started: None,
        })
    }

    fn values_of(&mut self, obs: &[f32], b: usize) -> Vec<f32> {
        let ws = &mut self.ws_roll;
        self.policy.forward(obs, b, ws, true);
        ws.vf_acts.last().expect("forward ran")[..b].to_vec()
    }

    fn collect(&mut self, buf: &mut Buffer) -> Result<(), RlError> {
        let (n, d, steps) = (self.cfg.n_envs, self.venv.obs_dim(), self.cfg.n_steps);
        let mut samples = Vec::with_capacity(n);
        let mut actions = Vec::with_capacity(n);
        let mut vs = VecStep::default();
        let mut new_obs = vec![0f32; n * d];
        // the weights do not change during a rollout: transpose them once, not per step
        self.policy.freeze(&mut self.ws_roll);
        for t in 0..steps {
            let t_pol = Instant::now();
            let ws = &mut self.ws_roll;
            self.policy.forward(&self.last_obs, n, ws, true);
            self.policy.sample(ws, n, false, &mut self.rng, &mut samples);
            let values = ws.vf_acts.last().expect("forward ran")[..n].to_vec();
            actions.clear();
            actions.extend(samples.iter().map(|(a, _)| self.policy.dist.to_env_action(*a as f64)));
            let t_env = Instant::now();
            self.venv.step(&actions, &mut vs)?;
            let t_other = Instant::now();
            self.phases.rollout_policy_s += (t_env - t_pol).as_secs_f64();
            self.phases.rollout_env_s += (t_other - t_env).as_secs_f64();
            self.num_timesteps += n as u64;
            let mut rewards = match self.norm.as_mut() {
                Some(nm) => {
                    let r = nm.on_step(&self.venv.obs, &vs.rewards, &vs.dones, true);
                    nm.normalize_obs(&self.venv.obs, &mut new_obs);
                    r
                }
                None => {
                    new_obs.copy_from_slice(&self.venv.obs);
                    vs.rewards.clone()
                }
            };
            for e in &vs.episodes {
                if self.ep_buffer.len() == 100 {
                    self.ep_buffer.pop_front();
                }
                self.ep_buffer.push_back(*e);
            }
            for (idx, term) in &vs.terminal_obs {
                if vs.time_limit_truncated[*idx] {
                    let mut o = term.clone();
                    if let Some(nm) = &self.norm {
                        nm.normalize_obs(term, &mut o);
                    }
                    let v = self.values_of(&o, 1)[0];
                    rewards[*idx] += self.cfg.gamma * v as f64;
                }
            }
            let base = t * n;
            buf.obs[base * d..(base + n) * d].copy_from_slice(&self.last_obs);
            for i in 0..n {
                buf.actions[base + i] = samples[i].0;
                buf.log_probs[base + i] = samples[i].1;
                buf.values[base + i] = values[i];
                buf.rewards[base + i] = rewards[i] as f32;
                buf.starts[base + i] = self.last_starts[i];
            }
            self.last_obs.copy_from_slice(&new_obs);
            self.last_starts.copy_from_slice(&vs.dones);
            self.phases.rollout_other_s += t_other.elapsed().as_secs_f64();
        }
        let t_gae = Instant::now();
        // GAE
        let obs = self.last_obs.clone();
        let last_values = self.values_of(&obs, n);
        let (g, lam) = (self.cfg.gamma as f32, self.cfg.gae_lambda as f32);
        let mut last_gae = vec![0f32; n];
        for t in (0..steps).rev() {
            for i in 0..n {
                let (nnt, nv) = if t == steps - 1 {
                    (if self.last_starts[i] { 0.0 } else { 1.0 }, last_values[i])
                } else {
                    (if buf.starts[(t + 1) * n + i] { 0.0 } else { 1.0 }, buf.values[(t + 1) * n + i])
                };
                let k = t * n + i;
                let delta = buf.rewards[k] + g * nv * nnt - buf.values[k];
                last_gae[i] = delta + g * lam * nnt * last_gae[i];
                buf.advantages[k] = last_gae[i];
            }
        }
        for k in 0..steps * n {
            buf.returns[k] = buf.advantages[k] + buf.values[k];
        }
        self.ws_roll.thaw();
        self.phases.gae_s += t_gae.elapsed().as_secs_f64();
        Ok(())
    }

    fn train(&mut self, buf: &Buffer) -> (LossSums, f64, usize, f64) {
        let total = self.cfg.n_steps * self.cfg.n_envs;
        let d = self.venv.obs_dim();
        let coefs = LossCoefs {
            clip_range: self.cfg.clip_range,
            ent_coef: self.cfg.ent_coef,
            vf_coef: self.cfg.vf_coef,
            normalize_advantage: self.cfg.normalize_advantage,
        };
        let np = self.policy.n_params();
        let mut g0 = vec![0f32; np];
        let mut g1 = vec![0f32; np];
        let mut idx: Vec<usize> = (0..total).collect();
        // Wᵀ of the current weights, shared by both halves of a minibatch, refreshed after each step
        let mut wt = self.policy.transposed();
        let (mut mb_obs, mut mb_a, mut mb_lp, mut mb_adv, mut mb_ret) = (vec![], vec![], vec![], vec![], vec![]);
        let mut sums = LossSums::default();
        let mut count = 0usize;
        let mut last_loss = 0.0;
        let mut n_mb = 0usize;
        'epochs: for _ in 0..self.cfg.n_epochs {
            idx.shuffle(&mut self.rng);
            let mut epoch_kl = Vec::new();
            for chunk in idx.chunks(self.cfg.batch_size) {
                let t_gather = Instant::now();
                let b = chunk.len();
                mb_obs.clear();
                mb_a.clear();
                mb_lp.clear();
                mb_adv.clear();
                mb_ret.clear();
                for &k in chunk {
                    mb_obs.extend_from_slice(&buf.obs[k * d..(k + 1) * d]);
                    mb_a.push(buf.actions[k]);
                    mb_lp.push(buf.log_probs[k]);
                    mb_adv.push(buf.advantages[k]);
                    mb_ret.push(buf.returns[k]);
                }
                let mean = mb_adv.iter().map(|&v| v as f64).sum::<f64>() / b as f64;
                let std = if b > 1 {
                    (mb_adv.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / (b as f64 - 1.0)).sqrt()
                } else {
                    1.0
                };
                let normalize = coefs.normalize_advantage && b > 1;
                let c = LossCoefs { normalize_advantage: normalize, ..coefs };
                let mb = Minibatch {
                    obs: &mb_obs,
                    actions: &mb_a,
                    old_log_prob: &mb_lp,
                    advantages: &mb_adv,
                    returns: &mb_ret,
                };
                let t_grad = Instant::now();
                let t_step;
                let policy = &self.policy;
                let [w0, w1] = &mut self.ws;
                // each half zeroes its own gradient buffer (in parallel), the join sums them in a
                // fixed order with the norm for clipping in the same pass
                let wt_ref = &wt;
                let grad = |rows, ws, g: &mut Vec<f32>| {
                    g.iter_mut().for_each(|v| *v = 0.0);
                    policy.loss_grad_wt(&mb, rows, b, (mean, std), &c, Some(wt_ref), ws, g)
                };
                let (s, norm) = if b >= 32 {
                    let h = b / 2;
                    let (mut s0, s1) = rayon::join(|| grad(0..h, w0, &mut g0), || grad(h..b, w1, &mut g1));
                    t_step = Instant::now();
                    let norm = crate::nn::add_assign_norm(&mut g0, &g1);
                    s0.add(&s1);
                    (s0, norm)
                } else {
                    let s = grad(0..b, w0, &mut g0);
                    t_step = Instant::now();
                    (s, g0.iter().map(|g| (*g as f64) * (*g as f64)).sum::<f64>().sqrt())
                };
                let bf = b as f64;
                last_loss =
                    s.policy_loss / bf - self.cfg.ent_coef * s.entropy / bf + self.cfg.vf_coef * s.value_loss / bf;
                epoch_kl.push(s.approx_kl / bf);
                // per-minibatch means, averaged like SB3's lists
                sums.policy_loss += s.policy_loss / bf;
                sums.value_loss += s.value_loss / bf;
                sums.entropy += s.entropy / bf;
                sums.approx_kl += s.approx_kl / bf;
                sums.clip_fraction += s.clip_fraction / bf;
                count += 1;
                if let Some(tk) = self.cfg.target_kl {
                    if s.approx_kl / bf > 1.5 * tk {
                        break 'epochs;
                    }
                }
                crate::nn::clip_to_norm(&mut g0, norm, self.cfg.max_grad_norm);
                // Adam in two halves on the pool (π's parameters, the rest), each followed by the
                // transposes of its net's updated weights for the next minibatch's forward passes
                let (pi_layers, vf_layers) = (&self.policy.pi, &self.policy.vf);
                let split = vf_layers[0].w_off;
                let (wt_pi, wt_vf) = (&mut wt.pi, &mut wt.vf);
                self.adam.step_split(
                    &mut self.policy.params,
                    &g0,
                    split,
                    |lo| crate::nn::transpose_layers_into(lo, 0, pi_layers, wt_pi),
                    |hi| crate::nn::transpose_layers_into(hi, split, vf_layers, wt_vf),
                );
                n_mb += 1;
                self.phases.update_gather_s += (t_grad - t_gather).as_secs_f64();
                self.phases.update_grad_s += (t_step - t_grad).as_secs_f64();
                self.phases.update_step_s += t_step.elapsed().as_secs_f64();
            }
        }
        // explained variance over the buffer
        let ret: Vec<f64> = buf.returns.iter().map(|&v| v as f64).collect();
        let val: Vec<f64> = buf.values.iter().map(|&v| v as f64).collect();
        let var = |x: &[f64]| {
            let m = x.iter().sum::<f64>() / x.len() as f64;
            x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64
        };
        let diff: Vec<f64> = ret.iter().zip(&val).map(|(r, v)| r - v).collect();
        let vr = var(&ret);
        let ev = if vr == 0.0 { f64::NAN } else { 1.0 - var(&diff) / vr };
        let c = count.max(1) as f64;
        let avg = LossSums {
            policy_loss: sums.policy_loss / c,
            value_loss: sums.value_loss / c,
            entropy: sums.entropy / c,
            approx_kl: sums.approx_kl / c,
            clip_fraction: sums.clip_fraction / c,
        };
        (avg, ev, n_mb, last_loss)
    }

    /// Mean raw episode return / length / success over the last 100 episodes.
    pub fn ep_stats(&self) -> (f64, f64, f64) {
        let n = self.ep_buffer.len().max(1) as f64;
        if self.ep_buffer.is_empty() {
            return (f64::NAN, f64::NAN, f64::NAN);
        }
        (
            self.ep_buffer.iter().map(|e| e.reward).sum::<f64>() / n,
            self.ep_buffer.iter().map(|e| e.length as f64).sum::<f64>() / n,
            self.ep_buffer.iter().filter(|e| e.success).count() as f64 / n,
        )
    }

    /// Run PPO iterations until `total_timesteps` env steps; `on_iter` sees each log row and
    /// may stop training early by returning false.
    pub fn learn(
        &mut self,
        total_timesteps: u64,
        mut on_iter: impl FnMut(&Ppo, &LogRow) -> bool,
    ) -> Result<(), RlError> {
        let total = self.cfg.n_steps * self.cfg.n_envs;
        let d = self.venv.obs_dim();
        let mut buf = Buffer {
            obs: vec![0.0; total * d],
            actions: vec![0.0; total],
            rewards: vec![0.0; total],
            starts: vec![false; total],
            values: vec![0.0; total],
            log_probs: vec![0.0; total],
            advantages: vec![0.0; total],
            returns: vec![0.0; total],
        };
        let start = *self.started.get_or_insert_with(Instant::now);
        let t0 = self.num_timesteps;
        let first = Instant::now();
        while self.num_timesteps < total_timesteps {
            // One iteration runs on a rayon worker thread: the per-minibatch `rayon::join` (and the
            // VecEnv's parallel step) then push work onto that worker's deque instead of injecting it
            // into the pool from outside and blocking this thread on a latch 2 560 times per iteration.
            let (l, ev, _, loss) = on_worker(|| {
                self.collect(&mut buf)?;
                Ok::<_, RlError>(self.train(&buf))
            })?;
            self.phases.iterations += 1;
            let (r, len, sr) = self.ep_stats();
            let el = first.elapsed().as_secs_f64();
            let row = LogRow {
                timesteps: self.num_timesteps,
                ep_rew_mean: r,
                ep_len_mean: len,
                success_rate: sr,
                policy_gradient_loss: l.policy_loss,
                value_loss: l.value_loss,
                entropy_loss: -l.entropy,
                loss,
                approx_kl: l.approx_kl,
                clip_fraction: l.clip_fraction,
                explained_variance: ev,
                fps: (self.num_timesteps - t0) as f64 / el.max(1e-9),
                wall_s: start.elapsed().as_secs_f64(),
            };
            self.log.push(row.clone());
            if !on_iter(self, &row) {
                break;
            }
        }
        Ok(())
    }

    /// Warm start from a saved policy: copies its parameters (both networks and, for a Gaussian
    /// head, `log_std`) and its VecNormalize observation statistics (mean, var, count), then
    /// re-normalizes the current observations with them. The Adam moments and the reward
    /// normalizer's return statistics start fresh (they are not stored in a policy file).
    ///
    /// A plain-observation policy warm-starts a k-step history task through
    /// [`crate::policy::Policy::widened_to_history`]: the learner starts acting exactly as the
    /// policy does on the newest observation, with zero weights on the history.
    ///
    /// Errors (typed, nothing is changed) when the policy's network layout (observation size,
    /// hidden sizes, action distribution) differs from this learner's, or when exactly one of the
    /// two uses observation normalization.
    pub fn warm_start(&mut self, p: &crate::policy::Policy) -> Result<(), RlError> {
        let widened;
        let p = match (self.task.observation_history, p.task.observation_history) {
            (Some(k), None) if p.net.obs_dim * k + k == self.policy.obs_dim => {
                let u_limit = self.task.torque_limit.unwrap_or(1.0);
                widened = p.widened_to_history(k, u_limit)?;
                &widened
            }
            _ => p,
        };
        let (a, b) = (&self.policy, &p.net);
        if a.obs_dim != b.obs_dim
            || a.pi_arch != b.pi_arch
            || a.vf_arch != b.vf_arch
            || a.dist != b.dist
            || a.params.len() != b.params.len()
        {
            return Err(RlError::InvalidConfig(format!(
                "init policy network (obs {}, pi {:?}, vf {:?}, {:?}) does not match the learner's (obs {}, pi {:?}, vf {:?}, {:?})",
                b.obs_dim, b.pi_arch, b.vf_arch, b.dist, a.obs_dim, a.pi_arch, a.vf_arch, a.dist
            )));
        }
        if b.params.iter().any(|v| !v.is_finite()) {
            return Err(RlError::InvalidConfig("init policy has non-finite parameters".into()));
        }
        match (self.norm.as_mut(), &p.obs_norm) {
            (Some(n), Some(o)) => {
                if o.mean.len() != n.obs_rms.mean.len()
                    || o.var.len() != n.obs_rms.var.len()
                    || !(o.count.is_finite() && o.count > 0.0)
                {
                    return Err(RlError::InvalidConfig(
                        "init policy obs_normalization has the wrong size or count".into(),
                    ));
                }
                n.obs_rms.mean.clone_from(&o.mean);
                n.obs_rms.var.clone_from(&o.var);
                n.obs_rms.count = o.count;
                n.normalize_obs(&self.venv.obs, &mut self.last_obs);
            }
            (None, None) => {}
            (mine, _) => {
                return Err(RlError::InvalidConfig(format!(
                    "init policy {} observation normalization but this config {}",
                    if p.obs_norm.is_some() { "uses" } else { "lacks" },
                    if mine.is_some() { "enables it" } else { "disables it" }
                )));
            }
        }
        self.policy.params.clone_from(&p.net.params);
        if let (Some(v), Some(o)) = (self.cfg.warm_start_log_std, self.policy.log_std_off) {
            let n = self.policy.dist.head_dim();
            self.policy.params[o..o + n].iter_mut().for_each(|x| *x = v as f32);
        }
        Ok(())
    }

    /// Observation normalization (mean, var) if VecNormalize is on.
    pub fn obs_norm(&self) -> Option<crate::policy::ObsNorm> {
        self.norm.as_ref().map(|n| crate::policy::ObsNorm {
            mean: n.obs_rms.mean.clone(),
            var: n.obs_rms.var.clone(),
            count: n.obs_rms.count,
            epsilon: n.epsilon,
            clip_obs: n.clip_obs,
        })
    }

    /// The current policy as a runnable policy.
    pub fn to_policy(&self) -> crate::policy::Policy {
        crate::policy::Policy { net: self.policy.clone(), obs_norm: self.obs_norm(), task: self.task.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(seed: u64, normalize: bool) -> PpoConfig {
        PpoConfig {
            n_envs: 2,
            n_steps: 64,
            batch_size: 64,
            n_epochs: 2,
            normalize,
            total_timesteps: 256,
            seed,
            ..PpoConfig::default()
        }
    }

    #[test]
    fn warm_start_copies_weights_log_std_and_obs_statistics() {
        let task = TaskConfig::preset("continuous").expect("preset");
        let mut a = Ppo::new(small(1, true), task.clone()).expect("learner");
        a.learn(256, |_, _| true).expect("learn");
        let saved = a.to_policy();
        let mut b = Ppo::new(small(7, true), task).expect("learner");
        assert_ne!(b.policy.params, saved.net.params, "different seeds must start from different weights");
        b.warm_start(&saved).expect("warm start");
        assert_eq!(b.policy.params, saved.net.params);
        assert_eq!(b.policy.log_std(), saved.net.log_std());
        let (n, o) = (b.obs_norm().expect("norm"), saved.obs_norm.clone().expect("norm"));
        assert_eq!((n.mean, n.var, n.count), (o.mean, o.var, o.count));
        // the warm-started learner acts like the saved policy on the same observation
        let obs = [0.9f32, 0.1, 0.8, -0.2, 0.3, -0.5];
        let mut rng = Pcg64::seed_from_u64(0);
        let before = saved.act(&obs, true, &mut rng).expect("act");
        assert_eq!(b.to_policy().act(&obs, true, &mut rng).expect("act"), before);
        // and keeps training from there
        b.learn(256, |_, _| true).expect("learn after warm start");
        assert_ne!(b.policy.params, saved.net.params);
    }

    #[test]
    fn warm_start_log_std_reopens_exploration_and_keeps_the_rest() {
        let task = TaskConfig::preset("continuous").expect("preset");
        let mut a = Ppo::new(PpoConfig { log_std_init: -3.5, ..small(1, true) }, task.clone()).expect("learner");
        a.learn(256, |_, _| true).expect("learn");
        let saved = a.to_policy();
        let cfg = PpoConfig { warm_start_log_std: Some(-1.0), ..small(7, true) };
        let mut b = Ppo::new(cfg, task).expect("learner");
        b.warm_start(&saved).expect("warm start");
        assert_eq!(b.policy.log_std(), vec![-1.0]);
        assert_ne!(saved.net.log_std(), vec![-1.0]);
        let o = b.policy.log_std_off.expect("gaussian");
        let (mine, theirs) = (&b.policy.params, &saved.net.params);
        assert_eq!((&mine[..o], &mine[o + 1..]), (&theirs[..o], &theirs[o + 1..]), "only log_std changes");
        let bad = PpoConfig { warm_start_log_std: Some(f64::NAN), ..small(7, true) };
        assert!(bad.validate().unwrap_err().to_string().contains("warm_start_log_std"));
    }

    #[test]
    fn plain_policy_warm_starts_a_history_task_acting_on_the_newest_observation() {
        let task = TaskConfig::preset("continuous").expect("preset");
        let mut a = Ppo::new(small(1, true), task.clone()).expect("learner");
        a.learn(256, |_, _| true).expect("learn");
        let saved = a.to_policy();
        let history = TaskConfig { observation_history: Some(3), ..task };
        let mut b = Ppo::new(small(7, true), history).expect("learner");
        assert_eq!(b.policy.obs_dim, 21);
        b.warm_start(&saved).expect("warm start widens the plain policy");
        let newest = [0.9f32, 0.1, 0.8, -0.2, 0.3, -0.5];
        let mut rng = Pcg64::seed_from_u64(0);
        let want = saved.act(&newest, true, &mut rng).expect("act");
        let wide = b.to_policy();
        for older in [[0.0f32; 15], [0.7; 15], [-3.0; 15]] {
            let stacked: Vec<f32> = newest.iter().chain(&older).copied().collect();
            assert_eq!(wide.act(&stacked, true, &mut rng).expect("act"), want, "history {older:?}");
        }
        let n = b.obs_norm().expect("norm");
        let o = saved.obs_norm.clone().expect("norm");
        assert_eq!((&n.mean[..6], &n.mean[6..12], n.mean[18]), (&o.mean[..], &o.mean[..], 0.0));
        assert_eq!(n.count, o.count);
        b.learn(256, |_, _| true).expect("learn after warm start");
        let first = &b.policy.pi[0];
        let on_history = (0..first.out_dim).any(|r| {
            let w = &b.policy.params[first.w_off + r * first.in_dim..first.w_off + (r + 1) * first.in_dim];
            w[6..].iter().any(|v| *v != 0.0)
        });
        assert!(on_history, "training moves the weights on the history");
        let again = Ppo::new(small(7, true), TaskConfig { observation_history: Some(3), ..saved.task.clone() });
        let e = saved.widened_to_history(0, 5.0).unwrap_err().to_string();
        assert!(e.contains("k = 0"), "{e}");
        assert!(again.expect("learner").to_policy().widened_to_history(2, 5.0).is_err(), "already a history policy");
    }

    #[test]
    fn warm_start_rejects_mismatched_networks_and_normalization() {
        let task = TaskConfig::preset("continuous").expect("preset");
        let saved = Ppo::new(small(1, true), task.clone()).expect("learner").to_policy();
        let mut wide =
            Ppo::new(PpoConfig { net_arch_pi: vec![32, 32], ..small(2, true) }, task.clone()).expect("learner");
        let p0 = wide.policy.params.clone();
        assert!(matches!(wide.warm_start(&saved), Err(RlError::InvalidConfig(_))));
        assert_eq!(wide.policy.params, p0, "a failed warm start changes nothing");
        let mut plain = Ppo::new(small(2, false), task.clone()).expect("learner");
        assert!(matches!(plain.warm_start(&saved), Err(RlError::InvalidConfig(_))));
        let discrete =
            Ppo::new(small(1, false), TaskConfig::preset("acrobot-v1").expect("preset")).expect("learner").to_policy();
        assert!(plain.warm_start(&discrete).is_err());
        let mut nan = saved.clone();
        nan.net.params[0] = f32::NAN;
        let mut c = Ppo::new(small(3, true), task).expect("learner");
        assert!(c.warm_start(&nan).is_err());
    }
}
