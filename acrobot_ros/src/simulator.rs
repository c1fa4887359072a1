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
//! **Real-time mode** (`timing = "realtime"`): the plant is integrated in wall-clock time with a
//! fine internal step δ = `realtime_step` (default 1 ms): fine step j covers [jδ, (j+1)δ] and
//! starts no earlier than wall time `loop start + jδ` (the loop sleeps to each deadline; when
//! it is late it catches up without sleeping). `/joint_states` is published every
//! h_pub = 1/`rate` seconds of that time (default `rate` = 1/`period`, so the stamps are the
//! lockstep grid t_k = k·h_pub), followed by `acrobot_msgs/SimulatorStatus` on `sim_status_topic`
//! (same stamp; written after the state, which the controllers wait for). With
//! `ACROBOT_HOP_TRACE` set the loop records each state's `due`, `pub`, `pubbed` and first `cmd`
//! times ([`crate::trace`]). Commands apply with **zero-order hold**: the latest valid command is held from
//! the fine step after its arrival until the next one. Commands are taken from the status topic
//! (`ControllerStatus`: `effort` and `state_stamp`, the state it answers); the bare Float64 on
//! `effort_topic` is used only by a graph that never sends a status.
//!
//! Staleness: with s the stamp of the state the newest command answers (a Float64 counts as
//! answering the state published just before it arrived; before any command s = 0), the command
//! is **stale** at time t when t − s > L, L = `stale_periods`·`period` (default 3 periods).
//! While stale the simulator applies zero torque (each fresh → stale change counted in
//! `timeouts` and logged), sets `stale` in its status, and resumes the held command as soon as
//! a fresh one arrives.
//!
//! Timing, per published state k (stamp t_k): the **latency** of state k is the wall time from
//! its stamp (loop start + t_k) to the arrival of the first command answering it; a **missed
//! deadline** is a state with no answer within h_pub (decided when state k+1 is published);
//! a **stale period** is an interval (t_{k−1}, t_k] with any stale time. The status message of
//! state k lists the answers that arrived in (t_{k−1}, t_k] with their latencies, so the bag holds
//! every latency once; `SimRun::latency_us` summarizes them and `CommandStats` counts the rest.
//! The effort reported with sample k (and `SimRun::u[k−1]`) is the mean torque over
//! (t_{k−1}, t_k] (so Σ u·h is the exact impulse).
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

use acrobot_msgs::{Clock, ControllerStatus, Float64, Header, JointState, RosString, SimulatorStatus, TFMessage, Time};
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
    /// Real time: a command answering a state older than `stale_periods`·`period` is stale → zero torque.
    pub stale_periods: f64,
    /// Real time: publish rate of `/joint_states` [Hz] (absent → 1/`period`).
    pub rate: Option<f64>,
    /// Real time: the fine internal integration step [s] (1/`rate` must be a whole number of steps).
    pub realtime_step: f64,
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
    /// Real time: the simulator's own status (`acrobot_msgs/SimulatorStatus`, one per state).
    pub sim_status_topic: String,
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
            stale_periods: 3.0,
            rate: None,
            realtime_step: 0.001,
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
            sim_status_topic: names::SIMULATOR_STATUS.into(),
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
        finite_pos(n, "stale_periods", self.stale_periods)?;
        finite_pos(n, "realtime_step", self.realtime_step)?;
        if let Some(r) = self.rate {
            finite_pos(n, "rate", r)?;
        }
        if self.timing == Timing::Realtime {
            self.publish_every()?;
        }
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
        for t in [
            &self.joint_states_topic,
            &self.clock_topic,
            &self.effort_topic,
            &self.status_topic,
            &self.sim_status_topic,
        ] {
            names::dds_topic_name(t)?;
        }
        Ok(())
    }

    /// Number of control steps (real time: published intervals of 1/`rate`).
    pub fn steps(&self) -> Option<usize> {
        let h = if self.timing == Timing::Realtime { self.publish_interval() } else { self.period };
        if self.duration == 0.0 {
            None
        } else {
            Some((self.duration / h).round() as usize)
        }
    }

    /// Real time: the interval between two published states, 1/`rate` (default `period`) [s].
    pub fn publish_interval(&self) -> f64 {
        self.rate.map(|r| 1.0 / r).unwrap_or(self.period)
    }

    /// Real time: the staleness limit L = `stale_periods`·`period` [s].
    pub fn stale_limit(&self) -> f64 {
        self.stale_periods * self.period
    }

    /// Real time: fine steps per published interval (1/`rate` must be a whole number of `realtime_step`s).
    pub fn publish_every(&self) -> Result<usize> {
        let h = self.publish_interval();
        let n = (h / self.realtime_step).round();
        if n < 1.0 || (n * self.realtime_step - h).abs() > 1e-9 * h.max(1.0) {
            return Err(RosError::Settings {
                node: "simulator".into(),
                reason: format!(
                    "realtime_step = {} must divide the publish interval 1/rate = {h} s into whole steps",
                    self.realtime_step
                ),
            });
        }
        Ok(n as usize)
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
    /// Real time: fresh → stale changes of the command (zero torque applied from then on).
    pub timeouts: u64,
    /// Real time: published intervals with any fine step at zero torque for lack of a fresh command
    /// (stale, or none received yet).
    pub steps_without_command: u64,
    /// Real time: intervals with stale time > 0 (see the module docs).
    pub stale_periods: u64,
    /// Real time: states not answered within one publish interval.
    pub missed_deadlines: u64,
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
    /// Real time: latency from each state's stamp to the arrival of its first answer [µs].
    pub latency_us: Option<RoundTrip>,
}

