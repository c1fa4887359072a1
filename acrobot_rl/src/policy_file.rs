//! Policy files, running a policy, evaluation, and the [`PolicyController`].
//!
//! A policy directory holds `policy.safetensors` (float32 tensors with SB3's names:
//! `mlp_extractor.policy_net.{0,2}.{weight,bias}`, `mlp_extractor.value_net.{0,2}.{weight,bias}`,
//! `action_net.{weight,bias}`, `value_net.{weight,bias}`, and `log_std` for continuous actions;
//! weights are `[out, in]`) and `policy.json`, the sidecar: architecture, activation,
//! observation normalization, action space and mapping, the task (env + wrappers), and how it
//! was trained (command, seed, timesteps, hyperparameters).
//!
//! Running it with numpy (see `peers/gym_policy_eval.py`):
//! ```text
//! o = clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)   # if obs_normalization
//! h = tanh(W0 @ o + b0); h = tanh(W2 @ h + b2)                        # policy_net.0, .2
//! z = action_net.weight @ h + action_net.bias
//! discrete: a = argmax(z) (Acrobot-v1 torque = [-1, 0, 1][a]);  box: u = clip(z, low, high)
//! ```

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use acrobot_sim::{Control, Controller, Mode, SolverStatus, State};
use rand::SeedableRng;
use rand_pcg::Pcg64;
use rayon::prelude::*;
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::acrobot;
use crate::env::{Env, ResetOptions};
use crate::error::RlError;
use crate::nn::Layer;
pub use crate::policy::{ActScratch, ObsNorm, Policy};
use crate::policy::{ActionDist, ActorCritic};
use crate::task::TaskConfig;
use crate::wrappers::HistoryStack;

pub const FORMAT: &str = "acrobot-rl-policy/1";
pub const WEIGHTS_FILE: &str = "policy.safetensors";
pub const SIDECAR_FILE: &str = "policy.json";

/// How a policy was trained (sidecar `training`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    pub command: String,
    pub seed: u64,
    pub timesteps: u64,
    pub wall_s: f64,
    /// The PPO hyperparameters (a serialized `ppo::PpoConfig`; kept as JSON so that the
    /// policy-file layer does not depend on the trainer).
    pub ppo: Option<Value>,
    pub final_ep_rew_mean: Option<f64>,
    /// Warm start (`acrobot rl train --init-policy DIR`): the directory and how that policy was
    /// trained, so a fine-tuned policy still records its whole lineage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_policy: Option<InitPolicy>,
}

/// The policy a training run started from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InitPolicy {
    pub dir: String,
    pub training: Box<TrainingInfo>,
}

fn tensor_names(net: &ActorCritic<f32>) -> Vec<(String, Layer, bool)> {
    let mut v = vec![];
    for (prefix, layers, head) in
        [("mlp_extractor.policy_net", &net.pi, "action_net"), ("mlp_extractor.value_net", &net.vf, "value_net")]
    {
        for (k, l) in layers.iter().enumerate() {
            let name = if k + 1 == layers.len() { head.to_string() } else { format!("{prefix}.{}", 2 * k) };
            v.push((format!("{name}.weight"), *l, true));
            v.push((format!("{name}.bias"), *l, false));
        }
    }
    v
}

