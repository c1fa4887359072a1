//! The generic controller node: wraps any [`acrobot_sim::Controller`] (LQR,
//! MPC tracker, an RL policy executor, …).
//!
//! Subscribes the state topic (`/joint_states`); for every state with a new
//! stamp it calls `Controller::control(t, x)` once and publishes
//! `std_msgs/Float64` on `effort_topic` (default `/<node>/effort`) and an
//! `acrobot_msgs/ControllerStatus` on `status_topic` (default
//! `/<node>/status`) whose `state_stamp` is the stamp of the state answered
//! and whose `effort` equals the Float64 just published. A repeated stamp (a
//! lockstep re-send) is answered from the cache without calling the
//! controller again, so stateful controllers (MPC warm starts, hybrid modes)
//! evolve exactly as in process.
//!
//! Time: in lockstep t = round(stamp/period)·period (the in-process t_k, bit
//! for bit, see [`crate::stamp`]); in real time t = the stamp in seconds.
//! x = [position(shoulder), position(elbow), velocity(shoulder), velocity(elbow)],
//! looked up by joint name. A malformed JointState (missing joints, wrong
//! array lengths) is answered with zero torque and status `invalid_input`
//! (counted), never a panic. In real time a node that falls behind answers the newest state
//! only (the states queued behind it are skipped and counted): an answer to an old state is of
//! no use to the plant.

use std::time::{Duration, Instant};

use acrobot_msgs::{ControllerStatus, Float64, Header, JointState, Time};
use acrobot_sim::{Control, Controller, SolverStatus, State};
use serde::{Deserialize, Serialize};

use crate::error::{Result, RosError};
use crate::names;
use crate::node::LogLevel;
use crate::node::{parameters_of, RosNode};
use crate::params::{LiveController, NoLive, ParamSpec};
use crate::qos;
use crate::settings::{finite_pos, Timing};
use crate::stamp::lockstep_time;

/// Settings of a controller node (its parameters).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerNodeSettings {
    /// Control period [s] (lockstep time recovery).
    pub period: f64,
    pub timing: Timing,
    pub state_topic: String,
    /// Empty → `/<node>/effort`.
    pub effort_topic: String,
    /// Empty → `/<node>/status`.
    pub status_topic: String,
    /// Stop after this many seconds without any state (0 = never) [s].
    pub idle_exit: f64,
}

impl Default for ControllerNodeSettings {
    fn default() -> Self {
        Self {
            period: 0.02,
            timing: Timing::Lockstep,
            state_topic: names::JOINT_STATES.into(),
            effort_topic: String::new(),
            status_topic: String::new(),
            idle_exit: 0.0,
        }
    }
}

impl ControllerNodeSettings {
    pub fn validate(&self) -> Result<()> {
        finite_pos("controller", "period", self.period)?;
        if !(self.idle_exit.is_finite() && self.idle_exit >= 0.0) {
            return Err(RosError::Settings {
                node: "controller".into(),
                reason: format!("idle_exit = {} must be >= 0", self.idle_exit),
            });
        }
        names::dds_topic_name(&self.state_topic)?;
        for t in [&self.effort_topic, &self.status_topic] {
            if !t.is_empty() {
                names::dds_topic_name(t)?;
            }
        }
        Ok(())
    }

    /// (effort topic, status topic) for node `name`.
    pub fn topics(&self, name: &str) -> (String, String) {
        let e = if self.effort_topic.is_empty() { format!("/{name}/effort") } else { self.effort_topic.clone() };
        let s = if self.status_topic.is_empty() { format!("/{name}/status") } else { self.status_topic.clone() };
        (e, s)
    }
}

/// The state in a JointState, by joint name.
pub fn state_of(js: &JointState) -> std::result::Result<State, String> {
    js.validate().map_err(|e| e.to_string())?;
    let i = js.index_of(names::JOINT_NAMES[0]).map_err(|e| e.to_string())?;
    let j = js.index_of(names::JOINT_NAMES[1]).map_err(|e| e.to_string())?;
    if js.position.len() != js.name.len() || js.velocity.len() != js.name.len() {
        return Err("position and velocity must be given for every joint".into());
    }
    Ok(State::new(js.position[i], js.position[j], js.velocity[i], js.velocity[j]))
}

/// Counters of a controller node run.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ControllerNodeStats {
    pub answered: u64,
    /// Real time: queued states skipped because a newer one was waiting.
    pub skipped: u64,
    pub repeated: u64,
    pub invalid_states: u64,
    pub undecodable: u64,
}