/// Distribution of the lockstep round trips (simulator → controller(s) → simulator), or of the
/// real-time latencies.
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
    let lockstep = settings.timing == Timing::Lockstep;
    // Before discovery, so the recorder matches it before the first sample.
    let sim_status_pub = if lockstep {
        None
    } else {
        Some(node.publisher::<SimulatorStatus>(&settings.sim_status_topic, qos::command())?)
    };

    let t0 = Instant::now();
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

    let out =
        Outputs { js: &js_pub, tf: &tf_pub, clock: clock_pub.as_ref(), params: &settings.params, node: node_name };
    let loop_start = Instant::now();
    let x = match &sim_status_pub {
        None => run_lockstep(&node, settings, &plant, &out, &status_sub, &mut run)?,
        Some(p) => {
            let subs = Commands { effort: &effort_sub, status: &status_sub };
            let mut trace = crate::trace::HopTrace::from_env(node_name);
            run_realtime(&node, settings, &plant, &out, p, subs, &mut run, loop_start, &mut trace)?
        }
    };
    let h = if lockstep { settings.period } else { settings.publish_interval() };
    let k = run.stats.steps;
    let t_end = k as f64 * h;
    run.t.push(t_end);
    run.x.push([x[0], x[1], x[2], x[3]]);
    run.loop_wall_s = loop_start.elapsed().as_secs_f64();
    out.publish(&x, t_end, run.u.last().copied().unwrap_or(0.0))?;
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

/// The publishers of one state sample.
struct Outputs<'a> {
    js: &'a crate::node::TypedPublisher<JointState>,
    tf: &'a crate::node::TypedPublisher<TFMessage>,
    clock: Option<&'a crate::node::TypedPublisher<Clock>>,
    params: &'a AcrobotParams,
    node: &'a str,
}

impl Outputs<'_> {
    /// `/joint_states` (effort = the torque over the interval that ended here), `/tf`, `/clock`.
    fn publish(&self, x: &State, t: f64, u_prev: f64) -> Result<()> {
        let s = stamp(t);
        self.js.publish(joint_state(x, s, u_prev))?;
        // The plant's state is finite (Plant::step errors otherwise), so the transforms exist.
        let tf = crate::tf::dynamic_transforms(self.params, x, s)
            .map_err(|e| RosError::Settings { node: self.node.into(), reason: format!("tf: {e}") })?;
        self.tf.publish(tf)?;
        if let Some(c) = self.clock {
            c.publish(Clock { clock: s })?;
        }
        Ok(())
    }
}

/// The lockstep protocol (module docs); returns the final state, `run` filled.
fn run_lockstep(
    node: &RosNode,
    settings: &SimulatorSettings,
    plant: &Plant,
    out: &Outputs,
    status_sub: &crate::node::TypedSubscription<ControllerStatus>,
    run: &mut SimRun,
) -> Result<State> {
    let h = settings.period;
    let mut x: State = State::from(settings.x0);
    let mut u_prev = 0.0;
    let mut k = 0usize;
    let mut trips: Vec<f64> = Vec::new();
    while settings.steps().is_none_or(|n| k < n) {
        if node.shutdown_requested() {
            run.stats.interrupted = true;
            break;
        }
        let t = k as f64 * h;
        out.publish(&x, t, u_prev)?;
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
                        out.publish(&x, t, u_prev)?;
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
        let Some(u_raw) = answer else {
            run.stats.interrupted = true;
            break;
        };
        let (u, rejected, clamped) = sanitize(u_raw, settings.u_max);
        if rejected {
            run.stats.rejected_non_finite += 1;
            node.log(LogLevel::Warn, format!("rejected non-finite command {u_raw} at t = {t:.3}"));
        }
        if clamped {
            run.stats.clamped += 1;
        }
        run.t.push(t);
        run.x.push([x[0], x[1], x[2], x[3]]);
        run.u.push(u);
        x = plant.step(t, &x, u, h)?;
        u_prev = u;
        k += 1;
    }
    run.stats.steps = k;
    run.roundtrip_us = RoundTrip::of(trips);
    Ok(x)
}

