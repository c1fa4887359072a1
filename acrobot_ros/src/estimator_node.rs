//! The state estimator node: [`acrobot_control::estimator::StateEstimator`] in front of a graph's
//! controllers.
//!
//! Subscribes the measured state (`state_topic`, default `/joint_states`) and publishes, for every
//! new stamp, the estimate x̃_k as a `sensor_msgs/JointState` on `estimate_topic` (default
//! `/estimated/joint_states`): the same header (stamp), names and efforts, with the positions and
//! velocities replaced by x̃_k. The controllers and the switcher of the robust hybrid subscribe it
//! (their `state_topic`), so they all act on one estimate, as the in-process
//! [`acrobot_control::estimator::Estimated`] wrapper makes the whole hybrid act on it.
//!
//! **The torques the estimator predicts with.** In process, `Estimated` records the hybrid's
//! (finite, clamped) torque u_k after answering x_k. Here the node takes it from the next
//! measurement: the simulator's joint state k + 1 carries in `effort[elbow]` the torque held over
//! [t_k, t_{k+1}] — the switcher's command after the simulator's own rule (non-finite → 0, clamp to
//! ±u_max), which is the in-process torque whenever the hybrid's u_max is the simulator's. So for
//! every new stamp the node calls, in this order,
//!
//! ```text
//! record(t_{k−1}, effort_k[elbow])      (skipped for the first state)
//! x̃_k = update(t_k, y_k)
//! ```
//!
//! which is the in-process call sequence (update(t_{k−1}), record(t_{k−1}, u_{k−1}), update(t_k))
//! shifted by one call; the estimator's state is the same before every `update`, so lockstep runs
//! are bit-identical to the in-process hybrid.
//!
//! **Real time**: like the controllers, the node estimates only the newest state waiting
//! ([`crate::node::TypedSubscription::recv_next`]); for each state skipped it still records the torque
//! that state reports (`record(t_{m−1}, effort_m[elbow])`, in order), so the next `update` predicts
//! over the gap with the torques the plant had. Skipped states are counted (`skipped`).
//!
//! Time: as in [`crate::controller_node`] (lockstep: t = round(stamp/period)·period). A repeated
//! stamp (a lockstep re-send) is answered from the cache without touching the estimator. A
//! malformed JointState is passed on unchanged (the readers reject it and answer their safe
//! fallback, counted in `invalid_states`; a non-finite value breaks the message's rules); a
//! measurement the estimator rejects ([`StateEstimator::update`] = `None`, e.g. at a non-finite
//! time) is passed on unchanged too and counted in `rejected`.

use std::time::{Duration, Instant};

use acrobot_control::estimator::StateEstimator;
use acrobot_msgs::{JointState, Time};
use serde::{Deserialize, Serialize};

use crate::controller_node::state_of;
use crate::error::{Result, RosError};
use crate::names;
use crate::node::{parameters_of, LogLevel, RosNode};
use crate::params::ParamSpec;
use crate::qos;
use crate::settings::{finite_pos, Timing};
use crate::stamp::lockstep_time;

/// The default topic of the estimated joint state.
pub const ESTIMATED_JOINT_STATES: &str = "/estimated/joint_states";

/// Settings of an estimator node (its parameters, besides [`crate::nodes::EstimatorNodeParams`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorNodeSettings {
    /// Control period [s] (lockstep time recovery and the estimator's command spacing).
    pub period: f64,
    pub timing: Timing,
    /// The measured state.
    pub state_topic: String,
    /// The estimate.
    pub estimate_topic: String,
    /// Stop after this many seconds without any state (0 = never) [s].
    pub idle_exit: f64,
}

impl Default for EstimatorNodeSettings {
    fn default() -> Self {
        Self {
            period: 0.02,
            timing: Timing::Lockstep,
            state_topic: names::JOINT_STATES.into(),
            estimate_topic: ESTIMATED_JOINT_STATES.into(),
            idle_exit: 0.0,
        }
    }
}

