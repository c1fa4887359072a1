//! The hybrid switcher node: the switching logic over DDS.
//!
//! Subscribes the state (`/joint_states`) and the candidates' status topics
//! (`/<candidate>/status`, `acrobot_msgs/ControllerStatus`, whose `effort` is
//! the value the candidate published on `/<candidate>/effort` and whose
//! `state_stamp` names the state it answers — using the status instead of the
//! bare Float64 is what lets the switcher match answers to states). Publishes
//! `/acrobot/effort` (Float64), `/acrobot/status` (ControllerStatus, the
//! lockstep companion the simulator waits for) and `/hybrid/status`
//! (`acrobot_msgs/HybridStatus`).
//!
//! Per state k (stamp s_k, time t_k): wait up to `candidate_wait` for every
//! candidate's answer to s_k; a candidate is *available* when its latest
//! answer is finite and not older than `stale_after` relative to t_k (an
//! answer to s_k has age 0). The [`ModeLogic`] (in the `acrobot` CLI: the same
//! `acrobot_control::hybrid::Switcher` the in-process `HybridController`
//! drives) then picks the mode and candidate; the applied torque is that
//! candidate's effort clamped to ±`u_max`. If the chosen candidate is
//! unavailable the switcher applies the safe fallback, **zero torque**, and
//! says so (`fallback = true`, `fallback_reason` STALE / MISSING / NON_FINITE,
//! a readable `fallback_detail`). In lockstep `candidate_wait` is long (every
//! candidate answers every state), so the decision and the torque equal the
//! in-process hybrid's; in real time it is a fraction of the period, and (`wait_needed_only`, the
//! default) the switcher waits only for the candidate the rule will pick ([`ModeLogic::needs`]: the
//! rule on a copy of its state, every candidate available); the others' latest answers count while
//! they are fresh (`stale_after`). So the command goes out as soon as the one answer it applies has
//! arrived, not after the slower of the candidates.
//!
//! **Start-up**: the switcher subscribes its inputs, then waits (at most
//! `candidate_discovery_timeout`) until every candidate's status topic has a matched writer, and
//! only then creates its command writers. The simulator waits for the command writer before its
//! first state, so the first state finds the switcher matched to its candidates (the start-up race
//! of a lossy two-host link: a switcher that had not yet discovered a candidate answered its first
//! states with the MISSING fallback). A candidate that never appears is logged and counted as
//! missing, as before.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use acrobot_msgs::{ControllerStatus, Float64, Header, HybridStatus, JointState, Time};
use acrobot_sim::State;
use serde::{Deserialize, Serialize};

use crate::controller_node::state_of;
use crate::error::{Result, RosError};
use crate::names;
use crate::node::LogLevel;
use crate::node::{parameters_of, RosNode};
use crate::params::{LiveParameters, ParamSpec};
use crate::qos;
use crate::settings::{finite_pos, Timing};
use crate::stamp::lockstep_time;
use crate::trace::HopTrace;
use ros2_client::ParameterValue;

/// The decision a switching rule makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decision {
    /// Hybrid mode name, e.g. `swingup`.
    pub mode: acrobot_sim::Mode,
    /// Index of the candidate whose effort applies.
    pub candidate: usize,
}

/// A switching rule over named candidates.
pub trait ModeLogic: Send {
    /// Decide at (t, x); `available[i]` tells whether candidate i has a usable answer.
    fn decide(&mut self, t: f64, x: &State, available: &[bool]) -> Decision;
    /// Mode switches so far and the time of the last one.
    fn switches(&self) -> (u32, Option<f64>);
    /// The candidate [`Self::decide`] would pick at (t, x) with every candidate available, without
    /// changing the rule's state; None = unknown (the switcher then waits for every candidate).
    fn needs(&self, _t: f64, _x: &State) -> Option<usize> {
        None
    }
    /// The live-parameter hook ([`crate::params::LiveParameters`]), called between two decisions.
    fn set_parameters(&mut self, _changes: &[(String, ParameterValue)]) -> std::result::Result<(), String> {
        Err("this switching rule has no live parameters".into())
    }
}

