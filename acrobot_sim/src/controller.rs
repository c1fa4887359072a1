//! The one controller interface: state and time in, torque and a status out.
//!
//! Every controller in the project — LQR, the MPC tracker, the hybrid switcher,
//! RL policies — implements [`Controller`]. The in-process simulation loop
//! ([`crate::simulate`]), the DDS controller nodes and the hybrid switcher all
//! call it the same way, which is what makes a lockstep DDS run reproduce the
//! in-process run exactly.

use serde::{Deserialize, Serialize};

use crate::model::State;

/// How the controller's internal solver (if any) fared on this call.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolverStatus {
    /// No solver involved (a static feedback law, a policy network).
    #[default]
    NotApplicable,
    Solved,
    /// Solved to reduced accuracy; the answer is used.
    AlmostSolved,
    MaxIterations,
    MaxTime,
    Infeasible,
    NumericalError,
    /// The controller could not compute and returned its safe fallback input.
    Fallback,
    /// Input (state or time) was rejected, e.g. non-finite.
    InvalidInput,
}

impl SolverStatus {
    /// Snake-case name, as it appears in JSON and in status messages.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::NotApplicable => "not_applicable",
            Self::Solved => "solved",
            Self::AlmostSolved => "almost_solved",
            Self::MaxIterations => "max_iterations",
            Self::MaxTime => "max_time",
            Self::Infeasible => "infeasible",
            Self::NumericalError => "numerical_error",
            Self::Fallback => "fallback",
            Self::InvalidInput => "invalid_input",
        }
    }

    /// True when the returned torque is what the controller meant (not a fallback).
    pub fn is_ok(&self) -> bool {
        matches!(self, Self::NotApplicable | Self::Solved | Self::AlmostSolved)
    }
}

/// What a controller is doing: the mode of a hybrid, or the role of a single controller.
///
/// A hybrid is in [`Mode::Swingup`] until its switcher hands over to the stabilizing
/// controller ([`Mode::Stabilize`]); a controller used alone reports the role it plays
/// (the upright LQR stabilizes, the swing-up tracker swings up). The success definition of
/// the study requires a hybrid to be in `Stabilize` during its final hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    #[default]
    Swingup,
    Stabilize,
    /// No torque on purpose (the passive plant).
    Passive,
    /// Anything else: a constant torque, a closure, an unclassified policy.
    Other,
}

impl Mode {
    /// Snake-case name, as it appears in JSON, status messages and bags.
    pub fn as_str(&self) -> &'static str {
        match self {
            Mode::Swingup => "swingup",
            Mode::Stabilize => "stabilize",
            Mode::Passive => "passive",
            Mode::Other => "other",
        }
    }

    /// Parse a mode name (as written by [`Mode::as_str`]); `None` for an unknown name.
    pub fn parse(s: &str) -> Option<Mode> {
        match s {
            "swingup" => Some(Mode::Swingup),
            "stabilize" => Some(Mode::Stabilize),
            "passive" => Some(Mode::Passive),
            "other" => Some(Mode::Other),
            _ => None,
        }
    }

    /// Every mode, in declaration order.
    pub const ALL: [Mode; 4] = [Mode::Swingup, Mode::Stabilize, Mode::Passive, Mode::Other];
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the swing-up half of a robust hybrid is doing (`acrobot_control::fallback::TrackOrEnergy`):
/// following its reference on the reference's own clock, braking toward rest after it has lost
/// the reference, following the reference again on a clock restarted at rest, or the energy
/// swing-up. Every other controller answers with no phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Tracking,
    Braking,
    Retimed,
    Energy,
}

impl Phase {
    /// Snake-case name, as it appears in JSON and in status messages.
    pub fn as_str(&self) -> &'static str {
        match self {
            Phase::Tracking => "tracking",
            Phase::Braking => "braking",
            Phase::Retimed => "retimed",
            Phase::Energy => "energy",
        }
    }

    /// Parse a phase name (as written by [`Phase::as_str`]); `None` for an unknown name.
    pub fn parse(s: &str) -> Option<Phase> {
        Phase::ALL.into_iter().find(|p| p.as_str() == s)
    }

    /// Every phase, in declaration order.
    pub const ALL: [Phase; 4] = [Phase::Tracking, Phase::Braking, Phase::Retimed, Phase::Energy];
}

/// One controller answer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Control {
    /// Elbow torque [N·m].
    pub u: f64,
    /// The controller's mode.
    pub mode: Mode,
    pub status: SolverStatus,
    /// Wall time spent in the solver for this call [s] (0 for static laws).
    pub solve_time_s: f64,
    /// The swing-up phase of a controller that has one ([`Phase`]); `None` otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<Phase>,
}

impl Control {
    /// A torque from a static law (no solver).
    pub fn new(u: f64, mode: Mode) -> Self {
        Self { u, mode, status: SolverStatus::NotApplicable, solve_time_s: 0.0, phase: None }
    }

    /// The same answer, said to come from `phase`.
    pub fn with_phase(mut self, phase: Phase) -> Self {
        self.phase = Some(phase);
        self
    }

    pub fn with_status(mut self, status: SolverStatus, solve_time_s: f64) -> Self {
        self.status = status;
        self.solve_time_s = solve_time_s;
        self
    }

    /// The same answer with the torque clamped to ±u_max.
    pub fn saturated(mut self, u_max: f64) -> Self {
        self.u = self.u.clamp(-u_max, u_max);
        self
    }
}

/// State and time in, torque and a status out.
///
/// `control` is called once per control period with the measured state; it must
/// not panic on any input (a non-finite state gets a finite fallback torque and
/// [`SolverStatus::InvalidInput`]).
pub trait Controller: Send {
    fn control(&mut self, t: f64, x: &State) -> Control;

    /// Forget internal state (warm starts, modes) before a new run.
    fn reset(&mut self) {}

    /// A short name for logs and status messages.
    fn name(&self) -> &str {
        "controller"
    }
}

impl<C: Controller + ?Sized> Controller for Box<C> {
    fn control(&mut self, t: f64, x: &State) -> Control {
        (**self).control(t, x)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn name(&self) -> &str {
        (**self).name()
    }
}

/// A borrowed controller (e.g. a judge wrapping its own balancer in an estimator for one run).
impl<C: Controller + ?Sized> Controller for &mut C {
    fn control(&mut self, t: f64, x: &State) -> Control {
        (**self).control(t, x)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn name(&self) -> &str {
        (**self).name()
    }
}

/// A closure `u(t, x)` as a controller (mode [`Mode::Other`]).
pub struct FnController<F> {
    f: F,
    name: String,
}

impl<F: FnMut(f64, &State) -> f64 + Send> FnController<F> {
    pub fn new(name: impl Into<String>, f: F) -> Self {
        Self { f, name: name.into() }
    }
}

impl<F: FnMut(f64, &State) -> f64 + Send> Controller for FnController<F> {
    fn control(&mut self, t: f64, x: &State) -> Control {
        let u = (self.f)(t, x);
        if u.is_finite() {
            Control::new(u, Mode::Other)
        } else {
            Control::new(0.0, Mode::Other).with_status(SolverStatus::InvalidInput, 0.0)
        }
    }
    fn name(&self) -> &str {
        &self.name
    }
}

/// Zero torque: the passive plant.
#[derive(Clone, Copy, Debug, Default)]
pub struct ZeroTorque;

impl Controller for ZeroTorque {
    fn control(&mut self, _t: f64, _x: &State) -> Control {
        Control::new(0.0, Mode::Passive)
    }
    fn name(&self) -> &str {
        "passive"
    }
}
