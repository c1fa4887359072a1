//! SB3's `ActorCriticPolicy` (MlpPolicy): separate policy and value MLPs (default 64×64 tanh),
//! `action_net` and `value_net` heads, and the action distribution.
//!
//! * Categorical (Discrete spaces): logits z, log π(a) = z_a − logsumexp(z),
//!   H = −Σ p log p; ∂log π/∂z_j = δ_ja − p_j, ∂H/∂z_j = −p_j (log p_j + H).
//! * Diagonal Gaussian (Box spaces): mean μ = action_net(h), state-independent `log_std`
//!   (init 0); log π(a) = Σ_d [−(a−μ)²/(2σ²) − log σ − ½ log 2π], H = Σ_d (½ + ½ log 2π + log σ);
//!   ∂log π/∂μ = (a−μ)/σ², ∂log π/∂log σ = (a−μ)²/σ² − 1. Sampled actions are stored unclipped
//!   and clipped to the bounds before the env sees them; the deterministic action is μ.
//! * Orthogonal init with SB3's gains: √2 for the extractor layers, 0.01 for `action_net`,
//!   1 for `value_net`; biases 0.
//!
//! The PPO minibatch loss (SB3 `PPO.train`) with normalized advantages Â, ratio
//! r = exp(log π − log π_old):
//! `L = −mean(min(Â r, Â clip(r, 1±ε))) + c_ent·(−mean H) + c_vf·mean((R − V)²)`;
//! ∂L/∂log π_i = −Â_i r_i [Â_i r_i ≤ Â_i clip(r_i)] / B, ∂L/∂V_i = 2 c_vf (V_i − R_i)/B.

use std::ops::Range;

use rand::Rng;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::env::{Action, Space};
use crate::error::RlError;
use crate::nn::{self, Layer, Real};
use crate::task::TaskConfig;

/// The action distribution and how its samples become env actions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ActionDist {
    /// Discrete(n): action = argmax / sample of the logits.
    Categorical { n: usize },
    /// Box(low, high): action = clip(μ [+ σ ε], low, high).
    DiagGaussian { low: Vec<f64>, high: Vec<f64> },
}

impl ActionDist {
    pub fn for_space(space: &Space) -> Self {
        match space {
            Space::Discrete { n } => ActionDist::Categorical { n: *n },
            Space::Box { low, high } => ActionDist::DiagGaussian { low: low.clone(), high: high.clone() },
        }
    }
    /// Size of the `action_net` output.
    pub fn head_dim(&self) -> usize {
        match self {
            ActionDist::Categorical { n } => *n,
            ActionDist::DiagGaussian { low, .. } => low.len(),
        }
    }
    /// Stored action (index or raw Gaussian sample) → what the env gets.
    pub fn to_env_action(&self, stored: f64) -> Action {
        match self {
            ActionDist::Categorical { .. } => Action::Discrete(stored as usize),
            ActionDist::DiagGaussian { low, high } => Action::Continuous(stored.clamp(low[0], high[0])),
        }
    }
}

/// Reused forward/backward buffers.
#[derive(Clone, Debug, Default)]
pub struct Workspace<T> {
    pub pi_acts: Vec<Vec<T>>,
    pub vf_acts: Vec<Vec<T>>,
    dhead: Vec<T>,
    dv: Vec<T>,
    scratch: (Vec<T>, Vec<T>),
    /// `Wᵀ` of every layer of (π, V) while frozen ([`ActorCritic::freeze`]).
    frozen: Option<WeightsT<T>>,
}

/// Every layer's `Wᵀ` (`in × out`) of the π and V nets: what the batched forward multiplies by,
/// kept while the parameters it was made from do not change (a rollout; one minibatch update,
/// refreshed right after the optimizer step).
#[derive(Clone, Debug, Default)]
pub struct WeightsT<T> {
    pub pi: Vec<Vec<T>>,
    pub vf: Vec<Vec<T>>,
}

