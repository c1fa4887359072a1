//! The Gymnasium-style environment interface.
//!
//! An [`Env`] has an observation space and an action space, `reset(seed, options) → (obs, info)`
//! and `step(action) → (obs, reward, terminated, truncated, info)`, exactly as Gymnasium 1.x.
//! For speed the required methods write the observation into a caller buffer
//! ([`Env::reset_into`], [`Env::step_into`]); [`Env::reset`] and [`Env::step`] are the
//! allocating Gymnasium-shaped conveniences.
//!
//! Actions are [`Action::Discrete`] (an index into the discrete space) or
//! [`Action::Continuous`] (one torque value: the Acrobot has one actuator). The base
//! Acrobot accepts `Continuous(u)` as "apply exactly u" — the course's AVAIL_TORQUE hack
//! made explicit, so the continuous-action wrapper can pass its clipped torque down.

use acrobot_sim::{AcrobotParams, State};
use serde::{Deserialize, Serialize};

use crate::error::RlError;

/// The plant and sensor/actuator disturbances of one episode of a domain-randomized base env
/// (`crate::randomize`), which the layers above can ask for ([`Env::episode`]): a capture judge
/// replays its balancer on exactly this episode's plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeDraw {
    pub params: AcrobotParams,
    /// σ of the velocity measurement noise [rad/s].
    pub velocity_noise: f64,
    /// σ of the torque noise [N·m].
    pub torque_noise: f64,
    /// Actuator response factor k_r (1 = ideal).
    pub torque_response: f64,
    /// Measurement delay [s].
    pub delay_s: f64,
}

/// A Gymnasium space (only the two kinds the Acrobot needs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Space {
    /// `Discrete(n)`: integers 0..n.
    Discrete { n: usize },
    /// `Box(low, high)` of float32, shape `[low.len()]`.
    Box { low: Vec<f64>, high: Vec<f64> },
}

impl Space {
    /// Number of scalars in a sample (n for Box; 1 for Discrete).
    pub fn dim(&self) -> usize {
        match self {
            Space::Discrete { .. } => 1,
            Space::Box { low, .. } => low.len(),
        }
    }
    /// True when `a` is a member of this space (Box membership allows any finite value
    /// inside the bounds).
    pub fn contains(&self, a: &Action) -> bool {
        match (self, a) {
            (Space::Discrete { n }, Action::Discrete(i)) => i < n,
            (Space::Box { low, high }, Action::Continuous(u)) => {
                low.len() == 1 && u.is_finite() && *u >= low[0] && *u <= high[0]
            }
            _ => false,
        }
    }
}

/// One action.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    Discrete(usize),
    Continuous(f64),
}

/// What Gymnasium returns in `info` for the Acrobot family, typed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Info {
    /// The plant state after the step (float64, as `env.unwrapped.state`).
    pub state: [f64; 4],
    /// The torque the plant integrated over the step [N·m].
    pub torque: f64,
    /// A wrapper's success condition held at this step (tip height above its threshold).
    pub success: bool,
}

impl Info {
    pub fn new(state: &State, torque: f64) -> Self {
        Self { state: [state[0], state[1], state[2], state[3]], torque, success: false }
    }
}

/// Result of one step (the observation went into the caller's buffer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub info: Info,
}

/// Gymnasium `reset(options=...)`: bounds for the uniform start draw, or an explicit state.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ResetOptions {
    /// Gymnasium's `options={"low": .., "high": ..}` (defaults to the env's own bounds).
    pub low: Option<f64>,
    pub high: Option<f64>,
    /// Start exactly here (float64, not rounded) instead of drawing.
    pub state: Option<[f64; 4]>,
}

impl ResetOptions {
    /// Reset to an explicit state.
    pub fn at(state: [f64; 4]) -> Self {
        Self { state: Some(state), ..Default::default() }
    }
}

/// The [`Env`] methods a wrapper passes to its inner env unchanged, written once: inside an
/// `impl Env for Wrapper`, `forward_env!(env: observation_space, state, last_torque);` forwards those
/// methods to the field `env`. A wrapper writes out only what it changes.
macro_rules! forward_env {
    ($field:ident: $($method:ident),+ $(,)?) => {
        $( $crate::env::forward_env!(@one $field $method); )+
    };
    (@one $field:ident observation_space) => {
        fn observation_space(&self) -> $crate::env::Space {
            self.$field.observation_space()
        }
    };
    (@one $field:ident action_space) => {
        fn action_space(&self) -> $crate::env::Space {
            self.$field.action_space()
        }
    };
    (@one $field:ident obs_dim) => {
        fn obs_dim(&self) -> usize {
            self.$field.obs_dim()
        }
    };
    (@one $field:ident reset_into) => {
        fn reset_into(
            &mut self,
            seed: Option<u64>,
            options: &$crate::env::ResetOptions,
            obs: &mut [f32],
        ) -> Result<$crate::env::Info, $crate::error::RlError> {
            self.$field.reset_into(seed, options, obs)
        }
    };
    (@one $field:ident state) => {
        fn state(&self) -> acrobot_sim::State {
            self.$field.state()
        }
    };
    (@one $field:ident last_torque) => {
        fn last_torque(&self) -> f64 {
            self.$field.last_torque()
        }
    };
    (@one $field:ident episode) => {
        fn episode(&self) -> Option<$crate::env::EpisodeDraw> {
            self.$field.episode()
        }
    };
}

pub(crate) use forward_env;

/// A Gymnasium-style environment.
pub trait Env: Send {
    fn observation_space(&self) -> Space;
    fn action_space(&self) -> Space;
    /// Length of the observation vector.
    fn obs_dim(&self) -> usize {
        self.observation_space().dim()
    }
    /// `reset(seed, options)`: a seed re-seeds the env's RNG (Gymnasium semantics: `None`
    /// continues the current stream). Writes the first observation into `obs`.
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info, RlError>;
    /// Advance one step; writes the next observation into `obs`.
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError>;
    /// The underlying plant state (`env.unwrapped.state`).
    fn state(&self) -> State;
    /// `env.unwrapped.last_u`: the torque set by the continuous-action wrapper (0 otherwise).
    fn last_torque(&self) -> f64;
    /// This episode's randomized plant and disturbances (None: the env's fixed nominal plant).
    fn episode(&self) -> Option<EpisodeDraw> {
        None
    }

    /// Gymnasium's `reset` → `(obs, info)`.
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(Vec<f32>, Info), RlError> {
        let mut obs = vec![0.0; self.obs_dim()];
        let info = self.reset_into(seed, options, &mut obs)?;
        Ok((obs, info))
    }
    /// Gymnasium's `step` → `(obs, reward, terminated, truncated, info)`.
    fn step(&mut self, action: Action) -> Result<(Vec<f32>, f64, bool, bool, Info), RlError> {
        let mut obs = vec![0.0; self.obs_dim()];
        let t = self.step_into(action, &mut obs)?;
        Ok((obs, t.reward, t.terminated, t.truncated, t.info))
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn observation_space(&self) -> Space {
        (**self).observation_space()
    }
    fn action_space(&self) -> Space {
        (**self).action_space()
    }
    fn obs_dim(&self) -> usize {
        (**self).obs_dim()
    }
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info, RlError> {
        (**self).reset_into(seed, options, obs)
    }
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        (**self).step_into(action, obs)
    }
    fn state(&self) -> State {
        (**self).state()
    }
    fn last_torque(&self) -> f64 {
        (**self).last_torque()
    }
    fn episode(&self) -> Option<EpisodeDraw> {
        (**self).episode()
    }
}