struct LogicParams<'a>(&'a mut dyn ModeLogic);

impl LiveParameters for LogicParams<'_> {
    fn set_parameters(&mut self, changes: &[(String, ParameterValue)]) -> std::result::Result<(), String> {
        self.0.set_parameters(changes)
    }
}

/// Switcher settings (node parameters).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SwitcherNodeSettings {
    pub period: f64,
    pub timing: Timing,
    /// Candidate node names, in the order the mode logic indexes them (e.g. `["mpc", "lqr"]`).
    pub candidates: Vec<String>,
    /// Status topics of the candidates (empty → `/<candidate>/status`).
    pub candidate_status_topics: Vec<String>,
    /// Wait this long for all candidates' answers to a state [s] (lockstep: long; real time: < period).
    pub candidate_wait: f64,
    /// Real time: wait only for the candidate the rule needs ([`ModeLogic::needs`]) instead of all of
    /// them (lockstep always waits for all).
    pub wait_needed_only: bool,
    /// Before creating its command writers, wait at most this long for a writer on every
    /// candidate's status topic [s] (the simulator waits for the command writer, so the first state
    /// finds the candidates matched); on timeout the switcher logs the missing ones and runs (their
    /// answers count as missing).
    pub candidate_discovery_timeout: f64,
    /// An answer older than this (relative to the state's time) is stale [s].
    pub stale_after: f64,
    pub u_max: f64,
    pub state_topic: String,
    pub effort_topic: String,
    pub status_topic: String,
    pub hybrid_status_topic: String,
}

impl Default for SwitcherNodeSettings {
    fn default() -> Self {
        Self {
            period: 0.02,
            timing: Timing::Lockstep,
            candidates: vec!["mpc".into(), "lqr".into()],
            candidate_status_topics: Vec::new(),
            candidate_wait: 5.0,
            wait_needed_only: true,
            candidate_discovery_timeout: 10.0,
            stale_after: 0.05,
            u_max: 5.0,
            state_topic: names::JOINT_STATES.into(),
            effort_topic: names::EFFORT.into(),
            status_topic: names::EFFORT_STATUS.into(),
            hybrid_status_topic: names::HYBRID_STATUS.into(),
        }
    }
}

impl SwitcherNodeSettings {
    pub fn validate(&self) -> Result<()> {
        let n = "switcher";
        finite_pos(n, "period", self.period)?;
        finite_pos(n, "candidate_wait", self.candidate_wait)?;
        finite_pos(n, "candidate_discovery_timeout", self.candidate_discovery_timeout)?;
        finite_pos(n, "stale_after", self.stale_after)?;
        finite_pos(n, "u_max", self.u_max)?;
        if self.candidates.is_empty() {
            return Err(RosError::Settings { node: n.into(), reason: "no candidates".into() });
        }
        if !self.candidate_status_topics.is_empty() && self.candidate_status_topics.len() != self.candidates.len() {
            return Err(RosError::Settings {
                node: n.into(),
                reason: "candidate_status_topics must be empty or one per candidate".into(),
            });
        }
        for t in self.status_topics().iter().chain([
            &self.state_topic,
            &self.effort_topic,
            &self.status_topic,
            &self.hybrid_status_topic,
        ]) {
            names::dds_topic_name(t)?;
        }
        Ok(())
    }

    /// The status topic of each candidate.
    pub fn status_topics(&self) -> Vec<String> {
        if self.candidate_status_topics.is_empty() {
            self.candidates.iter().map(|c| format!("/{c}/status")).collect()
        } else {
            self.candidate_status_topics.clone()
        }
    }
}

/// Counters of a switcher run.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SwitcherStats {
    pub decisions: u64,
    /// Real time: queued states skipped because a newer one was waiting.
    pub skipped: u64,
    pub fallbacks: u64,
    pub repeated: u64,
    pub invalid_states: u64,
    pub undecodable: u64,
}