impl<T> Workspace<T> {
    /// Forget the weights [`ActorCritic::freeze`] stored (call before the parameters change).
    pub fn thaw(&mut self) {
        self.frozen = None;
    }
}

/// Sums over a block of minibatch rows (divide by B at the end).
#[derive(Clone, Copy, Debug, Default)]
pub struct LossSums {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
}

impl LossSums {
    pub fn add(&mut self, o: &LossSums) {
        self.policy_loss += o.policy_loss;
        self.value_loss += o.value_loss;
        self.entropy += o.entropy;
        self.approx_kl += o.approx_kl;
        self.clip_fraction += o.clip_fraction;
    }
}

/// One minibatch, row-major.
pub struct Minibatch<'a, T> {
    pub obs: &'a [T],
    pub actions: &'a [f32],
    pub old_log_prob: &'a [f32],
    pub advantages: &'a [f32],
    pub returns: &'a [f32],
}

/// PPO loss coefficients.
#[derive(Clone, Copy, Debug)]
pub struct LossCoefs {
    pub clip_range: f64,
    pub ent_coef: f64,
    pub vf_coef: f64,
    pub normalize_advantage: bool,
}

const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_8;

/// Actor-critic network with flat parameters.
#[derive(Clone, Debug)]
pub struct ActorCritic<T> {
    pub obs_dim: usize,
    pub pi_arch: Vec<usize>,
    pub vf_arch: Vec<usize>,
    pub dist: ActionDist,
    pub params: Vec<T>,
    pub pi: Vec<Layer>,
    pub vf: Vec<Layer>,
    /// Offset of `log_std` (Gaussian only).
    pub log_std_off: Option<usize>,
}

impl<T: Real> ActorCritic<T> {
    /// Layout only (parameters zero).
    pub fn layout(obs_dim: usize, pi_arch: &[usize], vf_arch: &[usize], dist: ActionDist) -> Result<Self, RlError> {
        if obs_dim == 0 || pi_arch.contains(&0) || vf_arch.contains(&0) || dist.head_dim() == 0 {
            return Err(RlError::InvalidConfig("network sizes must be > 0".into()));
        }
        let mut off = 0;
        let mut s = vec![obs_dim];
        s.extend_from_slice(pi_arch);
        s.push(dist.head_dim());
        let pi = nn::layout(&s, &mut off);
        let mut s = vec![obs_dim];
        s.extend_from_slice(vf_arch);
        s.push(1);
        let vf = nn::layout(&s, &mut off);
        let log_std_off = match &dist {
            ActionDist::DiagGaussian { .. } => {
                let o = off;
                off += dist.head_dim();
                Some(o)
            }
            ActionDist::Categorical { .. } => None,
        };
        Ok(Self {
            obs_dim,
            pi_arch: pi_arch.to_vec(),
            vf_arch: vf_arch.to_vec(),
            dist,
            params: vec![T::zero(); off],
            pi,
            vf,
            log_std_off,
        })
    }

    /// SB3 initialisation (orthogonal, gains √2 / 0.01 / 1, zero biases, log_std = `log_std_init`).
    pub fn new<R: Rng>(
        obs_dim: usize,
        pi_arch: &[usize],
        vf_arch: &[usize],
        dist: ActionDist,
        log_std_init: f64,
        rng: &mut R,
    ) -> Result<Self, RlError> {
        let mut me = Self::layout(obs_dim, pi_arch, vf_arch, dist)?;
        let init = |layers: &[Layer], head_gain: f64, params: &mut [T], rng: &mut R| {
            for (k, l) in layers.iter().enumerate() {
                let gain = if k + 1 == layers.len() { head_gain } else { 2f64.sqrt() };
                nn::orthogonal(rng, l.out_dim, l.in_dim, gain, &mut params[l.w_off..l.w_off + l.in_dim * l.out_dim]);
            }
        };
        let (pi, vf) = (me.pi.clone(), me.vf.clone());
        init(&pi, 0.01, &mut me.params, rng);
        init(&vf, 1.0, &mut me.params, rng);
        if let Some(o) = me.log_std_off {
            for v in &mut me.params[o..o + me.dist.head_dim()] {
                *v = T::of(log_std_init);
            }
        }
        Ok(me)
    }