impl Policy {
    /// Write `policy.safetensors` + `policy.json` into `dir`.
    pub fn save(&self, dir: &Path, training: &TrainingInfo) -> Result<(), RlError> {
        std::fs::create_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
        let mut bytes: Vec<(String, Vec<u8>, Vec<usize>)> = vec![];
        let p = &self.net.params;
        let le = |s: &[f32]| s.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
        for (name, l, is_w) in tensor_names(&self.net) {
            if is_w {
                bytes.push((name, le(&p[l.w_off..l.w_off + l.in_dim * l.out_dim]), vec![l.out_dim, l.in_dim]));
            } else {
                bytes.push((name, le(&p[l.b_off..l.b_off + l.out_dim]), vec![l.out_dim]));
            }
        }
        if let Some(o) = self.net.log_std_off {
            let k = self.net.dist.head_dim();
            bytes.push(("log_std".into(), le(&p[o..o + k]), vec![k]));
        }
        let views: Vec<(String, TensorView)> = bytes
            .iter()
            .map(|(n, b, s)| (n.clone(), TensorView::new(Dtype::F32, s.clone(), b).expect("sizes consistent")))
            .collect();
        let meta: HashMap<String, String> = [("format".to_string(), FORMAT.to_string())].into();
        let data =
            safetensors::serialize(views, Some(meta)).map_err(|e| RlError::policy(dir, format!("serialize: {e}")))?;
        let wpath = dir.join(WEIGHTS_FILE);
        std::fs::write(&wpath, data).map_err(|e| RlError::io(&wpath, e))?;
        let (space, mapping) = match &self.net.dist {
            ActionDist::Categorical { n } => (
                json!({"type": "discrete", "n": n}),
                json!({"kind": "categorical", "deterministic": "argmax(action_net(h))", "torque_of_action": self.task.acrobot.avail_torque}),
            ),
            ActionDist::DiagGaussian { low, high } => (
                json!({"type": "box", "low": low, "high": high, "shape": [low.len()]}),
                json!({"kind": "diag_gaussian", "deterministic": "clip(action_net(h), low, high)", "torque": "the clipped action in N·m", "log_std": self.net.log_std()}),
            ),
        };
        let tensors: serde_json::Map<String, Value> = bytes.iter().map(|(n, _, s)| (n.clone(), json!(s))).collect();
        let side = json!({
            "format": FORMAT,
            "weights": WEIGHTS_FILE,
            "dtype": "float32",
            "obs_dim": self.net.obs_dim,
            "observation": observation_doc(&self.task),
            "observation_history": self.task.observation_history.map(|k| json!({
                "k": k,
                "layout": "[o_t, o_(t-1), ..., o_(t-k+1), u_(t-1), u_(t-2), ..., u_(t-k)]: the k last 6-vector observations, newest first, then the k torques commanded before each of them (N·m, the clipped action; u_(t-1) led to o_t)",
                "reset": "at the first step every observation slot holds o_0 and every torque slot 0",
                "numpy": "obs = np.concatenate([o for o in reversed(last_k_obs)] + [np.array(list(reversed(last_k_u)), np.float32)]) then the recipe below"
            })),
            "disturbances": self.task.randomization.as_ref().map(|_| match self.task.estimator {
                None => json!({
                    "delay": "trained with the measurement delay drawn per episode from task.randomization.delay_s (the observation is the delayed, noisy measurement); nothing to do at run time but feed the measured state",
                    "randomization": "task.randomization: per-episode plant factors and disturbances (see acrobot_rl::randomize)"
                }),
                Some(_) => json!({
                    "delay": "trained with the measurement delay drawn per episode from task.randomization.delay_s",
                    "estimator": "the observation is the state estimate of acrobot_control::estimator (settings task.estimator, on the nominal task.acrobot.params, period task.acrobot.dt) from the delayed, noisy measurement and the torques commanded: run the policy behind that estimator",
                    "randomization": "task.randomization: per-episode plant factors and disturbances (see acrobot_rl::randomize)"
                }),
            }),
            "architecture": {"policy": "ActorCriticPolicy (MlpPolicy)", "pi": self.net.pi_arch, "vf": self.net.vf_arch, "activation": "tanh", "layer": "y = W x + b, W [out, in]"},
            "activation": "tanh",
            "distribution": self.net.dist,
            "action_space": space,
            "action_mapping": mapping,
            "obs_normalization": self.obs_norm,
            "task": self.task,
            "training": training,
            "tensors": tensors,
            "numpy": "o=clip((obs-mean)/sqrt(var+epsilon),-clip_obs,clip_obs); h=tanh(W0@o+b0); h=tanh(W2@h+b2); z=action_net.weight@h+action_net.bias; discrete: argmax(z); box: clip(z, low, high)",
        });
        let spath = dir.join(SIDECAR_FILE);
        std::fs::write(&spath, serde_json::to_string_pretty(&side).expect("json"))
            .map_err(|e| RlError::io(&spath, e))?;
        Ok(())
    }

