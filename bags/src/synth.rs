//! Recording an in-process run as the DDS graph would publish it.
//!
//! [`record_trajectory`] writes a simulated [`Trajectory`] into a bag with
//! the topics the node graph uses: `/joint_states` (JointState, names
//! `shoulder`/`elbow`, effort = [0, u] the applied torque), `/clock`,
//! `/acrobot/effort` (Float64), `/<controller>/status` (ControllerStatus) and
//! `/hybrid/status` (HybridStatus). Sample k is stamped t_k (simulation time)
//! and logged at `base_ns + t_k·10⁹`. Used by the tests, the benchmarks and the
//! report when a run was made in-process; DDS runs are recorded by the
//! recorder node from the wire instead.
//!
//! [`RunMeta`] is the set of MCAP metadata records every run carries.

use std::collections::BTreeMap;

use acrobot_msgs::{Clock, ControllerStatus, Float64, Header, HybridStatus, JointState, RosMessage, Time};
use acrobot_sim::{AcrobotParams, Trajectory};

use crate::error::{BagError, BagResult};
use crate::reader::params_metadata;
use crate::writer::{BagSummary, BagWriter, TopicSpec};

/// The run's metadata records (MCAP `Metadata`).
#[derive(Clone, Debug, Default)]
pub struct RunMeta {
    /// Scenario name (`run.scenario`; the reader's run label).
    pub scenario: String,
    /// Scenario file path and text (record `scenario`).
    pub scenario_file: String,
    pub scenario_text: String,
    /// Node parameters per node as JSON (record `node_parameters`).
    pub node_parameters: BTreeMap<String, String>,
    /// Plant parameters (record `plant_parameters`).
    pub params: AcrobotParams,
    /// Controller settings per controller as JSON (record `controller_settings`).
    pub controller_settings: BTreeMap<String, String>,
}

/// Write the metadata records of a run.
pub fn write_run_metadata(w: &mut BagWriter, meta: &RunMeta) -> BagResult<()> {
    let mut run = BTreeMap::new();
    run.insert("scenario".to_string(), meta.scenario.clone());
    run.insert("project_version".to_string(), env!("CARGO_PKG_VERSION").to_string());
    run.insert("recorded_utc".to_string(), crate::writer::utc_stamp(crate::writer::now_ns()));
    w.write_metadata("run", run)?;
    let mut sc = BTreeMap::new();
    sc.insert("name".to_string(), meta.scenario.clone());
    sc.insert("file".to_string(), meta.scenario_file.clone());
    sc.insert("toml".to_string(), meta.scenario_text.clone());
    w.write_metadata("scenario", sc)?;
    w.write_metadata("plant_parameters", params_metadata(&meta.params))?;
    w.write_metadata("node_parameters", meta.node_parameters.clone())?;
    w.write_metadata("controller_settings", meta.controller_settings.clone())?;
    Ok(())
}

fn spec<T: RosMessage>(topic: &str) -> TopicSpec {
    TopicSpec::new(topic, T::ROS_TYPE, T::DEFINITION)
}

fn stamp(t: f64) -> Time {
    Time::from_secs_f64(t).unwrap_or_default()
}

fn cdr<T: RosMessage>(m: &T) -> BagResult<Vec<u8>> {
    acrobot_msgs::to_cdr(m).map_err(|e| BagError::InvalidSettings(format!("cannot encode {}: {e}", T::ROS_TYPE)))
}

/// A JointState for state x and applied torque u at time t.
pub fn joint_state(t: f64, x: &acrobot_sim::State, u: f64) -> JointState {
    JointState {
        header: Header::new(stamp(t), ""),
        name: vec!["shoulder".into(), "elbow".into()],
        position: vec![x[0], x[1]],
        velocity: vec![x[2], x[3]],
        effort: vec![0.0, u],
    }
}

/// Record `traj` (controller `controller`) into `w`, starting at log time `base_ns`, then finish.
pub fn record_trajectory(
    mut w: BagWriter,
    traj: &Trajectory,
    controller: &str,
    meta: &RunMeta,
    base_ns: u64,
) -> BagResult<BagSummary> {
    write_run_metadata(&mut w, meta)?;
    let js = w.add_topic(&spec::<JointState>("/joint_states"))?;
    let clock = w.add_topic(&spec::<Clock>("/clock"))?;
    let eff = w.add_topic(&spec::<Float64>("/acrobot/effort"))?;
    let st = w.add_topic(&spec::<ControllerStatus>(&format!("/{controller}/status")))?;
    let hy = w.add_topic(&spec::<HybridStatus>("/hybrid/status"))?;
    let ns = |t: f64| base_ns + (t.max(0.0) * 1e9).round() as u64;
    let mut switches = 0u32;
    let mut last_switch = Time::default();
    for k in 0..traj.t.len() {
        let t = traj.t[k];
        let u_applied = traj.u.get(k).or(traj.u.last()).copied().unwrap_or(0.0);
        w.write(clock, ns(t), ns(t), &cdr(&Clock { clock: stamp(t) })?)?;
        w.write(js, ns(t), ns(t), &cdr(&joint_state(t, &traj.x[k], u_applied))?)?;
        if k < traj.u.len() {
            let c = traj.controls.get(k);
            let mode = c.map_or(acrobot_sim::Mode::Other, |c| c.mode);
            let tc = ns(t) + 100_000;
            let status_name = c.map_or("not_applicable", |c| c.status.as_str());
            let s = ControllerStatus {
                header: Header::new(stamp(t), ""),
                controller: controller.to_string(),
                mode: mode.to_string(),
                effort: traj.u[k],
                state_stamp: stamp(t),
                seq: k as u64,
                solve_time: c.map_or(0.0, |c| c.solve_time_s),
                solver_status: ControllerStatus::solver_status_code(status_name).unwrap_or(0),
                solver_status_name: status_name.to_string(),
            };
            w.write(st, tc, tc, &cdr(&s)?)?;
            if k > 0 && traj.controls.get(k - 1).map(|p| p.mode) != Some(mode) {
                switches += 1;
                last_switch = stamp(t);
            }
            let h = HybridStatus {
                header: Header::new(stamp(t), ""),
                mode: mode.to_string(),
                active_candidate: controller.to_string(),
                effort: traj.u[k],
                state_stamp: stamp(t),
                switch_count: switches,
                last_switch_stamp: last_switch,
                candidates: vec![controller.to_string()],
                candidate_age: vec![0.0],
                candidate_stale: vec![false],
                fallback: false,
                fallback_reason: 0,
                fallback_detail: String::new(),
            };
            w.write(hy, tc, tc, &cdr(&h)?)?;
            w.write(eff, tc + 1000, tc + 1000, &cdr(&Float64 { data: traj.u[k] })?)?;
        }
    }
    w.finish()
}