    pub fn n_params(&self) -> usize {
        self.params.len()
    }

    pub fn workspace(&self) -> Workspace<T> {
        Workspace {
            pi_acts: vec![Vec::new(); self.pi.len() + 1],
            vf_acts: vec![Vec::new(); self.vf.len() + 1],
            ..Default::default()
        }
    }

    /// Store the transposed weights of the current parameters in `ws`, so that its batched
    /// forward passes skip the per-call transposes (a rollout: 2 048 forward passes with the same
    /// weights). Valid until the parameters change: call [`Workspace::thaw`] before that.
    pub fn freeze(&self, ws: &mut Workspace<T>) {
        ws.frozen = Some(self.transposed());
    }

    /// The transposed weights of the current parameters.
    pub fn transposed(&self) -> WeightsT<T> {
        WeightsT {
            pi: nn::transposed_weights(&self.params, &self.pi),
            vf: nn::transposed_weights(&self.params, &self.vf),
        }
    }

    /// Forward both nets on `b` rows of `obs`; head outputs in `ws.pi_acts.last()`, values in `ws.vf_acts.last()`.
    pub fn forward(&self, obs: &[T], b: usize, ws: &mut Workspace<T>, values: bool) {
        self.forward_wt(obs, b, ws, values, None);
    }

    /// [`ActorCritic::forward`] with the transposed weights of the current parameters given
    /// (`wt`), else those frozen in `ws`, else transposed per call. The same bits in every case.
    pub fn forward_wt(&self, obs: &[T], b: usize, ws: &mut Workspace<T>, values: bool, wt: Option<&WeightsT<T>>) {
        let (wt_pi, wt_vf) = match wt.or(ws.frozen.as_ref()) {
            Some(w) => (Some(&w.pi[..]), Some(&w.vf[..])),
            None => (None, None),
        };
        ws.pi_acts[0].clear();
        ws.pi_acts[0].extend_from_slice(&obs[..b * self.obs_dim]);
        nn::forward_with(&self.params, &self.pi, wt_pi, b, &mut ws.pi_acts);
        if values {
            ws.vf_acts[0].clear();
            ws.vf_acts[0].extend_from_slice(&obs[..b * self.obs_dim]);
            nn::forward_with(&self.params, &self.vf, wt_vf, b, &mut ws.vf_acts);
        }
    }

    pub fn log_std(&self) -> Vec<f64> {
        match self.log_std_off {
            Some(o) => self.params[o..o + self.dist.head_dim()].iter().map(|v| v.f64()).collect(),
            None => vec![],
        }
    }