/// The command subscriptions of the real-time loop.
struct Commands<'a> {
    effort: &'a crate::node::TypedSubscription<Float64>,
    status: &'a crate::node::TypedSubscription<ControllerStatus>,
}

/// The command state of the real-time loop: the held command and the per-state latencies.
struct Held {
    /// The held torque (sanitized) and the stamp [s] of the state it answers.
    cmd: Option<(f64, f64)>,
    /// A status has been received: bare Float64 commands are ignored from then on.
    stamped: bool,
    /// Latency of the first answer to state k [s] (None: not answered yet).
    latency: Vec<Option<f64>>,
    /// Answers that arrived since the last published state: (state stamp, latency).
    arrived: Vec<(Time, f64)>,
}

impl Held {
    /// Take a command of torque `raw` answering the state stamped `s` [s]; a newer answer replaces the held one.
    fn accept(&mut self, raw: f64, s: f64, settings: &SimulatorSettings, stats: &mut CommandStats) {
        stats.commands_received += 1;
        let (u, rejected, clamped) = sanitize(raw, settings.u_max);
        if rejected {
            stats.rejected_non_finite += 1;
            return;
        }
        if clamped {
            stats.clamped += 1;
        }
        if self.cmd.is_none_or(|(_, held)| s >= held) {
            self.cmd = Some((u, s));
        }
    }

    /// Note the first answer to the state stamped `st` (latency = arrival − stamp); true if it is.
    fn note_latency(&mut self, st: Time, h: f64, now: f64) -> bool {
        let Some(k) = crate::stamp::step_index(&st, h) else { return false };
        if let Some(slot) = self.latency.get_mut(k as usize) {
            if slot.is_none() {
                let l = now - st.as_secs_f64();
                *slot = Some(l);
                self.arrived.push((st, l));
                return true;
            }
        }
        false
    }
}

