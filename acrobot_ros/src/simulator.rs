//! The simulator node: steps [`acrobot_sim::Plant`] and publishes the state.
//!
//! Topics (defaults): publishes `/joint_states` (`sensor_msgs/JointState`,
//! names `shoulder`, `elbow`; position = [θ1, θ2], velocity = [ω1, ω2],
//! effort = [0, τ] where τ is the elbow torque held over the interval that
//! ended at this sample, 0 at t = 0), with each one `/tf` (`tf2_msgs/TFMessage`,
//! the moving joints, same stamp; see [`crate::tf`]) and `/clock`
//! (`rosgraph_msgs/Clock`); once at start `/robot_description` (the URDF) and
//! `/tf_static` (the fixed link2 → tip), both transient local;
//! subscribes `/acrobot/effort` (`std_msgs/Float64`, real-time mode) and
//! `/acrobot/status` (`acrobot_msgs/ControllerStatus`, lockstep mode).
//!
//! Step k covers [t_k, t_k + h] with t_k = k·h (h = `period`, computed not
//! accumulated) and the torque held: x_{k+1} = Plant::step(t_k, x_k, u_k, h) —
//! exactly `acrobot_sim::simulate_sampled`.
//!
//! **Command safety** (both modes): a non-finite command is rejected (counted
//! in `rejected_non_finite`, logged, zero torque applied for that step — the
//! same rule as `simulate_sampled`), a finite one is clamped to ±`u_max`
//! (counted in `clamped`). Undecodable samples are counted, never fatal.
//!
//! **Real-time mode**: one step per period of wall time; the latest command
//! received is applied; when no valid command arrived for `command_timeout`
//! seconds, zero torque is applied (each such episode counted in `timeouts`,
//! the steps in `steps_without_command`) and the states keep flowing.
//!
//! **Lockstep mode** (the protocol): after discovery (at least
//! `wait_subscribers` readers on `/joint_states` and one writer on the status
//! topic), for every k the simulator publishes state k stamped t_k, then
//! waits for a `ControllerStatus` on the status topic whose `state_stamp`
//! equals that stamp and applies its `effort` (the same value its source
//! published on `/acrobot/effort`). Answers to other stamps are ignored. If
//! nothing arrives within `resend_interval` the state is published again
//! (same stamp; controllers answer a repeated stamp from their cache, so
//! nothing is computed twice); after `answer_timeout` the run fails with
//! [`RosError::LockstepTimeout`].

use std::time::{Duration, Instant};

use acrobot_msgs::{Clock, ControllerStatus, Float64, Header, JointState, RosString, TFMessage, Time};
use acrobot_sim::{AcrobotParams, Integrator, Plant, State};
use serde::{Deserialize, Serialize};

use crate::error::{Result, RosError};
use crate::names;
use crate::node::LogLevel;
use crate::node::{parameters_of, RosNode};
use crate::qos;
use crate::settings::{finite_nonneg, finite_pos, Timing};
use crate::stamp::stamp;

/// Simulator settings (the node's parameters; a `[nodes.params]` table in a scenario).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulatorSettings {
    /// Plant parameters (course defaults).
    pub params: AcrobotParams,
    /// Integrator over one period (RK4 with 10 substeps by default).
    pub integrator: Integrator,
    /// Control period h [s].
    pub period: f64,
    /// Simulated duration [s]; steps = round(duration / period). 0 = run until SIGINT (real time only).
    pub duration: f64,
    pub timing: Timing,
    /// Initial state [θ1, θ2, ω1, ω2].
    pub x0: [f64; 4],
    /// Actuator limit [N·m].
    pub u_max: f64,
    /// Real time: no valid command for this long → zero torque [s].
    pub command_timeout: f64,
    /// Publish `/clock`.
    pub publish_clock: bool,
    /// Readers of the state topic to discover before starting.
    pub wait_subscribers: usize,
    /// Real time: also wait for a command writer before starting (lockstep always waits for the status writer).
    pub wait_command: bool,
    /// Discovery wait limit [s].
    pub discovery_timeout: f64,
    /// Lockstep: fail when a state is not answered within this [s].
    pub answer_timeout: f64,
    /// Lockstep: re-publish an unanswered state after this [s].
    pub resend_interval: f64,
    /// After the last step, stay alive this long so reliable samples reach late readers [s].
    pub linger: f64,
    pub joint_states_topic: String,
    pub clock_topic: String,
    pub effort_topic: String,
    pub status_topic: String,
    /// Write the run (t, x, u and the counters) as JSON here at the end.
    pub trajectory_out: Option<String>,
}