    /// Sample (or, deterministic, take the mode of) one action per row after `forward`.
    /// Returns (stored action, log π(action)) per row; for 1-D Gaussian the stored action is the raw sample.
    pub fn sample<R: Rng>(
        &self,
        ws: &Workspace<T>,
        b: usize,
        deterministic: bool,
        rng: &mut R,
        out: &mut Vec<(f32, f32)>,
    ) {
        out.clear();
        let head = ws.pi_acts.last().expect("forward ran");
        let k = self.dist.head_dim();
        match &self.dist {
            ActionDist::Categorical { .. } => {
                for r in 0..b {
                    let z = &head[r * k..(r + 1) * k];
                    let m = z.iter().fold(f64::NEG_INFINITY, |m, v| m.max(v.f64()));
                    let lse = m + z.iter().map(|v| (v.f64() - m).exp()).sum::<f64>().ln();
                    let a = if deterministic {
                        (0..k).fold(0, |best, j| if z[j].f64() > z[best].f64() { j } else { best })
                    } else {
                        let u: f64 = rng.gen();
                        let mut c = 0.0;
                        let mut pick = k - 1;
                        for j in 0..k {
                            c += (z[j].f64() - lse).exp();
                            if u < c {
                                pick = j;
                                break;
                            }
                        }
                        pick
                    };
                    out.push((a as f32, (z[a].f64() - lse) as f32));
                }
            }
            ActionDist::DiagGaussian { .. } => {
                let ls = self.log_std();
                for r in 0..b {
                    let mut logp = 0.0;
                    let mut a0 = 0f32;
                    for d in 0..k {
                        let mu = head[r * k + d].f64();
                        let sigma = ls[d].exp();
                        let a = if deterministic { mu } else { mu + sigma * rng.sample::<f64, _>(StandardNormal) };
                        let a = a as f32;
                        let z = (a as f64 - mu) / sigma;
                        logp += -0.5 * z * z - ls[d] - HALF_LOG_2PI;
                        if d == 0 {
                            a0 = a;
                        }
                    }
                    out.push((a0, logp as f32));
                }
            }
        }
    }

    /// Loss sums and gradients (accumulated into `grads`) for `rows` of a minibatch of size
    /// `batch` whose advantages have mean `adv_mean` and (unbiased) std `adv_std`.
    #[allow(clippy::too_many_arguments)]
    pub fn loss_grad(
        &self,
        mb: &Minibatch<T>,
        rows: Range<usize>,
        batch: usize,
        adv_mean: f64,
        adv_std: f64,
        c: &LossCoefs,
        ws: &mut Workspace<T>,
        grads: &mut [T],
    ) -> LossSums {
        self.loss_grad_wt(mb, rows, batch, (adv_mean, adv_std), c, None, ws, grads)
    }

