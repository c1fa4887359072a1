//! Course-plant RL tasks for the RL hybrid (issue 8): a balancing task and a swing-up task
//! on the course plant (g = 9.81, [`AcrobotParams::course`]) at the same control period,
//! continuous torque ±5 N·m, observation Gymnasium's 6-vector
//! `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]` (what [`crate::PolicyController`] feeds).
//!
//! A [`CourseTask`] sits on top of the usual stack (`ContinuousAction(TimeLimit(Acrobot))`
//! with the base env's own termination disabled) and owns two concerns the course wrappers
//! do not have: the reward/termination of the objective and a mixture start distribution
//! (boxes and recorded states, e.g. where the swing-up policy actually arrives).
//!
//! With e = wrap(x − x*), x* = [π, 0, 0, 0]:
//!
//! * **balance** ([`BalanceReward`]):
//!   `r = b − (eᵀ diag(q) e + r_u u²)`, terminated (with `− fall_penalty`) when
//!   |e₁| > fall_th1 or |e₂| > fall_th2 — the survival bonus b makes staying up worth more
//!   than any cost inside the region, falling ends the stream of bonuses.
//! * **swing-up** ([`CourseSwingUpReward`]), every term ≤ 0 so that arriving early pays:
//!   `r = −w_h (2 − h)/4 − w_E |E(x) − E(x*)| / (2 E(x*)) − c u²`,
//!   h = −cos θ1 − cos(θ1 + θ2) the tip height, E the total energy
//!   ([`acrobot_sim::model::energy`], potential zero at the pivot), and when x enters the
//!   capture box (the balancer's basin: angles *and* low velocities) `+ capture_bonus`
//!   (every step inside, or once with termination when `terminate_on_capture`), plus an
//!   optional dense near-upright term `near_weight · exp(−Σ (e_i / near_scale_i)²)`.
//!
//! The base env integrates Gymnasium's single RK4 step over dt with `dsdt`, which equals
//! the course dynamics ([`acrobot_sim::model::dynamics`]) to 1e-12 (tested in
//! [`crate::acrobot`]); the in-process hybrid and basin runs use [`acrobot_sim::Plant`]
//! (RK4 with substeps), a difference of O(dt⁵) per step the policies see as noise.

use std::f64::consts::PI;

use acrobot_sim::metrics::{state_error, UprightRegion};
use acrobot_sim::{AcrobotParams, State};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::acrobot::{AcrobotConfig, StartDistribution};
use crate::env::{forward_env, Action, Env, EpisodeDraw, Info, ResetOptions, Transition};
use crate::error::RlError;

/// The balancing task's name.
pub const BALANCE: &str = "balance";
/// The course-plant swing-up task's name.
pub const SWINGUP_COURSE: &str = "swingup-course";
/// The course swing-up whose captures count only when the shipped balancer holds them.
pub const SWINGUP_HELD: &str = "swingup-held";
/// Names [`preset`] knows.
pub const COURSE_TASKS: &[&str] = &[BALANCE, SWINGUP_COURSE, SWINGUP_HELD];
/// Control period of both tasks [s].
pub const COURSE_DT: f64 = 0.05;
/// Actuator limit [N·m].
pub const COURSE_U_MAX: f64 = 5.0;
/// Episode length of the balance task (10 s at [`COURSE_DT`]).
pub const COURSE_EPISODE_STEPS: usize = 200;
/// Episode length of the swing-up task (15 s).
pub const SWINGUP_EPISODE_STEPS: usize = 300;

/// One component of the start mixture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StartComponent {
    /// `center + uniform(−half_width, half_width)` per component.
    Box { weight: f64, center: [f64; 4], half_width: [f64; 4] },
    /// A uniformly chosen recorded state + `uniform(−noise, noise)` per component.
    States { weight: f64, states: Vec<[f64; 4]>, noise: [f64; 4] },
}

