//! Reinforcement learning for the Acrobot.
//!
//! * [`env`]: the Gymnasium-style [`Env`] trait, spaces, actions.
//! * [`acrobot`]: Gymnasium's `Acrobot-v1`, ported operation for operation; [`seeding`]:
//!   numpy's SeedSequence + PCG64, so `reset(seed)` matches Gymnasium.
//! * [`wrappers`]: TimeLimit and the course's continuous-action, OCP-reward and swing-up wrappers.
//! * [`task`]: env stacks as configuration ([`TaskConfig`], presets).
//! * [`vec_env`]: SB3 VecEnv auto-reset semantics, Monitor statistics, VecNormalize.
//! * [`nn`], [`policy`], [`ppo`]: hand-written batched MLP, SB3's actor-critic, PPO.
//! * [`policy_file`]: safetensors + JSON policy files, evaluation, [`PolicyController`].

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
pub mod seeding;
pub mod task;
pub mod vec_env;
pub mod wrappers;

pub use acrobot::{AcrobotConfig, AcrobotEnv, StartDistribution};
pub use env::{Action, Env, Info, ResetOptions, Space, Transition};
pub use error::RlError;
pub use policy_file::{evaluate, run_episode, Episode, EvalResult, Policy, PolicyController, TrainingInfo};
pub use ppo::{LogRow, Ppo, PpoConfig};
pub use task::{RewardConfig, TaskConfig};
pub use vec_env::{VecEnv, VecNormalize};
