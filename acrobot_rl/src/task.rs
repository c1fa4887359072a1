//! Tasks: a serializable description of an env stack, built in Gymnasium's order
//! `Reward(ContinuousAction(TimeLimit(Acrobot)))` (as `gym.make(...)` then the course's
//! wrappers). Every task of the course (and the balancing / swing-up variants of later
//! work: other plant, dt, start distribution, horizon) is a [`TaskConfig`] value, not code.

use serde::{Deserialize, Serialize};

use crate::acrobot::{AcrobotConfig, AcrobotEnv, StartDistribution};
use crate::env::Env;
use crate::error::RlError;
use crate::wrappers::{ContinuousAction, OcpReward, OcpRewardConfig, SwingUpReward, SwingUpRewardConfig, TimeLimit};

/// Which reward wrapper sits on top.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RewardConfig {
    /// Acrobot-v1's own −1 / 0.
    Gym,
    Ocp(OcpRewardConfig),
    SwingUp(SwingUpRewardConfig),
}

/// A full env stack.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskConfig {
    /// Task name (for files and logs).
    pub name: String,
    pub acrobot: AcrobotConfig,
    /// Gymnasium `TimeLimit` (Acrobot-v1: 500). `None`: no truncation.
    pub max_episode_steps: Option<usize>,
    /// `ContinuousAcrobotActionWrapper(torque_limit)`; `None`: Acrobot-v1's 3 discrete actions.
    pub torque_limit: Option<f64>,
    pub reward: RewardConfig,
    /// Course-plant task layer (balance / swing-up, issue 8) on top of the stack.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub course: Option<crate::course_task::CourseTask>,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            name: "acrobot-v1".into(),
            acrobot: AcrobotConfig::default(),
            max_episode_steps: Some(500),
            torque_limit: None,
            reward: RewardConfig::Gym,
            course: None,
        }
    }
}

/// Names [`TaskConfig::preset`] knows.
pub const TASKS: &[&str] = &[
    "acrobot-v1",
    "continuous",
    "ocp",
    "ocp-1.5",
    "ocp-1.7",
    "ocp-1.85",
    "swingup",
    "swingup-notebook",
    "balance",
    "swingup-course",
    "swingup-held",
];

impl TaskConfig {
    /// Built-in tasks:
    /// * `acrobot-v1` — Gymnasium's env (Task 5.1).
    /// * `continuous` — Acrobot-v1 with the continuous ±5 N·m action (reward −1/0).
    /// * `ocp`, `ocp-1.5`, `ocp-1.7`, `ocp-1.85` — Task 5.2: continuous ±5, OCP reward with
    ///   Q_u = 0.1, height weight 5, bonus 200, success height 1.7 (or the suffix).
    /// * `swingup` — Task 5.3: continuous ±5, swing-up reward (notebook defaults), 500 steps,
    ///   ending at the success height 1.8 (or the time limit) as the notebook's text asks.
    /// * `swingup-notebook` — the notebook's code literally: its wrapper lets Acrobot-v1's own
    ///   termination at h > 1 through, so episodes end long before h ≥ 1.8 can be reached.
    pub fn preset(name: &str) -> Result<Self, RlError> {
        let continuous = |n: &str, reward| Self { name: n.into(), torque_limit: Some(5.0), reward, ..Self::default() };
        let ocp = |n: &str, h: f64| {
            continuous(
                n,
                RewardConfig::Ocp(OcpRewardConfig {
                    q_u: 0.1,
                    height_weight: 5.0,
                    terminal_bonus: 200.0,
                    success_height_threshold: h,
                    ..Default::default()
                }),
            )
        };
        match name {
            "acrobot-v1" | "Acrobot-v1" => Ok(Self::default()),
            "continuous" => Ok(continuous(name, RewardConfig::Gym)),
            "ocp" | "ocp-1.7" => Ok(ocp(name, 1.7)),
            "ocp-1.5" => Ok(ocp(name, 1.5)),
            "ocp-1.85" => Ok(ocp(name, 1.85)),
            "swingup" => Ok(continuous(
                name,
                RewardConfig::SwingUp(SwingUpRewardConfig { keep_base_termination: false, ..Default::default() }),
            )),
            "swingup-notebook" => Ok(continuous(name, RewardConfig::SwingUp(SwingUpRewardConfig::default()))),
            n if n.ends_with(".json") => crate::course_task::load_task_file(std::path::Path::new(n)),
            n if crate::course_task::COURSE_TASKS.contains(&n) => {
                crate::course_task::preset(n).ok_or_else(|| RlError::UnknownTask(n.into(), TASKS.join(", ")))
            }
            other => Err(RlError::UnknownTask(other.into(), TASKS.join(", "))),
        }
    }

    pub fn validate(&self) -> Result<(), RlError> {
        self.acrobot.validate()?;
        if self.max_episode_steps == Some(0) {
            return Err(RlError::InvalidConfig("max_episode_steps must be > 0".into()));
        }
        if let Some(c) = &self.course {
            c.validate()?;
        }
        match &self.reward {
            RewardConfig::Gym => Ok(()),
            RewardConfig::Ocp(c) => c.validate(),
            RewardConfig::SwingUp(c) => c.validate(),
        }
    }

    /// True when the action space is continuous.
    pub fn is_continuous(&self) -> bool {
        self.torque_limit.is_some()
    }

    /// Build the env stack.
    pub fn build(&self) -> Result<Box<dyn Env>, RlError> {
        self.validate()?;
        let base = AcrobotEnv::new(self.acrobot.clone())?;
        let limited: Box<dyn Env> = match self.max_episode_steps {
            Some(n) => Box::new(TimeLimit::new(base, n)?),
            None => Box::new(base),
        };
        let acted: Box<dyn Env> = match self.torque_limit {
            Some(l) => Box::new(ContinuousAction::new(limited, l)?),
            None => limited,
        };
        let rewarded: Box<dyn Env> = match &self.reward {
            RewardConfig::Gym => acted,
            RewardConfig::Ocp(c) => Box::new(OcpReward::new(acted, c.clone())?),
            RewardConfig::SwingUp(c) => Box::new(SwingUpReward::new(acted, c.clone())?),
        };
        Ok(match &self.course {
            Some(c) => Box::new(crate::course_task::CourseWrapper::new(rewarded, c.clone(), self.acrobot.params)?),
            None => rewarded,
        })
    }

    /// The nominal start for evaluation plots: the start distribution's centre.
    pub fn start_center(&self) -> [f64; 4] {
        match &self.acrobot.start {
            StartDistribution::Gym { low, high } => [(low + high) / 2.0; 4],
            StartDistribution::Box { center, .. } => *center,
        }
    }
}