    /// [`ActorCritic::loss_grad`] with the transposed weights of the current parameters given
    /// (shared by the two halves of a minibatch instead of transposed in each); the same bits.
    #[allow(clippy::too_many_arguments)]
    pub fn loss_grad_wt(
        &self,
        mb: &Minibatch<T>,
        rows: Range<usize>,
        batch: usize,
        (adv_mean, adv_std): (f64, f64),
        c: &LossCoefs,
        wt: Option<&WeightsT<T>>,
        ws: &mut Workspace<T>,
        grads: &mut [T],
    ) -> LossSums {
        let b = rows.len();
        let d = self.obs_dim;
        let k = self.dist.head_dim();
        let obs = &mb.obs[rows.start * d..rows.end * d];
        self.forward_wt(obs, b, ws, true, wt);
        let inv_b = 1.0 / batch as f64;
        let mut sums = LossSums::default();
        ws.dhead.clear();
        ws.dhead.resize(b * k, T::zero());
        ws.dv.clear();
        ws.dv.resize(b, T::zero());
        let ls = self.log_std();
        let mut dlog_std = vec![0.0f64; ls.len()];
        let mut lp_p: Vec<(f64, f64)> = Vec::with_capacity(k);
        let head = ws.pi_acts.last().expect("forward ran");
        let values = ws.vf_acts.last().expect("forward ran");
        for (i, r) in rows.clone().enumerate() {
            let adv = if c.normalize_advantage {
                (mb.advantages[r] as f64 - adv_mean) / (adv_std + 1e-8)
            } else {
                mb.advantages[r] as f64
            };
            // log-prob, entropy and their gradients w.r.t. the head
            let (logp, ent) = match &self.dist {
                ActionDist::Categorical { .. } => {
                    // log p_j and p_j once per row, reused by the gradient below (same values)
                    let z = &head[i * k..(i + 1) * k];
                    let m = z.iter().fold(f64::NEG_INFINITY, |m, v| m.max(v.f64()));
                    let lse = m + z.iter().map(|v| (v.f64() - m).exp()).sum::<f64>().ln();
                    let a = mb.actions[r] as usize;
                    lp_p.clear();
                    lp_p.extend(z.iter().map(|v| {
                        let lp = v.f64() - lse;
                        (lp, lp.exp())
                    }));
                    let ent: f64 = -lp_p.iter().map(|&(lp, p)| p * lp).sum::<f64>();
                    (lp_p[a.min(k - 1)].0, ent)
                }
                ActionDist::DiagGaussian { .. } => {
                    let mut lp = 0.0;
                    let mut ent = 0.0;
                    for dd in 0..k {
                        let mu = head[i * k + dd].f64();
                        let z = (mb.actions[r] as f64 - mu) / ls[dd].exp();
                        lp += -0.5 * z * z - ls[dd] - HALF_LOG_2PI;
                        ent += 0.5 + HALF_LOG_2PI + ls[dd];
                    }
                    (lp, ent)
                }
            };
            let log_ratio = logp - mb.old_log_prob[r] as f64;
            let ratio = log_ratio.exp();
            let clipped = ratio.clamp(1.0 - c.clip_range, 1.0 + c.clip_range);
            let (t1, t2) = (adv * ratio, adv * clipped);
            sums.policy_loss += -t1.min(t2);
            sums.entropy += ent;
            sums.approx_kl += (ratio - 1.0) - log_ratio;
            if (ratio - 1.0).abs() > c.clip_range {
                sums.clip_fraction += 1.0;
            }
            let dlogp = if t1 <= t2 { -t1 * inv_b } else { 0.0 };
            let dent = -c.ent_coef * inv_b;
            match &self.dist {
                ActionDist::Categorical { .. } => {
                    let a = mb.actions[r] as usize;
                    for (j, &(lpj, pj)) in lp_p.iter().enumerate() {
                        let g_lp = if j == a { 1.0 - pj } else { -pj };
                        let g_ent = -pj * (lpj + ent);
                        ws.dhead[i * k + j] = T::of(dlogp * g_lp + dent * g_ent);
                    }
                }
                ActionDist::DiagGaussian { .. } => {
                    for dd in 0..k {
                        let mu = head[i * k + dd].f64();
                        let var = (2.0 * ls[dd]).exp();
                        let diff = mb.actions[r] as f64 - mu;
                        ws.dhead[i * k + dd] = T::of(dlogp * diff / var);
                        dlog_std[dd] += dlogp * (diff * diff / var - 1.0) + dent;
                    }
                }
            }
            let v = values[i].f64();
            let ret = mb.returns[r] as f64;
            sums.value_loss += (ret - v) * (ret - v);
            ws.dv[i] = T::of(2.0 * c.vf_coef * (v - ret) * inv_b);
        }
        nn::backward(&self.params, grads, &self.pi, b, &ws.pi_acts, &ws.dhead, &mut ws.scratch);
        nn::backward(&self.params, grads, &self.vf, b, &ws.vf_acts, &ws.dv, &mut ws.scratch);
        if let Some(o) = self.log_std_off {
            for (dd, g) in dlog_std.iter().enumerate() {
                grads[o + dd] += T::of(*g);
            }
        }
        sums
    }
}

/// VecNormalize observation statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNorm {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
    pub epsilon: f64,
    pub clip_obs: f64,
}

/// Reusable buffers for [`Policy::act_in`].
#[derive(Clone, Debug, Default)]
pub struct ActScratch {
    ws: Workspace<f32>,
    obs: Vec<f32>,
    samples: Vec<(f32, f32)>,
}

/// A runnable policy: network, observation normalization, and the task it acts in.
#[derive(Clone, Debug)]
pub struct Policy {
    pub net: ActorCritic<f32>,
    pub obs_norm: Option<ObsNorm>,
    pub task: TaskConfig,
}

impl Policy {
    /// Deterministic (or sampled) action for one raw observation.
    pub fn act(&self, obs: &[f32], deterministic: bool, rng: &mut Pcg64) -> Result<Action, RlError> {
        self.act_in(obs, deterministic, rng, &mut ActScratch::default())
    }