impl StartComponent {
    /// The mixture weight.
    pub fn weight(&self) -> f64 {
        match self {
            StartComponent::Box { weight, .. } | StartComponent::States { weight, .. } => *weight,
        }
    }
    fn validate(&self) -> Result<(), RlError> {
        let bad = |m: &str| Err(RlError::InvalidConfig(format!("start component: {m}")));
        let w = self.weight();
        if !(w.is_finite() && w >= 0.0) {
            return bad("weight must be finite and >= 0");
        }
        match self {
            StartComponent::Box { center, half_width, .. } => {
                if center.iter().chain(half_width).any(|v| !v.is_finite()) || half_width.iter().any(|h| *h < 0.0) {
                    return bad("box must be finite with non-negative half widths");
                }
            }
            StartComponent::States { states, noise, .. } => {
                if states.is_empty() {
                    return bad("states list is empty");
                }
                if states.iter().flatten().chain(noise).any(|v| !v.is_finite()) || noise.iter().any(|h| *h < 0.0) {
                    return bad("states and noise must be finite, noise >= 0");
                }
            }
        }
        Ok(())
    }
    fn sample(&self, rng: &mut Pcg64) -> [f64; 4] {
        let jitter = |rng: &mut Pcg64, h: f64| if h > 0.0 { rng.gen_range(-h..h) } else { 0.0 };
        match self {
            StartComponent::Box { center, half_width, .. } => {
                let mut s = *center;
                for i in 0..4 {
                    s[i] += jitter(rng, half_width[i]);
                }
                s
            }
            StartComponent::States { states, noise, .. } => {
                let mut s = states[rng.gen_range(0..states.len())];
                for i in 0..4 {
                    s[i] += jitter(rng, noise[i]);
                }
                s
            }
        }
    }
}

/// Balancing reward settings (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BalanceReward {
    /// diag(Q) on the wrapped error e = wrap(x − x*).
    pub q: [f64; 4],
    /// R on u².
    pub r_u: f64,
    pub survival_bonus: f64,
    /// Fallen when |e₁| > fall_th1 or |e₂| > fall_th2 [rad].
    pub fall_th1: f64,
    pub fall_th2: f64,
    pub fall_penalty: f64,
}

impl Default for BalanceReward {
    fn default() -> Self {
        Self {
            q: [1.0, 1.0, 0.1, 0.1],
            r_u: 0.01,
            survival_bonus: 1.0,
            fall_th1: 1.0,
            fall_th2: 2.0,
            fall_penalty: 10.0,
        }
    }
}

/// Course swing-up reward settings (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CourseSwingUpReward {
    pub height_weight: f64,
    pub energy_weight: f64,
    pub control_cost: f64,
    /// The capture box around x* (angles and velocities) that ends the episode with the bonus.
    pub capture: UprightRegion,
    pub capture_bonus: f64,
    /// End the episode on capture (bonus once); otherwise the bonus is paid every step
    /// spent in the capture box, so the policy learns to arrive *and* hover there.
    pub terminate_on_capture: bool,
    /// Dense near-upright term `near_weight · exp(−Σ (e_i / near_scale_i)²)`.
    pub near_weight: f64,
    pub near_scale: [f64; 4],
    /// The switcher's inner condition V(x) = eᵀ S e ≤ v_level as part of the capture set
    /// (S row-major). When set, the near term is `near_weight · (exp(−V / (4 v_level)) − 1)`
    /// (≤ 0, so a terminating episode still pays for arriving early).
    #[serde(default)]
    pub v_matrix: Option<[[f64; 4]; 4]>,
    #[serde(default)]
    pub v_level: f64,
    /// A balancing policy directory: a capture only counts (full `capture_bonus`) when that
    /// policy, started from the state, keeps it inside the course region for 5 s and ends
    /// within 0.05 of upright (±5 N·m, the plant with 10 RK4 substeps); entering the capture
    /// box otherwise ends the episode with
    /// `uncaught_bonus` — the swing-up is trained to deliver states the balancer can hold.
    #[serde(default)]
    pub capture_policy: Option<String>,
    #[serde(default)]
    pub uncaught_bonus: f64,
    /// Judge every capture on **this episode's** plant and disturbances (a randomized task's
    /// draw, [`Env::episode`]) instead of the nominal plant: the balancer then runs as `rl-dr`
    /// deploys it, behind the study's state estimator, with the episode's delay, noise and
    /// actuator response, and must keep the state in the course region for 5 s and end inside
    /// the study's final tolerance. The swing-up is trained to deliver states that the
    /// balancer holds on the plant it is actually swinging. Needs `capture_policy`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub judge_on_episode: bool,
}