/// Build the status message of one answer. Its `mode` is the answer's swing-up phase when it has
/// one (`tracking`, `braking`, `retimed`, `energy`: the `tvlqr` candidate with its recovery path,
/// [`acrobot_sim::Phase`]), else the controller's mode (`swingup`, `stabilize`, …).
pub fn status_message(
    controller: &str,
    c: &Control,
    state_stamp: Time,
    header_stamp: Time,
    sequence: u64,
) -> ControllerStatus {
    let name = c.status.as_str();
    ControllerStatus {
        header: Header { stamp: header_stamp, frame_id: String::new() },
        controller: controller.to_string(),
        mode: c.phase.map_or_else(|| c.mode.to_string(), |p| p.as_str().to_string()),
        effort: c.u,
        state_stamp,
        seq: sequence,
        solve_time: c.solve_time_s,
        solver_status: ControllerStatus::solver_status_code(name).unwrap_or(ControllerStatus::SOLVER_FALLBACK),
        solver_status_name: name.to_string(),
    }
}

/// Run `controller` as node `node_name` until SIGINT/SIGTERM (or `idle_exit`); its parameters are
/// the settings, all read-only.
pub fn run_controller_node(
    node_name: &str,
    controller: &mut dyn Controller,
    settings: &ControllerNodeSettings,
) -> Result<ControllerNodeStats> {
    run_live_controller_node(node_name, &mut NoLive(controller), settings, controller_spec(settings))
}

/// The parameters of a controller node's settings (all read-only); declare the controller's own
/// parameters on it and make the live ones live ([`ParamSpec::declare`], [`ParamSpec::live`]).
pub fn controller_spec(settings: &ControllerNodeSettings) -> ParamSpec {
    ParamSpec::new(parameters_of(settings))
}

/// [`run_controller_node`] with live parameters: `spec` holds every parameter of the node and its
/// rules; an accepted set reaches `controller.set_parameters` between two periods (before the next
/// state is taken), never while `control` runs. A lockstep re-send of a state answered before the
/// change is still answered from the cache (the same answer).
pub fn run_live_controller_node(
    node_name: &str,
    controller: &mut dyn LiveController,
    settings: &ControllerNodeSettings,
    spec: ParamSpec,
) -> Result<ControllerNodeStats> {
    settings.validate()?;
    let (effort_topic, status_topic) = settings.topics(node_name);
    let (mut node, inbox) = RosNode::with_parameters(node_name, "/", spec)?;
    let state_sub = node.subscription::<JointState>(&settings.state_topic, qos::state_reader())?;
    let effort_pub = node.publisher::<Float64>(&effort_topic, qos::command())?;
    let status_pub = node.publisher::<ControllerStatus>(&status_topic, qos::command())?;
    node.log(
        LogLevel::Info,
        format!("controller `{}`: {} -> {effort_topic}, {status_topic}", controller.name(), settings.state_topic),
    );
    let mut stats = ControllerNodeStats::default();
    let mut cache: Option<(Time, Control)> = None;
    let mut last_state = Instant::now();
    let label = node_name.to_string();
    let mut trace = crate::trace::HopTrace::from_env(node_name);
    let realtime = settings.timing == Timing::Realtime;
    while !node.shutdown_requested() {
        for line in inbox.apply(controller) {
            node.log(LogLevel::Info, line);
        }
        // Real time: answer the newest state; states queued behind it are skipped (counted).
        let js = match state_sub.recv_next(Duration::from_millis(100), realtime, |_| stats.skipped += 1) {
            Ok(Some(js)) => js,
            Ok(None) => {
                if settings.idle_exit > 0.0 && last_state.elapsed().as_secs_f64() > settings.idle_exit {
                    break;
                }
                continue;
            }
            Err(e) => {
                stats.undecodable += 1;
                node.log(LogLevel::Error, format!("{e}"));
                continue;
            }
        };
        last_state = Instant::now();
        let s = js.header.stamp;
        trace.mark("recv", &s);
        let c = match &cache {
            Some((cs, c)) if *cs == s => {
                stats.repeated += 1;
                *c
            }
            _ => {
                let t = match settings.timing {
                    Timing::Lockstep => lockstep_time(&s, settings.period).unwrap_or(s.as_secs_f64()),
                    Timing::Realtime => s.as_secs_f64(),
                };
                let c = match state_of(&js) {
                    Ok(x) => controller.control(t, &x),
                    Err(e) => {
                        stats.invalid_states += 1;
                        node.log(LogLevel::Warn, format!("invalid state at t = {t}: {e}"));
                        Control::new(0.0, acrobot_sim::Mode::Other).with_status(SolverStatus::InvalidInput, 0.0)
                    }
                };
                cache = Some((s, c));
                stats.answered += 1;
                c
            }
        };
        effort_pub.publish(Float64 { data: c.u })?;
        status_pub.publish(status_message(&label, &c, s, s, stats.answered + stats.repeated - 1))?;
        trace.mark("sent", &s);
    }
    node.log(LogLevel::Info, format!("stopped: {}", serde_json::to_string(&stats).unwrap_or_default()));
    Ok(stats)
}
