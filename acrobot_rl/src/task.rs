//! Tasks: a serializable description of an env stack, built in Gymnasium's order
//! `Reward(ContinuousAction(TimeLimit(Acrobot)))` (as `gym.make(...)` then the course's
//! wrappers). Every task of the course (and the balancing / swing-up variants of later
//! work: other plant, dt, start distribution, horizon) is a [`TaskConfig`] value, not code.

use serde::{Deserialize, Serialize};

use crate::acrobot::{AcrobotConfig, AcrobotEnv, StartDistribution};
use std::f64::consts::PI;

use acrobot_sim::metrics::UprightRegion;

use crate::course_task::{
    course_acrobot, hanging_box, region_box, BalanceReward, CaptureJudge, CourseSwingUpReward, CourseTask,
    CourseWrapper, Judging, Objective, BALANCE, COURSE_EPISODE_STEPS, COURSE_TASKS, COURSE_U_MAX, SWINGUP_COURSE,
    SWINGUP_EPISODE_STEPS, SWINGUP_HELD,
};
use crate::env::Env;
use crate::error::RlError;
use crate::randomize::{Curriculum, Randomization, RandomizedAcrobot};
use crate::wrappers::{
    ContinuousAction, ObsHistory, OcpReward, OcpRewardConfig, SwingUpReward, SwingUpRewardConfig, TimeLimit,
};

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
    pub course: Option<CourseTask>,
    /// Domain randomization (issue 14): the base env becomes [`RandomizedAcrobot`] on the
    /// course plant, with per-episode plant parameters, sensor and actuator disturbances.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub randomization: Option<Randomization>,
    /// Observation history k ≥ 1: the policy sees the last k observations and the k torques
    /// before them ([`crate::wrappers::HistoryStack`]); `None`: the plain observation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observation_history: Option<usize>,
    /// The policy observes the study's state estimate (on the nominal model) instead of the raw
    /// measurement, as the `rl-dr` design deploys it ([`RandomizedAcrobot::with_estimator`]; the
    /// estimator's period and torque limit are the env's). Needs `randomization`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<acrobot_control::estimator::EstimatorSettings>,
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
            randomization: None,
            observation_history: None,
            estimator: None,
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
    "balance-dr",
    "swingup-dr",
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
            n if n.ends_with(".json") => load_task_file(std::path::Path::new(n)),
            BALANCE_DR | SWINGUP_DR => dr_preset(name),
            n if COURSE_TASKS.contains(&n) => {
                course_preset(n).ok_or_else(|| RlError::UnknownTask(n.into(), TASKS.join(", ")))
            }
            other => Err(RlError::UnknownTask(other.into(), TASKS.join(", "))),
        }
    }

    pub fn validate(&self) -> Result<(), RlError> {
        self.acrobot.validate()?;
        if self.observation_history == Some(0) {
            return Err(RlError::InvalidConfig("observation_history must be >= 1 (1 = the last observation)".into()));
        }
        if let Some(r) = &self.randomization {
            r.validate()?;
            if self.torque_limit.is_none() {
                return Err(RlError::InvalidConfig(
                    "randomization needs a continuous torque action (torque_limit)".into(),
                ));
            }
        }
        if self.estimator.is_some() && self.randomization.is_none() {
            return Err(RlError::InvalidConfig(
                "estimator needs randomization (the nominal env has no measurement to estimate from)".into(),
            ));
        }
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

    /// True when the task's captures are judged by a balancing policy
    /// (`course.objective.capture_policy`): build it with [`TaskConfig::build_judged`].
    pub fn needs_judge(&self) -> bool {
        self.course.as_ref().is_some_and(|c| c.capture_policy().is_some())
    }

    /// Build the env stack (an error naming `course.objective.capture_policy` when the task
    /// needs a capture judge).
    pub fn build(&self) -> Result<Box<dyn Env>, RlError> {
        self.build_with(Judging::Required)
    }

    /// Build the env stack with the capture judge the caller made (ignored when the task
    /// has no `capture_policy`).
    pub fn build_judged(&self, judge: Box<dyn CaptureJudge>) -> Result<Box<dyn Env>, RlError> {
        self.build_with(Judging::With(judge))
    }

    /// Build the env stack for its spaces only (observation size, action space): captures
    /// are not judged. Used to check a policy file against its task.
    pub fn build_for_shapes(&self) -> Result<Box<dyn Env>, RlError> {
        self.build_with(Judging::ShapesOnly)
    }

    /// Build the env stack; `judging` as [`CourseWrapper::new`] takes it.
    pub fn build_with(&self, judging: Judging) -> Result<Box<dyn Env>, RlError> {
        self.validate()?;
        let base: Box<dyn Env> = match &self.randomization {
            Some(r) => {
                let env = RandomizedAcrobot::new(self.acrobot.clone(), r.clone())?;
                Box::new(match &self.estimator {
                    Some(e) => env.with_estimator(*e)?,
                    None => env,
                })
            }
            None => Box::new(AcrobotEnv::new(self.acrobot.clone())?),
        };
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
        let coursed: Box<dyn Env> = match &self.course {
            Some(c) => Box::new(CourseWrapper::new(rewarded, c.clone(), self.acrobot.params, judging)?),
            None => rewarded,
        };
        Ok(match self.observation_history {
            Some(k) => Box::new(ObsHistory::new(coursed, k)?),
            None => coursed,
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

/// The course tasks by name: `balance`, `swingup-course`.
pub fn course_preset(name: &str) -> Option<TaskConfig> {
    let base = |n: &str, course: CourseTask, center: [f64; 4]| TaskConfig {
        name: n.into(),
        acrobot: course_acrobot(StartDistribution::Box { center, half_width: [0.0; 4] }),
        max_episode_steps: Some(COURSE_EPISODE_STEPS),
        torque_limit: Some(COURSE_U_MAX),
        reward: RewardConfig::Gym,
        course: Some(course),
        randomization: None,
        observation_history: None,
        estimator: None,
    };
    match name {
        BALANCE => Some(base(
            name,
            CourseTask {
                objective: Objective::Balance(BalanceReward::default()),
                starts: vec![region_box(0.4, 0.1), region_box(0.3, 0.25), region_box(0.3, 0.5)],
            },
            [PI, 0.0, 0.0, 0.0],
        )),
        SWINGUP_COURSE => {
            // Capture = the course region (the switcher's outer gate); the episode ends there
            // with the bonus. Starts: hanging down with small perturbations (the task).
            let reward = CourseSwingUpReward {
                capture: UprightRegion::default(),
                capture_bonus: 100.0,
                terminate_on_capture: true,
                ..Default::default()
            };
            let mut t = base(
                name,
                CourseTask { objective: Objective::SwingUp(reward), starts: vec![hanging_box(1.0)] },
                [0.0; 4],
            );
            t.max_episode_steps = Some(SWINGUP_EPISODE_STEPS);
            Some(t)
        }
        SWINGUP_HELD => {
            // swingup-course, but a capture pays the full bonus only when the shipped
            // balancing policy (policies/balance) holds the state; otherwise 20.
            let mut t = course_preset(SWINGUP_COURSE)?;
            t.name = name.into();
            if let Some(CourseTask { objective: Objective::SwingUp(r), .. }) = t.course.as_mut() {
                r.capture_policy = Some("policies/balance".into());
                r.uncaught_bonus = 20.0;
            }
            Some(t)
        }
        _ => None,
    }
}

/// A task from a JSON file (a serialized [`TaskConfig`], e.g. `policies/balance/task.json`
/// with the recorded swing-up arrival states in its start mixture); validated.
pub fn load_task_file(path: &std::path::Path) -> Result<TaskConfig, RlError> {
    let text = std::fs::read_to_string(path).map_err(|e| RlError::io(path, e))?;
    let t: TaskConfig = serde_json::from_str(&text)
        .map_err(|e| RlError::InvalidConfig(format!("task file {}: {e}", path.display())))?;
    t.validate()?;
    Ok(t)
}

/// The domain-randomized balancing task (issue 14).
pub const BALANCE_DR: &str = "balance-dr";
/// The domain-randomized `swingup-held` task (issue 14).
pub const SWINGUP_DR: &str = "swingup-dr";

/// The randomization of the `*-dr` presets: the protocol's ranges, each dimension drawn in
/// 30 % of the episodes (so most episodes move a few things at once, some none), the ranges
/// growing from 30 % to full over each env's first 1 000 episodes.
pub fn dr_randomization() -> Randomization {
    Randomization {
        p_active: 0.3,
        curriculum: Some(Curriculum { start_scale: 0.3, episodes: 1000 }),
        ..Randomization::default()
    }
}

/// `balance-dr` and `swingup-dr`: `balance` and `swingup-held` with [`dr_randomization`]
/// (plain 6-vector observation, so the shipped nominal policies can be fine-tuned from).
fn dr_preset(name: &str) -> Result<TaskConfig, RlError> {
    let base = if name == BALANCE_DR { BALANCE } else { SWINGUP_HELD };
    let mut t = course_preset(base).ok_or_else(|| RlError::UnknownTask(name.into(), TASKS.join(", ")))?;
    t.name = name.into();
    t.randomization = Some(dr_randomization());
    Ok(t)
}