/// Why the chosen candidate could not be used.
fn unavailable_reason(latest: Option<&ControllerStatus>, t: f64, stale_after: f64) -> Option<(u8, String)> {
    match latest {
        None => Some((HybridStatus::REASON_MISSING, "no answer yet".into())),
        Some(st) if !st.effort.is_finite() => Some((HybridStatus::REASON_NON_FINITE, format!("effort {}", st.effort))),
        Some(st) => {
            let age = t - st.state_stamp.as_secs_f64();
            if age > stale_after + 1e-9 {
                Some((HybridStatus::REASON_STALE, format!("latest answer {age:.3} s old (> {stale_after} s)")))
            } else {
                None
            }
        }
    }
}

/// The trace event of candidate i's answer ([`crate::trace`]).
fn cand_event(i: usize) -> &'static str {
    ["cand0", "cand1", "cand2", "cand3"].get(i).copied().unwrap_or("candN")
}

/// Wait (bounded by `candidate_discovery_timeout`) until every candidate's status topic has a
/// writer; log the ones still missing after it.
fn wait_for_candidates(node: &RosNode, settings: &SwitcherNodeSettings, topics: &[String]) {
    let limit = Duration::from_secs_f64(settings.candidate_discovery_timeout);
    let what = format!("a writer on each of {topics:?}");
    let started = Instant::now();
    match node.wait_until(limit, &what, |n| topics.iter().all(|t| n.publisher_count(t) >= 1)) {
        Ok(true) => node.log(
            LogLevel::Info,
            format!("candidates matched after {:.3} s: {:?}", started.elapsed().as_secs_f64(), settings.candidates),
        ),
        Ok(false) => {}
        Err(_) => {
            let missing: Vec<&String> = topics.iter().filter(|t| node.publisher_count(t) == 0).collect();
            node.log(
                LogLevel::Warn,
                format!("no writer on {missing:?} after {limit:?}: running; their answers count as missing"),
            );
        }
    }
}

/// Run the switcher with `logic` until SIGINT/SIGTERM; its parameters are the settings, all read-only.
pub fn run_switcher_node(
    node_name: &str,
    logic: &mut dyn ModeLogic,
    settings: &SwitcherNodeSettings,
) -> Result<SwitcherStats> {
    run_live_switcher_node(node_name, logic, settings, ParamSpec::new(parameters_of(settings)))
}