    /// Load a policy directory (or a `.safetensors` / `.json` path inside one), checking
    /// the sidecar against the weights and against the task's env.
    pub fn load(path: &Path) -> Result<(Self, TrainingInfo), RlError> {
        let dir: PathBuf = if path.is_dir() || path.extension().is_none() {
            path.to_path_buf()
        } else {
            path.parent().map(Path::to_path_buf).unwrap_or_default()
        };
        let spath = dir.join(SIDECAR_FILE);
        let wpath = dir.join(WEIGHTS_FILE);
        let side_text = std::fs::read_to_string(&spath)
            .map_err(|e| RlError::policy(&spath, format!("cannot read sidecar: {e}")))?;
        let side: Value = serde_json::from_str(&side_text)
            .map_err(|e| RlError::policy(&spath, format!("sidecar is not valid JSON: {e}")))?;
        if side.get("format").and_then(Value::as_str) != Some(FORMAT) {
            return Err(RlError::policy(
                &spath,
                format!("unknown format {:?} (expected {FORMAT})", side.get("format")),
            ));
        }
        let act = side.get("activation").and_then(Value::as_str).unwrap_or("");
        if act != "tanh" {
            return Err(RlError::policy(&spath, format!("unknown activation `{act}` (only tanh is supported)")));
        }
        let field = |k: &str| side.get(k).ok_or_else(|| RlError::policy(&spath, format!("sidecar lacks `{k}`")));
        let obs_dim =
            field("obs_dim")?.as_u64().ok_or_else(|| RlError::policy(&spath, "obs_dim is not an integer"))? as usize;
        let arch = field("architecture")?;
        let dims = |k: &str| -> Result<Vec<usize>, RlError> {
            serde_json::from_value(arch.get(k).cloned().unwrap_or(Value::Null))
                .map_err(|e| RlError::policy(&spath, format!("architecture.{k}: {e}")))
        };
        let (pi, vf) = (dims("pi")?, dims("vf")?);
        let dist: ActionDist = serde_json::from_value(field("distribution")?.clone())
            .map_err(|e| RlError::policy(&spath, format!("distribution: {e}")))?;
        let task: TaskConfig = serde_json::from_value(field("task")?.clone())
            .map_err(|e| RlError::policy(&spath, format!("task: {e}")))?;
        let obs_norm: Option<ObsNorm> =
            serde_json::from_value(side.get("obs_normalization").cloned().unwrap_or(Value::Null))
                .map_err(|e| RlError::policy(&spath, format!("obs_normalization: {e}")))?;
        let training: TrainingInfo =
            serde_json::from_value(side.get("training").cloned().unwrap_or(Value::Null)).unwrap_or_default();
        // the task's env must agree with the network
        let env = task.build_for_shapes().map_err(|e| RlError::policy(&spath, format!("task does not build: {e}")))?;
        if env.obs_dim() != obs_dim {
            return Err(RlError::policy(
                &spath,
                format!("policy observation size {obs_dim} does not match the task's env ({})", env.obs_dim()),
            ));
        }
        if ActionDist::for_space(&env.action_space()) != dist {
            return Err(RlError::policy(
                &spath,
                format!("policy action space {dist:?} does not match the task's {:?}", env.action_space()),
            ));
        }
        if let Some(n) = &obs_norm {
            if n.mean.len() != obs_dim
                || n.var.len() != obs_dim
                || n.var.iter().any(|v| !(v.is_finite() && *v >= 0.0))
                || n.mean.iter().any(|v| !v.is_finite())
            {
                return Err(RlError::policy(
                    &spath,
                    format!("obs_normalization must have {obs_dim} finite means and non-negative variances"),
                ));
            }
        }
        let mut net =
            ActorCritic::<f32>::layout(obs_dim, &pi, &vf, dist).map_err(|e| RlError::policy(&spath, e.to_string()))?;
        let bytes = std::fs::read(&wpath).map_err(|e| RlError::policy(&wpath, format!("cannot read weights: {e}")))?;
        let st = SafeTensors::deserialize(&bytes)
            .map_err(|e| RlError::policy(&wpath, format!("corrupt safetensors: {e}")))?;
        let fill = |name: &str, shape: &[usize], off: usize, p: &mut Vec<f32>| -> Result<(), RlError> {
            let t = st.tensor(name).map_err(|_| RlError::policy(&wpath, format!("missing tensor `{name}`")))?;
            if t.dtype() != Dtype::F32 {
                return Err(RlError::policy(&wpath, format!("tensor `{name}` is {:?}, expected F32", t.dtype())));
            }
            if t.shape() != shape {
                return Err(RlError::policy(
                    &wpath,
                    format!("tensor `{name}` has shape {:?}, sidecar implies {shape:?}", t.shape()),
                ));
            }
            for (i, c) in t.data().chunks_exact(4).enumerate() {
                let v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                if !v.is_finite() {
                    return Err(RlError::policy(&wpath, format!("tensor `{name}` has a non-finite value")));
                }
                p[off + i] = v;
            }
            Ok(())
        };
        let mut params = std::mem::take(&mut net.params);
        for (name, l, is_w) in tensor_names(&net) {
            if is_w {
                fill(&name, &[l.out_dim, l.in_dim], l.w_off, &mut params)?;
            } else {
                fill(&name, &[l.out_dim], l.b_off, &mut params)?;
            }
        }
        if let Some(o) = net.log_std_off {
            fill("log_std", &[net.dist.head_dim()], o, &mut params)?;
        }
        net.params = params;
        Ok((Self { net, obs_norm, task }, training))
    }
}