impl EstimatorNodeSettings {
    pub fn validate(&self) -> Result<()> {
        finite_pos("estimator", "period", self.period)?;
        if !(self.idle_exit.is_finite() && self.idle_exit >= 0.0) {
            return Err(RosError::Settings {
                node: "estimator".into(),
                reason: format!("idle_exit = {} must be >= 0", self.idle_exit),
            });
        }
        names::dds_topic_name(&self.state_topic)?;
        names::dds_topic_name(&self.estimate_topic)?;
        if self.state_topic == self.estimate_topic {
            return Err(RosError::Settings {
                node: "estimator".into(),
                reason: format!(
                    "estimate_topic = state_topic = {}: the estimate needs its own topic",
                    self.state_topic
                ),
            });
        }
        Ok(())
    }
}

/// Counters of an estimator node run.
#[derive(Clone, Debug, Default, Serialize)]
pub struct EstimatorNodeStats {
    pub answered: u64,
    /// Real time: queued states not estimated because a newer one was waiting (their torques are
    /// still recorded).
    pub skipped: u64,
    pub repeated: u64,
    /// Malformed joint states passed on unchanged.
    pub invalid_states: u64,
    /// Measurements the estimator rejected (no estimate yet), passed on unchanged.
    pub rejected: u64,
    pub undecodable: u64,
}

/// The elbow torque a joint state reports (0 when it has none or it is not finite: what the
/// simulator applied for a rejected command).
fn applied_torque(js: &JointState) -> f64 {
    let u = js.index_of(names::JOINT_NAMES[1]).ok().and_then(|j| js.effort.get(j).copied()).unwrap_or(0.0);
    if u.is_finite() {
        u
    } else {
        0.0
    }
}

/// `js` with the positions and velocities of the two joints set to `x`.
fn with_state(js: &JointState, x: &acrobot_sim::State) -> JointState {
    let mut out = js.clone();
    for (k, joint) in names::JOINT_NAMES.iter().enumerate() {
        if let Ok(i) = js.index_of(joint) {
            out.position[i] = x[k];
            out.velocity[i] = x[k + 2];
        }
    }
    out
}

/// One new measurement: record the previous period's torque, estimate, and the message to publish.
fn estimate(
    estimator: &mut StateEstimator,
    previous_t: Option<f64>,
    t: f64,
    js: &JointState,
    stats: &mut EstimatorNodeStats,
) -> std::result::Result<JointState, String> {
    if let Some(tp) = previous_t {
        estimator.record(tp, applied_torque(js));
    }
    let y = match state_of(js) {
        Ok(y) => y,
        Err(e) => {
            stats.invalid_states += 1;
            return Err(format!("invalid state at t = {t}: {e}"));
        }
    };
    match estimator.update(t, &y) {
        Some(x) => Ok(with_state(js, &x)),
        None => {
            stats.rejected += 1;
            Err(format!("t = {t}: the estimator rejected the measurement; passed on unchanged"))
        }
    }
}

/// Real time: the states skipped behind the newest one. Their torques were applied all the same:
/// record them in order (`record(t_{m−1}, effort_m)`), so the next update's prediction over the
/// longer gap integrates the torques the plant had; `previous_t` becomes the last skipped time.
fn record_skipped(
    estimator: &mut StateEstimator,
    previous_t: &mut Option<f64>,
    skipped: &mut Vec<JointState>,
    stats: &mut EstimatorNodeStats,
) {
    for m in skipped.drain(..) {
        if let Some(tp) = *previous_t {
            estimator.record(tp, applied_torque(&m));
        }
        *previous_t = Some(m.header.stamp.as_secs_f64());
        stats.skipped += 1;
    }
}