    /// [`Policy::act`] reusing buffers (no allocation after the first call).
    pub fn act_in(
        &self,
        obs: &[f32],
        deterministic: bool,
        rng: &mut Pcg64,
        s: &mut ActScratch,
    ) -> Result<Action, RlError> {
        if obs.len() != self.net.obs_dim {
            return Err(RlError::InvalidInput(format!(
                "observation has {} values, policy expects {}",
                obs.len(),
                self.net.obs_dim
            )));
        }
        if obs.iter().any(|v| !v.is_finite()) {
            return Err(RlError::InvalidInput("observation is not finite".into()));
        }
        if s.ws.pi_acts.len() != self.net.pi.len() + 1 {
            s.ws = self.net.workspace();
        }
        s.obs.clear();
        s.obs.extend_from_slice(obs);
        if let Some(n) = &self.obs_norm {
            normalize_with(&n.mean, &n.var, n.epsilon, n.clip_obs, obs, &mut s.obs);
        }
        self.net.forward(&s.obs, 1, &mut s.ws, false);
        self.net.sample(&s.ws, 1, deterministic, rng, &mut s.samples);
        Ok(self.net.dist.to_env_action(s.samples[0].0 as f64))
    }

    /// This plain-observation policy as a k-step history policy that acts exactly as it does:
    /// the stacked observation is `[o_t, o_{t−1}, …, o_{t−k+1}, u_{t−1}, …, u_{t−k}]`
    /// ([`crate::wrappers::HistoryStack`]), and the first layer of both networks keeps its
    /// weights on o_t and gets zero weights on the older observations and the torques, so the
    /// output depends on o_t alone until training moves them. The observation statistics of o_t
    /// are copied to every older slot; the torque slots start at mean 0 and the variance of a
    /// uniform torque on ±`u_limit`, with the policy's count. A warm start of a history task from
    /// a plain policy goes through this (`Ppo::warm_start`).
    pub fn widened_to_history(&self, k: usize, u_limit: f64) -> Result<Self, RlError> {
        let d = self.net.obs_dim;
        if k == 0 || !(u_limit.is_finite() && u_limit > 0.0) {
            return Err(RlError::InvalidConfig(format!("widen to history: k = {k} >= 1, u_limit = {u_limit} > 0")));
        }
        if self.task.observation_history.is_some() {
            return Err(RlError::InvalidConfig("widen to history: the policy already has a history".into()));
        }
        let wide_dim = k * (d + 1);
        let mut net =
            ActorCritic::<f32>::layout(wide_dim, &self.net.pi_arch, &self.net.vf_arch, self.net.dist.clone())?;
        let pairs = net.pi.iter().zip(&self.net.pi).chain(net.vf.iter().zip(&self.net.vf));
        for (j, (new, old)) in pairs.enumerate() {
            let first = j == 0 || j == self.net.pi.len();
            for r in 0..old.out_dim {
                let (src, dst) = (old.w_off + r * old.in_dim, new.w_off + r * new.in_dim);
                net.params[dst..dst + old.in_dim].copy_from_slice(&self.net.params[src..src + old.in_dim]);
                if first {
                    net.params[dst + old.in_dim..dst + new.in_dim].iter_mut().for_each(|w| *w = 0.0);
                }
            }
            net.params[new.b_off..new.b_off + new.out_dim]
                .copy_from_slice(&self.net.params[old.b_off..old.b_off + old.out_dim]);
        }
        if let (Some(a), Some(b)) = (net.log_std_off, self.net.log_std_off) {
            let n = net.dist.head_dim();
            net.params[a..a + n].copy_from_slice(&self.net.params[b..b + n]);
        }
        let obs_norm = self.obs_norm.as_ref().map(|o| {
            let (mut mean, mut var) = (o.mean.repeat(k), o.var.repeat(k));
            mean.extend(std::iter::repeat_n(0.0, k));
            var.extend(std::iter::repeat_n(u_limit * u_limit / 3.0, k));
            ObsNorm { mean, var, ..o.clone() }
        });
        let task = TaskConfig { observation_history: Some(k), ..self.task.clone() };
        Ok(Self { net, obs_norm, task })
    }