/// The sidecar's `observation` text for a task.
fn observation_doc(task: &TaskConfig) -> String {
    let one = "float32 [cos th1, sin th1, cos th2, sin th2, dth1, dth2] (Gymnasium Acrobot-v1)";
    match task.observation_history {
        None => one.into(),
        Some(k) => format!("float32, {} values: the last {k} observations {one}, newest first, then the {k} torques before them (see observation_history)", 7 * k),
    }
}

/// One recorded episode.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Episode {
    pub seed: u64,
    pub reward: f64,
    pub length: usize,
    pub success: bool,
    pub t: Vec<f64>,
    /// States, starting with the reset state (len = length + 1).
    pub states: Vec<[f64; 4]>,
    /// Torque applied during each step (len = length).
    pub torques: Vec<f64>,
    pub rewards: Vec<f64>,
}

/// Builds the env stack a policy is run in (its task; with a capture judge when the task
/// needs one — the caller makes it, see `hybrid_rl::judge_factory`).
pub type EnvMaker<'a> = &'a (dyn Fn() -> Result<Box<dyn Env>, RlError> + Sync);

/// Run one episode of `policy` in its task, env reset with `seed` (or from `start`).
pub fn run_episode(
    policy: &Policy,
    seed: u64,
    start: Option<[f64; 4]>,
    deterministic: bool,
    record: bool,
) -> Result<Episode, RlError> {
    run_episode_in(policy, &|| policy.task.build(), seed, start, deterministic, record)
}