impl Default for SimulatorSettings {
    fn default() -> Self {
        Self {
            params: AcrobotParams::default(),
            integrator: Integrator::default(),
            period: 0.02,
            duration: 10.0,
            timing: Timing::Lockstep,
            x0: [0.0; 4],
            u_max: 5.0,
            command_timeout: 0.1,
            publish_clock: true,
            wait_subscribers: 1,
            wait_command: false,
            discovery_timeout: 20.0,
            answer_timeout: 5.0,
            resend_interval: 0.2,
            linger: 0.3,
            joint_states_topic: names::JOINT_STATES.into(),
            clock_topic: names::CLOCK.into(),
            effort_topic: names::EFFORT.into(),
            status_topic: names::EFFORT_STATUS.into(),
            trajectory_out: None,
        }
    }
}

impl SimulatorSettings {
    pub fn validate(&self) -> Result<()> {
        let n = "simulator";
        self.params.validate()?;
        self.integrator.validate()?;
        finite_pos(n, "period", self.period)?;
        finite_nonneg(n, "duration", self.duration)?;
        finite_pos(n, "u_max", self.u_max)?;
        finite_pos(n, "command_timeout", self.command_timeout)?;
        finite_pos(n, "discovery_timeout", self.discovery_timeout)?;
        finite_pos(n, "answer_timeout", self.answer_timeout)?;
        finite_pos(n, "resend_interval", self.resend_interval)?;
        finite_nonneg(n, "linger", self.linger)?;
        if self.x0.iter().any(|v| !v.is_finite()) {
            return Err(RosError::Settings { node: n.into(), reason: format!("x0 = {:?} must be finite", self.x0) });
        }
        if self.timing == Timing::Lockstep && self.duration == 0.0 {
            return Err(RosError::Settings { node: n.into(), reason: "lockstep needs duration > 0".into() });
        }
        for t in [&self.joint_states_topic, &self.clock_topic, &self.effort_topic, &self.status_topic] {
            names::dds_topic_name(t)?;
        }
        Ok(())
    }

    /// Number of control steps.
    pub fn steps(&self) -> Option<usize> {
        if self.duration == 0.0 {
            None
        } else {
            Some((self.duration / self.period).round() as usize)
        }
    }
}

/// What happened to the commands.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CommandStats {
    pub steps: usize,
    pub commands_received: u64,
    pub rejected_non_finite: u64,
    pub clamped: u64,
    pub undecodable: u64,
    /// Real time: episodes where the command timed out (zero torque applied).
    pub timeouts: u64,
    /// Real time: steps run with zero torque because no valid command was fresh.
    pub steps_without_command: u64,
    /// Lockstep: states re-published because the answer was late.
    pub resends: u64,
    /// Set when SIGINT/SIGTERM ended the run early.
    pub interrupted: bool,
}

/// The recorded run.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SimRun {
    pub timing: Timing,
    pub period: f64,
    pub t: Vec<f64>,
    pub x: Vec<[f64; 4]>,
    /// u[k] applied over [t_k, t_{k+1}).
    pub u: Vec<f64>,
    pub stats: CommandStats,
    /// Wall time of the stepping loop (after discovery) [s].
    pub loop_wall_s: f64,
    /// Wall time spent waiting for discovery [s].
    pub discovery_wall_s: f64,
    /// Lockstep: per-step round trip, state published → answering command received [µs].
    pub roundtrip_us: Option<RoundTrip>,
}

