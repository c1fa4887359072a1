//! Reinforcement learning for the Acrobot.
//!
//! Layers, each importing only from the ones before it (no cycle):
//!
//! 1. **env** — [`env`]: the Gymnasium-style [`Env`] trait, spaces, actions; [`acrobot`]:
//!    Gymnasium's `Acrobot-v1`, ported operation for operation ([`seeding`]: numpy's
//!    SeedSequence + PCG64, so `reset(seed)` matches Gymnasium); [`randomize`]: the
//!    domain-randomized course plant (per-episode plant parameters, noise, actuator response,
//!    delay over the robustness protocol's ranges).
//! 2. **wrappers / task** — [`wrappers`]: TimeLimit, the course's continuous-action, OCP-reward
//!    and swing-up wrappers, the observation history; [`course_task`]: the course-plant balance
//!    and swing-up objectives, whose capture judge ([`course_task::CaptureJudge`]) is handed in
//!    by the caller; [`task`]: env stacks as configuration ([`TaskConfig`], presets, task files).
//! 3. **policy** — [`nn`] (hand-written batched MLP), [`policy`]: SB3's actor-critic, the
//!    runnable [`Policy`] and observation normalization.
//! 4. **policy files** — [`policy_file`]: safetensors + JSON sidecar, evaluation,
//!    [`PolicyController`].
//! 5. **PPO** — [`vec_env`] (SB3 VecEnv auto-reset, Monitor statistics, VecNormalize), [`ppo`].
//! 6. **hybrid** — [`hybrid_rl`]: the RL hybrid, and the policy-backed capture judge
//!    ([`hybrid_rl::PolicyJudge`], [`hybrid_rl::judge_factory`]) for tasks that need one.

// Index loops are the clearer form for the small fixed-size numeric kernels here.
#![allow(clippy::needless_range_loop)]

pub mod acrobot;
pub mod course_task;
pub mod env;
pub mod error;
pub mod hybrid_rl;
pub mod nn;
pub mod policy;
pub mod policy_file;
pub mod ppo;
pub mod randomize;
pub mod seeding;
pub mod task;
pub mod vec_env;
pub mod wrappers;

pub use acrobot::{AcrobotConfig, AcrobotEnv, StartDistribution};
pub use env::{Action, Env, Info, ResetOptions, Space, Transition};
pub use error::RlError;
pub use policy::Policy;
pub use policy_file::{evaluate, run_episode, Episode, EvalResult, PolicyController, TrainingInfo};
pub use ppo::{LogRow, Ppo, PpoConfig};
pub use task::{RewardConfig, TaskConfig};
pub use vec_env::{VecEnv, VecNormalize};