impl Default for CourseSwingUpReward {
    fn default() -> Self {
        Self {
            height_weight: 1.0,
            energy_weight: 1.0,
            control_cost: 0.002,
            capture: UprightRegion { th1: 0.2, th2: 0.4, w1: 0.8, w2: 0.8 },
            capture_bonus: 2.0,
            terminate_on_capture: false,
            near_weight: 0.0,
            near_scale: [0.3, 0.6, 1.5, 1.5],
            v_matrix: None,
            v_level: 0.0,
            capture_policy: None,
            uncaught_bonus: 0.0,
            judge_on_episode: false,
        }
    }
}

/// The task's objective (a settings value built once per env, so the size difference
/// between the variants does not matter).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[allow(clippy::large_enum_variant)]
pub enum Objective {
    Balance(BalanceReward),
    SwingUp(CourseSwingUpReward),
}

/// The course-task layer of a [`TaskConfig`] (`TaskConfig::course`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CourseTask {
    pub objective: Objective,
    /// Start mixture (weights need not sum to 1); empty: the base env's start distribution.
    #[serde(default)]
    pub starts: Vec<StartComponent>,
}

impl CourseTask {
    pub fn validate(&self) -> Result<(), RlError> {
        let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match &self.objective {
            Objective::Balance(b) => {
                if !fin(&[
                    b.q[0],
                    b.q[1],
                    b.q[2],
                    b.q[3],
                    b.r_u,
                    b.survival_bonus,
                    b.fall_th1,
                    b.fall_th2,
                    b.fall_penalty,
                ]) || b.q.iter().any(|q| *q < 0.0)
                    || b.r_u < 0.0
                    || !(b.fall_th1 > 0.0 && b.fall_th2 > 0.0)
                {
                    return Err(RlError::InvalidConfig(format!(
                        "balance reward: q, r_u >= 0, fall thresholds > 0, all finite: {b:?}"
                    )));
                }
            }
            Objective::SwingUp(s) => {
                let c = &s.capture;
                if !fin(&[
                    s.height_weight,
                    s.energy_weight,
                    s.control_cost,
                    s.capture_bonus,
                    s.near_weight,
                    c.th1,
                    c.th2,
                    c.w1,
                    c.w2,
                ]) || s.near_scale.iter().any(|v| !(v.is_finite() && *v > 0.0))
                    || s.v_matrix.is_some_and(|m| {
                        m.iter().flatten().any(|v| !v.is_finite()) || !(s.v_level.is_finite() && s.v_level > 0.0)
                    })
                    || s.control_cost < 0.0
                    || [c.th1, c.th2, c.w1, c.w2].iter().any(|v| *v <= 0.0)
                {
                    return Err(RlError::InvalidConfig(format!(
                        "swing-up reward: finite, control_cost >= 0, capture box > 0: {s:?}"
                    )));
                }
                if s.judge_on_episode && s.capture_policy.is_none() {
                    return Err(RlError::InvalidConfig(
                        "course.objective.judge_on_episode needs course.objective.capture_policy (the judge)".into(),
                    ));
                }
            }
        }
        for c in &self.starts {
            c.validate()?;
        }
        if !self.starts.is_empty() && self.starts.iter().map(StartComponent::weight).sum::<f64>() <= 0.0 {
            return Err(RlError::InvalidConfig("start weights sum to 0".into()));
        }
        Ok(())
    }