/// [`run_episode`] in the env `make_env` builds.
pub fn run_episode_in(
    policy: &Policy,
    make_env: EnvMaker,
    seed: u64,
    start: Option<[f64; 4]>,
    deterministic: bool,
    record: bool,
) -> Result<Episode, RlError> {
    let mut env = make_env()?;
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x5eed);
    let opts = ResetOptions { state: start, ..Default::default() };
    let (mut obs, info) = env.reset(Some(seed), &opts)?;
    let mut ep = Episode { seed, ..Default::default() };
    if record {
        ep.t.push(0.0);
        ep.states.push(info.state);
    }
    let dt = policy.task.acrobot.dt;
    let mut scratch = ActScratch::default();
    loop {
        let a = policy.act_in(&obs, deterministic, &mut rng, &mut scratch)?;
        let t = env.step_into(a, &mut obs)?;
        ep.reward += t.reward;
        ep.length += 1;
        if record {
            ep.t.push(ep.length as f64 * dt);
            ep.states.push(t.info.state);
            ep.torques.push(t.info.torque);
            ep.rewards.push(t.reward);
        }
        if t.terminated || t.truncated {
            ep.success = t.info.success;
            break;
        }
        if policy.task.max_episode_steps.is_none() && ep.length >= 100_000 {
            break;
        }
    }
    Ok(ep)
}

/// `evaluate_policy`: `episodes` episodes, episode i reset with seed `seed + i`, in parallel.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalResult {
    pub mean_reward: f64,
    pub std_reward: f64,
    pub success_rate: f64,
    pub mean_length: f64,
    pub episodes: usize,
    pub rewards: Vec<f64>,
    pub lengths: Vec<usize>,
}

pub fn evaluate(policy: &Policy, episodes: usize, seed: u64, deterministic: bool) -> Result<EvalResult, RlError> {
    evaluate_in(policy, &|| policy.task.build(), episodes, seed, deterministic)
}