/// Run `estimator` as node `node_name` until SIGINT/SIGTERM (or `idle_exit`); `spec` holds the
/// node's parameters (all read-only: the estimator's state depends on every one of them).
pub fn run_estimator_node(
    node_name: &str,
    estimator: &mut StateEstimator,
    settings: &EstimatorNodeSettings,
    spec: ParamSpec,
) -> Result<EstimatorNodeStats> {
    settings.validate()?;
    let (mut node, _inbox) = RosNode::with_parameters(node_name, "/", spec)?;
    let state_sub = node.subscription::<JointState>(&settings.state_topic, qos::state_reader())?;
    let estimate_pub = node.publisher::<JointState>(&settings.estimate_topic, qos::state())?;
    node.log(LogLevel::Info, format!("estimator: {} -> {}", settings.state_topic, settings.estimate_topic));
    let mut stats = EstimatorNodeStats::default();
    let mut cache: Option<(Time, JointState)> = None;
    let mut previous_t: Option<f64> = None;
    let mut last_state = Instant::now();
    let mut trace = crate::trace::HopTrace::from_env(node_name);
    let realtime = settings.timing == Timing::Realtime;
    let mut behind: Vec<JointState> = Vec::new();
    while !node.shutdown_requested() {
        // Real time: estimate the newest state only (the receive helper the controllers use).
        let js = match state_sub.recv_next(Duration::from_millis(100), realtime, |m| behind.push(m)) {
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
        record_skipped(estimator, &mut previous_t, &mut behind, &mut stats);
        let out = match &cache {
            Some((cs, out)) if *cs == s => {
                stats.repeated += 1;
                out.clone()
            }
            _ => {
                let t = match settings.timing {
                    Timing::Lockstep => lockstep_time(&s, settings.period).unwrap_or(s.as_secs_f64()),
                    Timing::Realtime => s.as_secs_f64(),
                };
                let out = estimate(estimator, previous_t, t, &js, &mut stats).unwrap_or_else(|e| {
                    node.log(LogLevel::Warn, e);
                    js.clone()
                });
                previous_t = Some(t);
                stats.answered += 1;
                cache = Some((s, out.clone()));
                out
            }
        };
        estimate_pub.publish(out)?;
        trace.mark("sent", &s);
    }
    node.log(LogLevel::Info, format!("stopped: {}", serde_json::to_string(&stats).unwrap_or_default()));
    Ok(stats)
}

/// The parameters of an estimator node: its settings and the estimator's, all read-only
/// ([`crate::params::estimator_rules`]).
pub fn estimator_spec(settings: &EstimatorNodeSettings, params: &crate::nodes::EstimatorNodeParams) -> ParamSpec {
    crate::params::estimator_rules(ParamSpec::new(parameters_of(settings)).declare(parameters_of(params)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use acrobot_control::estimator::EstimatorSettings;
    use acrobot_msgs::Header;
    use acrobot_sim::{AcrobotParams, State};

    fn js(x: [f64; 4], u: f64) -> JointState {
        JointState {
            header: Header::default(),
            name: vec!["shoulder".into(), "elbow".into()],
            position: vec![x[0], x[1]],
            velocity: vec![x[2], x[3]],
            effort: vec![0.0, u],
        }
    }

    #[test]
    fn the_node_step_is_the_in_process_wrapper_step() {
        let (p, s) = (AcrobotParams::default(), EstimatorSettings::default());
        let mut node_est = StateEstimator::new(p, s).unwrap();
        let mut ref_est = StateEstimator::new(p, s).unwrap();
        let mut stats = EstimatorNodeStats::default();
        let ys = [[0.1, -0.2, 0.7, 0.3], [0.12, -0.19, 0.9, 0.1], [0.15, -0.17, 1.1, -0.2], [0.19, -0.16, 1.0, 0.0]];
        let us: [f64; 4] = [1.5, -7.0, 2.0, 0.0];
        let mut prev = None;
        for (k, y) in ys.iter().enumerate() {
            let t = k as f64 * 0.02;
            // The simulator reports the torque held over the last period, clamped to ±5.
            let held = if k == 0 { 0.0 } else { us[k - 1].clamp(-5.0, 5.0) };
            let out = estimate(&mut node_est, prev, t, &js(*y, held), &mut stats).unwrap();
            prev = Some(t);
            let x = ref_est.update(t, &State::from(*y)).unwrap();
            ref_est.record(t, us[k]);
            let got = state_of(&out).unwrap();
            for i in 0..4 {
                assert_eq!(got[i].to_bits(), x[i].to_bits(), "step {k} component {i}");
            }
            assert_eq!(out.effort, vec![0.0, held]);
        }
        assert_eq!(stats.rejected + stats.invalid_states, 0);
    }

    #[test]
    fn skipped_states_record_their_torques() {
        // The node sees y0, skips y1 (queued behind y2), estimates y2; the estimator must hold
        // exactly the commands of a run that saw all three: record(t0, u01), record(t1, u12).
        let (p, s) = (AcrobotParams::default(), EstimatorSettings::default());
        let mut node_est = StateEstimator::new(p, s).unwrap();
        let mut all_est = StateEstimator::new(p, s).unwrap();
        let ys = [[0.1, -0.2, 0.7, 0.3], [0.12, -0.19, 0.9, 0.1], [0.15, -0.17, 1.1, -0.2]];
        let held = [0.0, 1.5, -2.0];
        let at = |k: usize| {
            let mut m = js(ys[k], held[k]);
            m.header.stamp = crate::stamp::stamp(k as f64 * 0.02);
            m
        };
        let mut stats = EstimatorNodeStats::default();
        let mut prev = None;
        estimate(&mut node_est, prev, 0.0, &at(0), &mut stats).unwrap();
        prev = Some(0.0);
        record_skipped(&mut node_est, &mut prev, &mut vec![at(1)], &mut stats);
        assert_eq!((prev, stats.skipped), (Some(0.02), 1));
        let got = state_of(&estimate(&mut node_est, prev, 0.04, &at(2), &mut stats).unwrap()).unwrap();
        all_est.update(0.0, &State::from(ys[0])).unwrap();
        all_est.record(0.0, held[1]);
        all_est.record(0.02, held[2]);
        let want = all_est.update(0.04, &State::from(ys[2])).unwrap();
        for i in 0..4 {
            assert_eq!(got[i].to_bits(), want[i].to_bits(), "component {i}");
        }
        // Not recording the skipped torque (the old behaviour) gives another estimate.
        let mut lossy = StateEstimator::new(p, s).unwrap();
        lossy.update(0.0, &State::from(ys[0])).unwrap();
        lossy.record(0.0, held[2]);
        assert_ne!(lossy.update(0.04, &State::from(ys[2])).unwrap(), want);
    }

    #[test]
    fn bad_input_is_passed_on_and_counted() {
        let mut est = StateEstimator::new(AcrobotParams::default(), EstimatorSettings::default()).unwrap();
        let mut stats = EstimatorNodeStats::default();
        let mut broken = js([0.0; 4], 0.0);
        broken.velocity.clear();
        assert!(estimate(&mut est, None, 0.0, &broken, &mut stats).is_err());
        // A non-finite value breaks the message's rules (`JointState::validate`).
        assert!(estimate(&mut est, None, 0.0, &js([f64::NAN, 0.0, 0.0, 0.0], 0.0), &mut stats).is_err());
        // A non-finite time (no lockstep stamp) is the estimator's to reject.
        assert!(estimate(&mut est, None, f64::NAN, &js([0.0; 4], 0.0), &mut stats).is_err());
        assert_eq!((stats.invalid_states, stats.rejected), (2, 1));
        assert_eq!(applied_torque(&js([0.0; 4], f64::NAN)), 0.0);
        let d = EstimatorNodeSettings::default();
        for (s, field) in [
            (EstimatorNodeSettings { period: 0.0, ..d.clone() }, "period"),
            (EstimatorNodeSettings { idle_exit: -1.0, ..d.clone() }, "idle_exit"),
            (EstimatorNodeSettings { estimate_topic: names::JOINT_STATES.into(), ..d.clone() }, "estimate_topic"),
        ] {
            let msg = s.validate().unwrap_err().to_string();
            assert!(msg.contains(field), "{msg} does not name {field}");
        }
    }
}