/// Distribution of the lockstep round trips (simulator → controller(s) → simulator).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RoundTrip {
    pub n: usize,
    pub median: f64,
    pub p99: f64,
    pub max: f64,
}

impl RoundTrip {
    /// Median, 99th percentile (nearest rank) and maximum of `v` [µs].
    pub fn of(mut v: Vec<f64>) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n) - 1;
        Some(Self { n, median: v[n / 2], p99: v[rank], max: v[n - 1] })
    }
}

/// Validate a command: (torque to apply, rejected?, clamped?).
///
/// u ↦ 0 if u is not finite, else clamp(u, −u_max, u_max).
pub fn sanitize(u: f64, u_max: f64) -> (f64, bool, bool) {
    if !u.is_finite() {
        (0.0, true, false)
    } else if u.abs() > u_max {
        (u.clamp(-u_max, u_max), false, true)
    } else {
        (u, false, false)
    }
}

fn joint_state(x: &State, s: Time, effort: f64) -> JointState {
    JointState {
        header: Header { stamp: s, frame_id: String::new() },
        name: names::JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
        position: vec![x[0], x[1]],
        velocity: vec![x[2], x[3]],
        effort: vec![0.0, effort],
    }
}

/// Run the simulator node until the duration is over or SIGINT/SIGTERM.
pub fn run_simulator(node_name: &str, settings: &SimulatorSettings) -> Result<SimRun> {
    settings.validate()?;
    let plant = Plant::new(settings.params, settings.integrator)?;
    let mut node = RosNode::new(node_name, "/", parameters_of(settings))?;
    let js_pub = node.publisher::<JointState>(&settings.joint_states_topic, qos::state())?;
    // The URDF of the simulated plant, once, transient local (keep the publisher alive for late joiners).
    let description = acrobot_sim::urdf::urdf(&settings.params, &acrobot_sim::urdf::UrdfOptions::default())
        .map_err(|e| RosError::Settings { node: node_name.into(), reason: format!("URDF: {e}") })?;
    let description_pub = node.publisher::<RosString>(names::ROBOT_DESCRIPTION, qos::description())?;
    description_pub.publish(RosString { data: description })?;
    let tf_err =
        |e: acrobot_sim::urdf::UrdfError| RosError::Settings { node: node_name.into(), reason: format!("tf: {e}") };
    let tf_static_pub = node.publisher::<TFMessage>(names::TF_STATIC, qos::description())?;
    tf_static_pub.publish(crate::tf::static_transforms(&settings.params).map_err(tf_err)?)?;
    let tf_pub = node.publisher::<TFMessage>(names::TF, qos::state())?;
    let clock_pub =
        if settings.publish_clock { Some(node.publisher::<Clock>(&settings.clock_topic, qos::state())?) } else { None };
    let effort_sub = node.subscription::<Float64>(&settings.effort_topic, qos::command())?;
    let status_sub = node.subscription::<ControllerStatus>(&settings.status_topic, qos::command())?;

    let t0 = Instant::now();
    let lockstep = settings.timing == Timing::Lockstep;
    let cmd_topic = if lockstep { settings.status_topic.clone() } else { settings.effort_topic.clone() };
    let need_cmd = lockstep || settings.wait_command;
    let what = format!(
        "{} reader(s) on {}{}",
        settings.wait_subscribers,
        settings.joint_states_topic,
        if need_cmd { format!(" and a writer on {cmd_topic}") } else { String::new() }
    );
    let ok = node.wait_until(Duration::from_secs_f64(settings.discovery_timeout), &what, |n| {
        n.subscriber_count(&settings.joint_states_topic) >= settings.wait_subscribers
            && (!need_cmd || n.publisher_count(&cmd_topic) >= 1)
    })?;
    let mut run = SimRun {
        timing: settings.timing,
        period: settings.period,
        discovery_wall_s: t0.elapsed().as_secs_f64(),
        ..Default::default()
    };
    if !ok {
        run.stats.interrupted = true;
        return Ok(run);
    }
    node.log(
        LogLevel::Info,
        format!("discovered {what} after {:.3} s; running {:?}", run.discovery_wall_s, settings.timing),
    );

    let h = settings.period;
    let mut x: State = State::from(settings.x0);
    let mut u_prev = 0.0;
    let publish = |x: &State, t: f64, u_prev: f64| -> Result<()> {
        let s = stamp(t);
        js_pub.publish(joint_state(x, s, u_prev))?;
        // The plant's state is finite (Plant::step errors otherwise), so the transforms exist.
        tf_pub.publish(crate::tf::dynamic_transforms(&settings.params, x, s).map_err(tf_err)?)?;
        if let Some(c) = &clock_pub {
            c.publish(Clock { clock: s })?;
        }
        Ok(())
    };
    let loop_start = Instant::now();
    let mut last_cmd: Option<(f64, Instant)> = None;
    let mut in_timeout = true;
    let mut k = 0usize;
    let mut trips: Vec<f64> = Vec::new();
    loop {
        if settings.steps().is_some_and(|n| k >= n) {
            break;
        }
        if node.shutdown_requested() {
            run.stats.interrupted = true;
            break;
        }
        let t = k as f64 * h;
        let u_raw: Option<f64> = if lockstep {
            publish(&x, t, u_prev)?;
            let want = stamp(t);
            let sent = Instant::now();
            let mut last_send = sent;
            let mut answer = None;
            while answer.is_none() {
                if node.shutdown_requested() {
                    break;
                }
                let wait = Duration::from_secs_f64(settings.resend_interval)
                    .saturating_sub(last_send.elapsed())
                    .max(Duration::from_micros(100));
                match status_sub.recv_timeout(wait.min(Duration::from_millis(100))) {
                    Ok(Some(st)) => {
                        if st.state_stamp == want {
                            trips.push(sent.elapsed().as_secs_f64() * 1e6);
                            run.stats.commands_received += 1;
                            answer = Some(st.effort);
                        }
                    }
                    Ok(None) => {
                        if sent.elapsed().as_secs_f64() > settings.answer_timeout {
                            return Err(RosError::LockstepTimeout { t, seconds: settings.answer_timeout });
                        }
                        if last_send.elapsed().as_secs_f64() >= settings.resend_interval {
                            publish(&x, t, u_prev)?;
                            last_send = Instant::now();
                            run.stats.resends += 1;
                        }
                    }
                    Err(e) => {
                        run.stats.undecodable += 1;
                        node.log(LogLevel::Error, format!("{e}"));
                    }
                }
            }
            if answer.is_none() {
                run.stats.interrupted = true;
                break;
            }
            answer
        } else {
            // Real time: sleep to the step's deadline, then take every waiting command.
            let deadline = loop_start + Duration::from_secs_f64(t);
            while Instant::now() < deadline && !node.shutdown_requested() {
                std::thread::sleep((deadline - Instant::now()).min(Duration::from_millis(50)));
            }
            loop {
                match effort_sub.take() {
                    Ok(Some(m)) => {
                        run.stats.commands_received += 1;
                        let (u, rejected, clamped) = sanitize(m.data, settings.u_max);
                        if rejected {
                            run.stats.rejected_non_finite += 1;
                            node.log(LogLevel::Warn, format!("rejected non-finite command {} at t = {t:.3}", m.data));
                        } else {
                            if clamped {
                                run.stats.clamped += 1;
                            }
                            last_cmd = Some((u, Instant::now()));
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        run.stats.undecodable += 1;
                        node.log(LogLevel::Error, format!("{e}"));
                    }
                }
            }
            let fresh = last_cmd.filter(|(_, at)| at.elapsed().as_secs_f64() <= settings.command_timeout);
            match fresh {
                Some((u, _)) => {
                    in_timeout = false;
                    Some(u)
                }
                None => {
                    if !in_timeout {
                        run.stats.timeouts += 1;
                        node.log(LogLevel::Warn, format!("command timeout at t = {t:.3}: applying zero torque"));
                        in_timeout = true;
                    }
                    run.stats.steps_without_command += 1;
                    Some(0.0)
                }
            }
        };
        let Some(u_raw) = u_raw else { break };
        let (u, rejected, clamped) = sanitize(u_raw, settings.u_max);
        if lockstep {
            if rejected {
                run.stats.rejected_non_finite += 1;
                node.log(LogLevel::Warn, format!("rejected non-finite command {u_raw} at t = {t:.3}"));
            }
            if clamped {
                run.stats.clamped += 1;
            }
        }
        if !lockstep {
            publish(&x, t, u_prev)?;
        }
        run.t.push(t);
        run.x.push([x[0], x[1], x[2], x[3]]);
        run.u.push(u);
        x = plant.step(t, &x, u, h)?;
        u_prev = u;
        k += 1;
    }
    let t_end = k as f64 * h;
    run.t.push(t_end);
    run.x.push([x[0], x[1], x[2], x[3]]);
    run.stats.steps = k;
    run.loop_wall_s = loop_start.elapsed().as_secs_f64();
    run.roundtrip_us = RoundTrip::of(trips);
    publish(&x, t_end, u_prev)?;
    if settings.linger > 0.0 {
        std::thread::sleep(Duration::from_secs_f64(settings.linger));
    }
    if let Some(path) = &settings.trajectory_out {
        let text =
            serde_json::to_string(&run).map_err(|e| RosError::File { path: path.clone(), reason: e.to_string() })?;
        std::fs::write(path, text).map_err(|e| RosError::File { path: path.clone(), reason: e.to_string() })?;
    }
    node.log(LogLevel::Info, format!("done: {}", serde_json::to_string(&run.stats).unwrap_or_default()));
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_percentiles() {
        let r = RoundTrip::of((1..=100).map(f64::from).collect()).unwrap();
        assert_eq!((r.n, r.median, r.p99, r.max), (100, 51.0, 99.0, 100.0));
        assert!(RoundTrip::of(Vec::new()).is_none());
    }

    #[test]
    fn sanitize_rejects_and_clamps() {
        assert_eq!(sanitize(1.0, 5.0), (1.0, false, false));
        assert_eq!(sanitize(f64::NAN, 5.0), (0.0, true, false));
        assert_eq!(sanitize(f64::INFINITY, 5.0), (0.0, true, false));
        assert_eq!(sanitize(1e9, 5.0), (5.0, false, true));
        assert_eq!(sanitize(-7.0, 5.0), (-5.0, false, true));
    }

    #[test]
    fn settings_validate() {
        assert!(SimulatorSettings::default().validate().is_ok());
        let bad = SimulatorSettings { period: 0.0, ..Default::default() };
        assert!(bad.validate().is_err());
        let bad = SimulatorSettings { x0: [f64::NAN, 0.0, 0.0, 0.0], ..Default::default() };
        assert!(bad.validate().is_err());
        let bad = SimulatorSettings { effort_topic: "effort".into(), ..Default::default() };
        assert!(bad.validate().is_err());
        let s: SimulatorSettings =
            toml::from_str("period = 0.01\ntiming = \"realtime\"\n[integrator]\nkind = \"rk4\"\nsubsteps = 4\n")
                .unwrap();
        assert_eq!(s.timing, Timing::Realtime);
        assert!(toml::from_str::<SimulatorSettings>("nonsense = 1").is_err());
    }
}