    /// Torque an action means in this task.
    pub fn torque(&self, a: Action) -> f64 {
        match a {
            Action::Discrete(i) => self.task.acrobot.avail_torque.get(i).copied().unwrap_or(0.0),
            Action::Continuous(u) => u,
        }
    }
}

/// `clip((o − μ)/√(σ² + ε), ±clip)` row by row, computed in float64, stored as float32.
pub fn normalize_with(mean: &[f64], var: &[f64], eps: f64, clip: f64, obs: &[f32], out: &mut [f32]) {
    let d = mean.len();
    for (o, r) in obs.chunks(d).zip(out.chunks_mut(d)) {
        for j in 0..d {
            r[j] = ((o[j] as f64 - mean[j]) / (var[j] + eps).sqrt()).clamp(-clip, clip) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn check(dist: ActionDist, ent_coef: f64) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let mut ac = ActorCritic::<f64>::new(4, &[8, 8], &[8, 8], dist.clone(), 0.3, &mut rng).unwrap();
        // perturb so the heads are not ~0 and ratios differ from 1
        for p in ac.params.iter_mut() {
            *p += 0.3 * rng.sample::<f64, _>(StandardNormal);
        }
        let b = 6;
        let obs: Vec<f64> = (0..b * 4).map(|_| rng.sample::<f64, _>(StandardNormal)).collect();
        let actions: Vec<f32> = (0..b)
            .map(|i| match &dist {
                ActionDist::Categorical { n } => (i % n) as f32,
                _ => rng.sample::<f64, _>(StandardNormal) as f32,
            })
            .collect();
        let old: Vec<f32> = (0..b).map(|_| -1.0 + 0.3 * rng.sample::<f64, _>(StandardNormal) as f32).collect();
        let adv: Vec<f32> = (0..b).map(|_| rng.sample::<f64, _>(StandardNormal) as f32).collect();
        let ret: Vec<f32> = (0..b).map(|_| rng.sample::<f64, _>(StandardNormal) as f32).collect();
        let mb = Minibatch { obs: &obs, actions: &actions, old_log_prob: &old, advantages: &adv, returns: &ret };
        let c = LossCoefs { clip_range: 0.2, ent_coef, vf_coef: 0.5, normalize_advantage: false };
        let loss = |ac: &ActorCritic<f64>| {
            let mut ws = ac.workspace();
            let mut g = vec![0.0; ac.n_params()];
            let s = ac.loss_grad(&mb, 0..b, b, 0.0, 1.0, &c, &mut ws, &mut g);
            (s.policy_loss - c.ent_coef * s.entropy + c.vf_coef * s.value_loss) / b as f64
        };
        let mut ws = ac.workspace();
        let mut g = vec![0.0; ac.n_params()];
        ac.loss_grad(&mb, 0..b, b, 0.0, 1.0, &c, &mut ws, &mut g);
        for i in 0..ac.n_params() {
            let h = 1e-6;
            let old = ac.params[i];
            ac.params[i] = old + h;
            let lp = loss(&ac);
            ac.params[i] = old - h;
            let lm = loss(&ac);
            ac.params[i] = old;
            let fd = (lp - lm) / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                "param {i}/{}: fd {fd} vs analytic {}",
                ac.n_params(),
                g[i]
            );
        }
    }

    #[test]
    fn ppo_loss_gradient_categorical() {
        check(ActionDist::Categorical { n: 3 }, 0.01);
    }
    #[test]
    fn ppo_loss_gradient_gaussian() {
        check(ActionDist::DiagGaussian { low: vec![-5.0], high: vec![5.0] }, 0.01);
    }
}