/// [`run_switcher_node`] with the node's parameter rules `spec`: accepted live sets reach
/// [`ModeLogic::set_parameters`] between two decisions.
pub fn run_live_switcher_node(
    node_name: &str,
    logic: &mut dyn ModeLogic,
    settings: &SwitcherNodeSettings,
    spec: ParamSpec,
) -> Result<SwitcherStats> {
    settings.validate()?;
    let (mut node, inbox) = RosNode::with_parameters(node_name, "/", spec)?;
    let state_sub = node.subscription::<JointState>(&settings.state_topic, qos::state_reader())?;
    let topics = settings.status_topics();
    let mut cand_subs = Vec::new();
    for t in &topics {
        cand_subs.push(node.subscription::<ControllerStatus>(t, qos::command())?);
    }
    wait_for_candidates(&node, settings, &topics);
    let effort_pub = node.publisher::<Float64>(&settings.effort_topic, qos::command())?;
    let status_pub = node.publisher::<ControllerStatus>(&settings.status_topic, qos::command())?;
    let hybrid_pub = node.publisher::<HybridStatus>(&settings.hybrid_status_topic, qos::command())?;
    node.log(LogLevel::Info, format!("switcher over {:?}", settings.candidates));
    let realtime = settings.timing == Timing::Realtime;
    let mut trace = crate::trace::HopTrace::from_env(node_name);
    let n = settings.candidates.len();
    let mut latest: Vec<Option<ControllerStatus>> = vec![None; n];
    let mut stats = SwitcherStats::default();
    let mut cache: HashMap<Time, (ControllerStatus, HybridStatus, f64)> = HashMap::new();
    let mut last_stamp: Option<Time> = None;
    let drain = |latest: &mut Vec<Option<ControllerStatus>>, stats: &mut SwitcherStats, trace: &mut HopTrace| {
        for (i, sub) in cand_subs.iter().enumerate() {
            loop {
                match sub.take() {
                    Ok(Some(st)) => {
                        trace.mark(cand_event(i), &st.state_stamp);
                        let newer = latest[i].as_ref().is_none_or(|l| st.state_stamp >= l.state_stamp);
                        if newer {
                            latest[i] = Some(st);
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        stats.undecodable += 1;
                        node.log(LogLevel::Error, format!("{e}"));
                    }
                }
            }
        }
    };
    while !node.shutdown_requested() {
        for line in inbox.apply(&mut LogicParams(&mut *logic)) {
            node.log(LogLevel::Info, line);
        }
        // Real time: decide on the newest state (queued older ones are skipped, counted).
        let js = match state_sub.recv_next(Duration::from_millis(100), realtime, |_| stats.skipped += 1) {
            Ok(Some(js)) => js,
            Ok(None) => {
                drain(&mut latest, &mut stats, &mut trace);
                continue;
            }
            Err(e) => {
                stats.undecodable += 1;
                node.log(LogLevel::Error, format!("{e}"));
                continue;
            }
        };
        let s = js.header.stamp;
        trace.mark("recv", &s);
        if last_stamp == Some(s) {
            if let Some((cs, hs, u)) = cache.get(&s) {
                stats.repeated += 1;
                effort_pub.publish(Float64 { data: *u })?;
                status_pub.publish(cs.clone())?;
                hybrid_pub.publish(hs.clone())?;
                continue;
            }
        }
        let t = match settings.timing {
            Timing::Lockstep => lockstep_time(&s, settings.period).unwrap_or(s.as_secs_f64()),
            Timing::Realtime => s.as_secs_f64(),
        };
        // Wait for the answers to this stamp (bounded): of every candidate, or in real time of the
        // one the rule needs (the others' latest answers count while they are fresh).
        let x = state_of(&js);
        let needed = match (&x, realtime && settings.wait_needed_only) {
            (Ok(x), true) => logic.needs(t, x).filter(|i| *i < n),
            _ => None,
        };
        let start = Instant::now();
        loop {
            drain(&mut latest, &mut stats, &mut trace);
            let has = |l: &Option<ControllerStatus>| l.as_ref().is_some_and(|l| l.state_stamp >= s);
            let done = match needed {
                Some(i) => has(&latest[i]),
                None => latest.iter().all(has),
            };
            let left = Duration::from_secs_f64(settings.candidate_wait).saturating_sub(start.elapsed());
            if done || left.is_zero() || node.shutdown_requested() {
                break;
            }
            // Block on the (first) candidate still missing this stamp.
            let i = needed.unwrap_or_else(|| latest.iter().position(|l| !has(l)).unwrap_or(0));
            match cand_subs[i].recv_timeout(left.min(Duration::from_millis(100))) {
                Ok(Some(st)) => {
                    trace.mark(cand_event(i), &st.state_stamp);
                    if latest[i].as_ref().is_none_or(|l| st.state_stamp >= l.state_stamp) {
                        latest[i] = Some(st);
                    }
                }
                Ok(None) => {}
                Err(e) => {
                    stats.undecodable += 1;
                    node.log(LogLevel::Error, format!("{e}"));
                }
            }
        }
        let reasons: Vec<Option<(u8, String)>> =
            latest.iter().map(|l| unavailable_reason(l.as_ref(), t, settings.stale_after)).collect();
        let available: Vec<bool> = reasons.iter().map(Option::is_none).collect();
        let (decision, fallback) = match &x {
            Ok(x) => {
                let d = logic.decide(t, x, &available);
                let d = Decision { candidate: d.candidate.min(n - 1), ..d };
                (d, reasons[d.candidate].clone())
            }
            Err(e) => {
                stats.invalid_states += 1;
                (
                    Decision { mode: acrobot_sim::Mode::Other, candidate: 0 },
                    Some((HybridStatus::REASON_INVALID_STATE, e.clone())),
                )
            }
        };
        let chosen = latest[decision.candidate].clone();
        let (u, active, solver) = match (&fallback, &chosen) {
            (None, Some(st)) => (
                st.effort.clamp(-settings.u_max, settings.u_max),
                settings.candidates[decision.candidate].clone(),
                st.clone(),
            ),
            _ => (0.0, String::new(), ControllerStatus::default()),
        };
        if fallback.is_some() {
            stats.fallbacks += 1;
            if stats.fallbacks <= 5 || stats.fallbacks % 100 == 0 {
                node.log(
                    LogLevel::Warn,
                    format!(
                        "t = {t:.3}: fallback to zero torque ({})",
                        fallback.as_ref().map(|f| f.1.as_str()).unwrap_or("")
                    ),
                );
            }
        }
        stats.decisions += 1;
        let (switch_count, last_switch) = logic.switches();
        let header = Header { stamp: s, frame_id: String::new() };
        let hs = HybridStatus {
            header: header.clone(),
            mode: decision.mode.to_string(),
            active_candidate: active,
            effort: u,
            state_stamp: s,
            switch_count,
            last_switch_stamp: last_switch.map(crate::stamp::stamp).unwrap_or(Time::ZERO),
            candidates: settings.candidates.clone(),
            candidate_age: latest
                .iter()
                .map(|l| l.as_ref().map(|l| t - l.state_stamp.as_secs_f64()).unwrap_or(-1.0))
                .collect(),
            candidate_stale: reasons
                .iter()
                .map(|r| r.as_ref().is_some_and(|r| r.0 == HybridStatus::REASON_STALE))
                .collect(),
            fallback: fallback.is_some(),
            fallback_reason: fallback.as_ref().map(|f| f.0).unwrap_or(HybridStatus::REASON_NONE),
            fallback_detail: fallback
                .as_ref()
                .map(|f| {
                    format!(
                        "{}: {}",
                        settings.candidates.get(decision.candidate).map(String::as_str).unwrap_or("?"),
                        f.1
                    )
                })
                .unwrap_or_default(),
        };
        let (code, name) = if fallback.is_some() {
            (ControllerStatus::SOLVER_FALLBACK, "fallback".to_string())
        } else {
            (solver.solver_status, solver.solver_status_name.clone())
        };
        let cs = ControllerStatus {
            header,
            controller: node_name.to_string(),
            mode: decision.mode.to_string(),
            effort: u,
            state_stamp: s,
            seq: stats.decisions - 1,
            solve_time: solver.solve_time,
            solver_status: code,
            solver_status_name: name,
        };
        trace.mark("decided", &s);
        effort_pub.publish(Float64 { data: u })?;
        status_pub.publish(cs.clone())?;
        trace.mark("sent", &s);
        hybrid_pub.publish(hs.clone())?;
        cache.clear();
        cache.insert(s, (cs, hs, u));
        last_stamp = Some(s);
    }
    node.log(LogLevel::Info, format!("stopped: {}", serde_json::to_string(&stats).unwrap_or_default()));
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn availability_reasons() {
        assert_eq!(unavailable_reason(None, 1.0, 0.05).unwrap().0, HybridStatus::REASON_MISSING);
        let mut st = ControllerStatus { effort: 1.0, state_stamp: crate::stamp::stamp(1.0), ..Default::default() };
        assert!(unavailable_reason(Some(&st), 1.0, 0.05).is_none());
        assert_eq!(unavailable_reason(Some(&st), 1.2, 0.05).unwrap().0, HybridStatus::REASON_STALE);
        st.effort = f64::NAN;
        assert_eq!(unavailable_reason(Some(&st), 1.0, 0.05).unwrap().0, HybridStatus::REASON_NON_FINITE);
        assert!(SwitcherNodeSettings::default().validate().is_ok());
        assert!(SwitcherNodeSettings { candidates: vec![], ..Default::default() }.validate().is_err());
    }
}