/// [`evaluate`] in the env `make_env` builds.
pub fn evaluate_in(
    policy: &Policy,
    make_env: EnvMaker,
    episodes: usize,
    seed: u64,
    deterministic: bool,
) -> Result<EvalResult, RlError> {
    if episodes == 0 {
        return Err(RlError::InvalidConfig("episodes must be > 0".into()));
    }
    let eps: Vec<Episode> = (0..episodes as u64)
        .into_par_iter()
        .map(|i| run_episode_in(policy, make_env, seed + i, None, deterministic, false))
        .collect::<Result<_, _>>()?;
    let n = eps.len() as f64;
    let rewards: Vec<f64> = eps.iter().map(|e| e.reward).collect();
    let mean = rewards.iter().sum::<f64>() / n;
    let std = (rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    Ok(EvalResult {
        mean_reward: mean,
        std_reward: std,
        success_rate: eps.iter().filter(|e| e.success).count() as f64 / n,
        mean_length: eps.iter().map(|e| e.length as f64).sum::<f64>() / n,
        episodes,
        lengths: eps.iter().map(|e| e.length).collect(),
        rewards,
    })
}

/// A policy as an [`acrobot_sim::Controller`]: state → the task's observation (incl.
/// normalization) → deterministic action → torque. The mode string is the caller's
/// (e.g. `"swingup"`, `"stabilize"`).
///
/// A policy with an observation history (`task.observation_history = k`) is fed the stack of
/// its last k observations and torques ([`HistoryStack`]); the stack starts afresh (every slot
/// the current observation, torques 0) on [`Controller::reset`], on the first call, and when
/// the calls are not consecutive periods (t does not advance by about one period — e.g. a
/// hybrid handing control back to this mode later).
pub struct PolicyController {
    policy: Policy,
    mode: Mode,
    name: String,
    rng: Pcg64,
    obs: Vec<f32>,
    stacked: Vec<f32>,
    history: Option<HistoryStack>,
    last: Option<(f64, f32)>,
    scratch: ActScratch,
}

impl PolicyController {
    pub fn new(policy: Policy, mode: Mode) -> Self {
        let name = format!("rl:{}", policy.task.name);
        let history = policy.task.observation_history.and_then(|k| HistoryStack::new(k, 6).ok());
        let stacked = vec![0.0; history.as_ref().map_or(6, HistoryStack::dim)];
        Self {
            policy,
            mode,
            name,
            rng: Pcg64::seed_from_u64(0),
            obs: vec![0.0; 6],
            stacked,
            history,
            last: None,
            scratch: ActScratch::default(),
        }
    }
    pub fn load(path: &Path, mode: Mode) -> Result<Self, RlError> {
        Ok(Self::new(Policy::load(path)?.0, mode))
    }
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
    /// The torque for a state (typed error on bad input); successive calls are successive
    /// periods for a history policy.
    pub fn torque(&mut self, x: &State) -> Result<f64, RlError> {
        let t = self.last.map_or(0.0, |(t, _)| t + self.policy.task.acrobot.dt);
        self.torque_at(t, x)
    }
    /// The torque for the state measured at time t.
    pub fn torque_at(&mut self, t: f64, x: &State) -> Result<f64, RlError> {
        if x.iter().any(|v| !v.is_finite()) {
            return Err(RlError::InvalidInput("state is not finite".into()));
        }
        acrobot::observation(&[x[0], x[1], x[2], x[3]], &mut self.obs);
        let dt = self.policy.task.acrobot.dt;
        if let Some(h) = self.history.as_mut() {
            match self.last {
                Some((t0, u)) if (t - t0 - dt).abs() < 0.5 * dt => h.push(u, &self.obs),
                _ => h.reset(&self.obs),
            }
            h.write(&mut self.stacked);
        } else {
            self.stacked.copy_from_slice(&self.obs);
        }
        let a = self.policy.act_in(&self.stacked, true, &mut self.rng, &mut self.scratch)?;
        let u = self.policy.torque(a);
        self.last = Some((t, u as f32));
        Ok(u)
    }
}

impl Controller for PolicyController {
    fn control(&mut self, t: f64, x: &State) -> Control {
        let t0 = std::time::Instant::now();
        match self.torque_at(t, x) {
            Ok(u) => Control::new(u, self.mode).with_status(SolverStatus::NotApplicable, t0.elapsed().as_secs_f64()),
            Err(_) => Control::new(0.0, self.mode).with_status(SolverStatus::InvalidInput, 0.0),
        }
    }
    fn name(&self) -> &str {
        &self.name
    }
    fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sidecar_keeps_the_warm_start_lineage() {
        let p = crate::Ppo::new(
            crate::PpoConfig { n_envs: 1, n_steps: 8, batch_size: 8, normalize: true, ..Default::default() },
            TaskConfig::preset("continuous").expect("preset"),
        )
        .expect("learner")
        .to_policy();
        let parent = TrainingInfo {
            command: "acrobot rl train --task continuous".into(),
            seed: 1,
            timesteps: 1000,
            ..Default::default()
        };
        let info = TrainingInfo {
            command: "acrobot rl train --init-policy /tmp/x".into(),
            seed: 2,
            timesteps: 500,
            init_policy: Some(InitPolicy { dir: "/tmp/x".into(), training: Box::new(parent) }),
            ..Default::default()
        };
        let dir = std::env::temp_dir().join(format!("acrobot_rl_lineage_{}", std::process::id()));
        p.save(&dir, &info).expect("save");
        let (q, back) = Policy::load(&dir).expect("load");
        assert_eq!(back, info);
        assert_eq!(q.net.params, p.net.params);
        // a sidecar without the field (written before the flag existed) still loads
        let mut side: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(SIDECAR_FILE)).expect("read")).expect("json");
        side["training"].as_object_mut().expect("training").remove("init_policy");
        std::fs::write(dir.join(SIDECAR_FILE), side.to_string()).expect("write");
        let (_, plain) = Policy::load(&dir).expect("load");
        assert_eq!(plain.init_policy, None);
        assert_eq!(plain.command, info.command);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