    /// The balancing policy that judges captures, if the objective names one.
    pub fn capture_policy(&self) -> Option<&str> {
        match &self.objective {
            Objective::SwingUp(CourseSwingUpReward { capture_policy: Some(d), .. }) => Some(d.as_str()),
            _ => None,
        }
    }

    /// Draw a start from the mixture (None when there is no mixture).
    pub fn sample_start(&self, rng: &mut Pcg64) -> Option<[f64; 4]> {
        if self.starts.is_empty() {
            return None;
        }
        let total: f64 = self.starts.iter().map(StartComponent::weight).sum();
        let mut pick = rng.gen_range(0.0..total);
        for c in &self.starts {
            if pick < c.weight() {
                return Some(c.sample(rng));
            }
            pick -= c.weight();
        }
        self.starts.last().map(|c| c.sample(rng))
    }
}

/// Upright x*.
fn x_star() -> State {
    State::new(PI, 0.0, 0.0, 0.0)
}

/// The balancing reward and whether the state has fallen.
pub fn balance_reward(cfg: &BalanceReward, x: &State, u: f64) -> (f64, bool) {
    let e = state_error(x, &x_star());
    let cost: f64 = (0..4).map(|i| cfg.q[i] * e[i] * e[i]).sum::<f64>() + cfg.r_u * u * u;
    let fallen = e[0].abs() > cfg.fall_th1 || e[1].abs() > cfg.fall_th2;
    (cfg.survival_bonus - cost - if fallen { cfg.fall_penalty } else { 0.0 }, fallen)
}

/// The swing-up reward and whether the state is captured.
pub fn swingup_reward(cfg: &CourseSwingUpReward, params: &AcrobotParams, x: &State, u: f64) -> (f64, bool) {
    let h = -x[0].cos() - (x[0] + x[1]).cos();
    let e_top = acrobot_sim::model::energy(params, &x_star());
    let de = (acrobot_sim::model::energy(params, x) - e_top).abs() / (2.0 * e_top.abs().max(1e-9));
    let e = state_error(x, &x_star());
    let (captured, near_term) = match &cfg.v_matrix {
        Some(m) => {
            let v: f64 = (0..4).map(|i| (0..4).map(|j| e[i] * m[i][j] * e[j]).sum::<f64>()).sum();
            (cfg.capture.contains(x) && v <= cfg.v_level, cfg.near_weight * ((-v / (4.0 * cfg.v_level)).exp() - 1.0))
        }
        None => {
            let near: f64 = (0..4).map(|i| (e[i] / cfg.near_scale[i]).powi(2)).sum();
            (cfg.capture.contains(x), cfg.near_weight * (-near).exp())
        }
    };
    let r = near_term - cfg.height_weight * (2.0 - h) / 4.0 - cfg.energy_weight * de - cfg.control_cost * u * u
        + if captured { cfg.capture_bonus } else { 0.0 };
    (r, captured)
}

/// Judges a capture of the swing-up task ([`CourseSwingUpReward::capture_policy`]): does the
/// balancer, started at x, hold it? The wrapper does not load policies itself: whoever builds
/// the env stack hands it a judge (`acrobot_rl::hybrid_rl::PolicyJudge` runs a balancing
/// policy on the plant), so this layer depends on neither policy files nor the hybrid.
pub trait CaptureJudge: Send {
    /// `episode`: the episode's randomized plant and disturbances when the task judges on
    /// them ([`CourseSwingUpReward::judge_on_episode`]), else None (the nominal plant).
    fn holds(&mut self, x: &State, episode: Option<&EpisodeDraw>) -> bool;
}

/// Makes one [`CaptureJudge`] per env (a vectorized env needs one each: judges are stateful).
pub type JudgeFactory = std::sync::Arc<dyn Fn() -> Box<dyn CaptureJudge> + Send + Sync>;

/// What the course layer does when the task names a `capture_policy`.
pub enum Judging {
    /// Judge captures with this judge.
    With(Box<dyn CaptureJudge>),
    /// No judge is at hand: building the stack is an error naming the field.
    Required,
    /// Only the spaces of the stack are wanted (e.g. checking a policy file against its
    /// task): captures are left unjudged.
    ShapesOnly,
}