/// Real-time mode (module docs): wall-clock paced fine steps, zero-order hold, staleness, timing.
#[allow(clippy::too_many_arguments)]
fn run_realtime(
    node: &RosNode,
    settings: &SimulatorSettings,
    plant: &Plant,
    out: &Outputs,
    sim_status: &crate::node::TypedPublisher<SimulatorStatus>,
    subs: Commands,
    run: &mut SimRun,
    loop_start: Instant,
    trace: &mut crate::trace::HopTrace,
) -> Result<State> {
    // CLOCK_MONOTONIC of the loop start (Instant is that clock on Linux): the `due` times of the trace.
    let start_ns = crate::trace::mono_ns() - loop_start.elapsed().as_nanos() as i64;
    let h = settings.publish_interval();
    let every = settings.publish_every()?;
    let dt = settings.realtime_step;
    let limit = settings.stale_limit();
    let steps = settings.steps();
    let mut held = Held { cmd: None, stamped: false, latency: Vec::new(), arrived: Vec::new() };
    let mut x: State = State::from(settings.x0);
    let (mut u_sum, mut stale_time, mut starved, mut stale) = (0.0, 0.0, false, false);
    let mut j = 0usize;
    let now = || loop_start.elapsed().as_secs_f64();
    loop {
        let t = j as f64 * dt;
        // Wait for this fine step's deadline, taking stamped answers as they arrive (precise latency).
        let deadline = loop_start + Duration::from_secs_f64(t);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match subs.status.recv_timeout(left.min(Duration::from_millis(50))) {
                Ok(Some(st)) => {
                    let at = now();
                    held.stamped = true;
                    if held.note_latency(st.state_stamp, h, at) {
                        trace.mark("cmd", &st.state_stamp);
                    }
                    held.accept(st.effort, st.state_stamp.as_secs_f64(), settings, &mut run.stats);
                }
                Ok(None) => {}
                Err(e) => {
                    run.stats.undecodable += 1;
                    node.log(LogLevel::Error, format!("{e}"));
                }
            }
            if Instant::now() >= deadline || node.shutdown_requested() {
                break;
            }
        }
        loop {
            match subs.effort.take() {
                Ok(Some(m)) if !held.stamped => {
                    // A bare command answers the state published last before it arrived.
                    let at = now();
                    let s = ((at / h).floor() * h).min(t);
                    held.accept(m.data, s, settings, &mut run.stats);
                }
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => {
                    run.stats.undecodable += 1;
                    node.log(LogLevel::Error, format!("{e}"));
                }
            }
        }
        if j.is_multiple_of(every) {
            let k = j / every;
            // The status of the interval that ends here goes out after the state (the state first:
            // the controllers wait for it, nobody waits for the status).
            let mut closing = None;
            if k > 0 {
                // Close interval (t_{k−1}, t_k]: mean torque, timing, staleness.
                let u_mean = u_sum / every as f64;
                run.u.push(u_mean);
                let missed = held.latency.get(k - 1).is_none_or(|l| l.is_none_or(|l| l > h));
                run.stats.missed_deadlines += u64::from(missed);
                run.stats.stale_periods += u64::from(stale_time > 0.0);
                run.stats.steps_without_command += u64::from(starved);
                let (answered_stamps, latency) = held.arrived.drain(..).unzip();
                let u_now = current_torque(&held, t, limit);
                closing = Some(SimulatorStatus {
                    header: Header { stamp: stamp(t), frame_id: String::new() },
                    stale: u_now.is_none() && t > limit,
                    stale_time,
                    effort: u_now.unwrap_or(0.0),
                    answered_stamps,
                    latency,
                    missed_deadline: missed,
                    missed_deadlines: run.stats.missed_deadlines,
                    stale_periods: run.stats.stale_periods,
                });
                (u_sum, stale_time, starved) = (0.0, 0.0, false);
            }
            run.stats.steps = k;
            let last = steps.is_some_and(|n| k >= n);
            if last || node.shutdown_requested() {
                run.stats.interrupted = !last;
                if let Some(st) = closing {
                    sim_status.publish(st)?;
                }
                break;
            }
            let s = stamp(t);
            trace.mark_at("due", &s, start_ns + (t * 1e9).round() as i64);
            trace.mark("pub", &s);
            out.publish(&x, t, run.u.last().copied().unwrap_or(0.0))?;
            trace.mark("pubbed", &s);
            if let Some(st) = closing {
                sim_status.publish(st)?;
            }
            run.t.push(t);
            run.x.push([x[0], x[1], x[2], x[3]]);
            held.latency.push(None);
        }
        let u = match current_torque(&held, t, limit) {
            Some(u) => {
                if stale {
                    node.log(LogLevel::Info, format!("fresh commands again at t = {t:.3}"));
                    stale = false;
                }
                u
            }
            None => {
                starved = true;
                if t > limit {
                    stale_time += dt;
                    if !stale {
                        run.stats.timeouts += 1;
                        node.log(
                            LogLevel::Warn,
                            format!("command timeout at t = {t:.3} (stale > {limit} s): applying zero torque"),
                        );
                        stale = true;
                    }
                }
                0.0
            }
        };
        u_sum += u;
        x = plant.step(t, &x, u, dt)?;
        j += 1;
    }
    run.latency_us = RoundTrip::of(held.latency.iter().flatten().map(|l| l * 1e6).collect());
    Ok(x)
}

/// The held torque at time t, None when there is none or it is stale (answers a state older than `limit`).
fn current_torque(held: &Held, t: f64, limit: f64) -> Option<f64> {
    held.cmd.filter(|(_, s)| t - s <= limit + 1e-9).map(|(u, _)| u)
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
        let rt = SimulatorSettings { timing: Timing::Realtime, ..Default::default() };
        assert_eq!((rt.publish_every().unwrap(), rt.steps(), rt.stale_limit()), (20, Some(500), 3.0 * 0.02));
        let fast = SimulatorSettings { rate: Some(100.0), ..rt.clone() };
        assert_eq!((fast.publish_every().unwrap(), fast.steps()), (10, Some(1000)));
        for bad in [
            SimulatorSettings { rate: Some(0.0), ..rt.clone() },
            SimulatorSettings { rate: Some(33.0), ..rt.clone() },
            SimulatorSettings { stale_periods: -1.0, ..rt.clone() },
            SimulatorSettings { stale_periods: f64::INFINITY, ..rt.clone() },
            SimulatorSettings { realtime_step: 0.0, ..rt.clone() },
        ] {
            let e = bad.validate().unwrap_err().to_string();
            assert!(["rate", "stale_periods", "realtime_step"].iter().any(|f| e.contains(f)), "{e}");
        }
        let s: SimulatorSettings =
            toml::from_str("period = 0.01\ntiming = \"realtime\"\n[integrator]\nkind = \"rk4\"\nsubsteps = 4\n")
                .unwrap();
        assert_eq!(s.timing, Timing::Realtime);
        assert!(toml::from_str::<SimulatorSettings>("nonsense = 1").is_err());
    }
}