/// The wrapper applying a [`CourseTask`] on top of an env stack.
pub struct CourseWrapper<E> {
    env: E,
    task: CourseTask,
    params: AcrobotParams,
    rng: Pcg64,
    judge: Option<Box<dyn CaptureJudge>>,
}

impl<E: Env> CourseWrapper<E> {
    /// `judging` is consulted only when the objective names a `capture_policy`.
    pub fn new(env: E, task: CourseTask, params: AcrobotParams, judging: Judging) -> Result<Self, RlError> {
        task.validate()?;
        let judge = match (task.capture_policy(), judging) {
            (None, _) | (Some(_), Judging::ShapesOnly) => None,
            (Some(_), Judging::With(j)) => Some(j),
            (Some(dir), Judging::Required) => {
                return Err(RlError::InvalidConfig(format!(
                    "course.objective.capture_policy = `{dir}`: this task judges captures with a balancing \
                     policy; the caller must hand the env a capture judge (TaskConfig::build_judged)"
                )))
            }
        };
        Ok(Self { env, task, params, rng: Pcg64::seed_from_u64(0), judge })
    }
}

impl<E: Env> Env for CourseWrapper<E> {
    forward_env!(env: observation_space, action_space, obs_dim, state, last_torque, episode);
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info, RlError> {
        if let Some(s) = seed {
            self.rng = Pcg64::seed_from_u64(s ^ 0xc0_55e5);
        }
        match (options.state, self.task.sample_start(&mut self.rng)) {
            (None, Some(x0)) => self.env.reset_into(seed, &ResetOptions::at(x0), obs),
            _ => self.env.reset_into(seed, options, obs),
        }
    }
    fn step_into(&mut self, action: Action, obs: &mut [f32]) -> Result<Transition, RlError> {
        let mut t = self.env.step_into(action, obs)?;
        let x = State::from(t.info.state);
        let u = t.info.torque;
        let (r, done) = match &self.task.objective {
            Objective::Balance(c) => {
                let (r, fallen) = balance_reward(c, &x, u);
                t.info.success = !fallen;
                (r, fallen)
            }
            Objective::SwingUp(c) => {
                let (mut r, captured) = swingup_reward(c, &self.params, &x, u);
                let mut held = captured;
                if let (true, Some(j)) = (captured, self.judge.as_mut()) {
                    let episode = if c.judge_on_episode { self.env.episode() } else { None };
                    held = j.holds(&x, episode.as_ref());
                    if !held {
                        r += c.uncaught_bonus - c.capture_bonus;
                    }
                }
                t.info.success = held;
                (r, captured && c.terminate_on_capture)
            }
        };
        t.reward = r;
        t.terminated = done;
        // A balance episode succeeds when it reaches the time limit upright.
        if matches!(self.task.objective, Objective::Balance(_)) {
            t.info.success = !done && t.truncated;
        }
        Ok(t)
    }
}

/// The course base env: course plant, [`COURSE_DT`], no base termination, velocity bounds
/// far beyond reach (the plant has none).
pub fn course_acrobot(start: StartDistribution) -> AcrobotConfig {
    AcrobotConfig {
        params: AcrobotParams::course(),
        dt: COURSE_DT,
        max_vel_1: 100.0,
        max_vel_2: 100.0,
        terminate_height: None,
        start,
        substeps: 10,
        ..AcrobotConfig::default()
    }
}

/// The course region as a start box around x*, scaled.
pub fn region_box(weight: f64, scale: f64) -> StartComponent {
    let r = UprightRegion::default().scaled(scale);
    StartComponent::Box { weight, center: [PI, 0.0, 0.0, 0.0], half_width: [r.th1, r.th2, r.w1, r.w2] }
}

/// Hanging down with small perturbations (±0.2 rad, ±0.2 rad/s).
pub fn hanging_box(weight: f64) -> StartComponent {
    StartComponent::Box { weight, center: [0.0; 4], half_width: [0.2, 0.2, 0.2, 0.2] }
}

/// Anywhere: θ1 − π and θ2 uniform in ±π, velocities in ±2 rad/s (the swing-up task's
/// reverse curriculum: starts near and on the way to upright teach the end of the motion).
pub fn anywhere_box(weight: f64) -> StartComponent {
    StartComponent::Box { weight, center: [PI, 0.0, 0.0, 0.0], half_width: [PI, PI, 2.0, 2.0] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{course_preset as preset, TaskConfig};

    #[test]
    fn presets_build_and_step() {
        for n in COURSE_TASKS {
            let t = TaskConfig::preset(n).unwrap();
            let mut env = if t.needs_judge() {
                assert!(t.build().is_err(), "{n}: a judged task without a judge must not build");
                t.build_judged(Box::new(Verdict(true))).unwrap()
            } else {
                t.build().unwrap()
            };
            let (o, info) = env.reset(Some(3), &ResetOptions::default()).unwrap();
            assert_eq!(o.len(), 6);
            let (_, r, _, _, _) = env.step(Action::Continuous(1.0)).unwrap();
            assert!(r.is_finite());
            // the sidecar form round-trips
            let back: TaskConfig = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
            assert_eq!(back, t);
            let _ = info;
        }
    }

    /// A judge with a fixed verdict.
    struct Verdict(bool);
    impl CaptureJudge for Verdict {
        fn holds(&mut self, _: &State, _: Option<&EpisodeDraw>) -> bool {
            self.0
        }
    }

    #[test]
    fn the_callers_judge_decides_the_capture_bonus() {
        let t = TaskConfig::preset(SWINGUP_HELD).unwrap();
        let reward_at_capture = |held: bool| {
            let mut env = t.build_judged(Box::new(Verdict(held))).unwrap();
            env.reset(Some(1), &ResetOptions::at([PI, 0.0, 0.0, 0.0])).unwrap();
            let (_, r, term, _, info) = env.step(Action::Continuous(0.0)).unwrap();
            assert!(term);
            (r, info.success)
        };
        let ((r_held, s_held), (r_dropped, s_dropped)) = (reward_at_capture(true), reward_at_capture(false));
        assert!(s_held && !s_dropped);
        assert!((r_held - r_dropped - (100.0 - 20.0)).abs() < 1e-9, "{r_held} vs {r_dropped}");
    }

    #[test]
    fn balance_reward_terms_and_fall() {
        let c = BalanceReward::default();
        let (r, f) = balance_reward(&c, &x_star(), 0.0);
        assert_eq!((r, f), (1.0, false));
        let (r, f) = balance_reward(&c, &State::new(PI + 1.2, 0.0, 0.0, 0.0), 0.0);
        assert!(f && r < -9.0);
    }

    #[test]
    fn swingup_reward_is_nonpositive_outside_capture() {
        let c = CourseSwingUpReward::default();
        let p = AcrobotParams::course();
        let (r, cap) = swingup_reward(&c, &p, &State::zeros(), 0.0);
        assert!(!cap && (r + 1.0 + 1.0).abs() < 1e-9, "r = {r}");
        let (r, cap) = swingup_reward(&c, &p, &x_star(), 0.0);
        assert!(cap && (r - 2.0).abs() < 1e-9);
    }

    #[test]
    fn bad_course_settings_are_errors() {
        let mut t = preset(BALANCE).unwrap();
        if let Some(c) = t.course.as_mut() {
            c.starts.push(StartComponent::States { weight: 1.0, states: vec![], noise: [0.0; 4] });
        }
        assert!(t.build().is_err());
        let mut t = preset(SWINGUP_COURSE).unwrap();
        if let Some(CourseTask { objective: Objective::SwingUp(s), .. }) = t.course.as_mut() {
            s.capture.th1 = f64::NAN;
        }
        assert!(t.validate().is_err());
    }
}
