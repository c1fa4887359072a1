//! A bag turned into typed time series.
//!
//! Reads a complete MCAP (strictly: damage is a [`BagError::Corrupt`] naming
//! the file and offset, with the hint to run `acrobot bag recover`), decodes
//! every message with `acrobot_msgs::from_cdr` and collects:
//!
//! * `/joint_states` (`sensor_msgs/JointState`): time `t` (header stamp,
//!   relative to the first sample), state x = [θ1, θ2, ω1, ω2] (joints
//!   `shoulder`, `elbow`; positions then velocities) and the applied torque
//!   (the `elbow` effort, which the simulator sets to the torque it applied);
//!   repeated stamps (a lockstep simulator re-sending a pending state) count once;
//! * `/acrobot/effort` (`std_msgs/Float64`): the commanded torque, at log time;
//! * `acrobot_msgs/ControllerStatus` topics: controller, mode, solve time, solver status;
//! * `acrobot_msgs/HybridStatus` topics: hybrid mode and switch count;
//! * `acrobot_msgs/SimulatorStatus` (real time): staleness, latencies, missed deadlines;
//! * MCAP metadata records (run, scenario, plant parameters, …); the plant
//!   parameters (`plant_parameters` record, one key per field) default to the
//!   course model when absent.
//!
//! The series type ([`RunSeries`]) belongs to the study (`acrobot_study::recorded`), which
//! measures and compares recorded runs; this module fills it from a bag ([`ReadRun`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use acrobot_msgs::{ControllerStatus, Float64, HybridStatus, JointState, RosMessage, SimulatorStatus};
use acrobot_sim::{AcrobotParams, State};

pub use acrobot_study::recorded::{HybridSample, RunSeries, SimStatusSample, StatusSample};

use crate::error::{BagError, BagResult};
use crate::scan::{read_strict, Scan};

fn decode<T: RosMessage>(path: &Path, topic: &str, index: usize, log_time: u64, data: &[u8]) -> BagResult<T> {
    acrobot_msgs::from_cdr::<T>(data).map_err(|e| BagError::Decode {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        ros_type: T::ROS_TYPE.to_string(),
        index,
        log_time_ns: log_time,
        reason: e.to_string(),
    })
}

fn params_from(meta: &BTreeMap<String, BTreeMap<String, String>>) -> AcrobotParams {
    let mut p = AcrobotParams::default();
    if let Some(m) = meta.get("plant_parameters") {
        let get = |k: &str, d: f64| {
            m.get(k).and_then(|v| v.trim().parse::<f64>().ok()).filter(|v| v.is_finite()).unwrap_or(d)
        };
        let cand = AcrobotParams {
            m1: get("m1", p.m1),
            m2: get("m2", p.m2),
            l1: get("l1", p.l1),
            l2: get("l2", p.l2),
            lc1: get("lc1", p.lc1),
            lc2: get("lc2", p.lc2),
            i1: get("I1", p.i1),
            i2: get("I2", p.i2),
            g: get("g", p.g),
            b1: get("b1", p.b1),
            b2: get("b2", p.b2),
            cf1: get("cf1", p.cf1),
            cf2: get("cf2", p.cf2),
        };
        if cand.validate().is_ok() {
            p = cand;
        }
    }
    p
}

/// The `plant_parameters` metadata record for a parameter set (inverse of what the reader parses).
pub fn params_metadata(p: &AcrobotParams) -> BTreeMap<String, String> {
    [
        ("m1", p.m1),
        ("m2", p.m2),
        ("l1", p.l1),
        ("l2", p.l2),
        ("lc1", p.lc1),
        ("lc2", p.lc2),
        ("I1", p.i1),
        ("I2", p.i2),
        ("g", p.g),
    ]
    .into_iter()
    .chain([("b1", p.b1), ("b2", p.b2), ("cf1", p.cf1), ("cf2", p.cf2)].into_iter().filter(|(_, v)| *v != 0.0))
    .map(|(k, v)| (k.to_string(), format!("{v:?}")))
    .collect()
}

/// Reading a bag into the study's [`RunSeries`].
pub trait ReadRun: Sized {
    /// Read and decode a bag file (`.mcap`) or a bag directory (its first `.mcap`).
    fn read(path: &Path) -> BagResult<Self>;
    /// Decode an already scanned file.
    fn from_scan(path: &Path, scan: &Scan) -> BagResult<Self>;
}

impl ReadRun for RunSeries {
    fn read(path: &Path) -> BagResult<Self> {
        let file = resolve_mcap(path)?;
        let scan = read_strict(&file)?;
        Self::from_scan(&file, &scan)
    }

    fn from_scan(path: &Path, scan: &Scan) -> BagResult<Self> {
        let metadata: BTreeMap<String, BTreeMap<String, String>> = scan.metadata.iter().cloned().collect();
        let label = metadata
            .get("run")
            .and_then(|m| m.get("scenario").cloned())
            .or_else(|| metadata.get("scenario").and_then(|m| m.get("name").cloned()))
            .unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default());
        let mut js: Vec<(f64, State, f64)> = Vec::new();
        let mut effort_raw: Vec<(u64, f64)> = Vec::new();
        let mut status_raw: Vec<(f64, StatusSample)> = Vec::new();
        let mut hybrid_raw: Vec<(f64, HybridSample)> = Vec::new();
        let mut sim_raw: Vec<(f64, SimStatusSample)> = Vec::new();
        let mut joint_idx: Option<(usize, usize)> = None;
        for (k, m) in scan.messages.iter().enumerate() {
            let Some(ch) = scan.channel(m.channel_id) else { continue };
            let schema = scan.schemas.get(&ch.schema_id).map(|s| s.name.as_str()).unwrap_or("");
            match schema {
                s if s == JointState::ROS_TYPE && ch.topic == "/joint_states" => {
                    let msg: JointState = decode(path, &ch.topic, k, m.log_time, &m.data)?;
                    let (i1, i2) =
                        *joint_idx.get_or_insert_with(|| match (msg.index_of("shoulder"), msg.index_of("elbow")) {
                            (Ok(a), Ok(b)) => (a, b),
                            _ => (0, 1),
                        });
                    let pos = |v: &Vec<f64>, i: usize| v.get(i).copied().unwrap_or(f64::NAN);
                    let x = State::new(
                        pos(&msg.position, i1),
                        pos(&msg.position, i2),
                        pos(&msg.velocity, i1),
                        pos(&msg.velocity, i2),
                    );
                    let u = msg.effort.get(i2).or(msg.effort.last()).copied().unwrap_or(f64::NAN);
                    js.push((msg.header.stamp.as_secs_f64(), x, u));
                }
                s if s == Float64::ROS_TYPE && ch.topic == "/acrobot/effort" => {
                    let msg: Float64 = decode(path, &ch.topic, k, m.log_time, &m.data)?;
                    effort_raw.push((m.log_time, msg.data));
                }
                s if s == ControllerStatus::ROS_TYPE => {
                    let msg: ControllerStatus = decode(path, &ch.topic, k, m.log_time, &m.data)?;
                    status_raw.push((
                        msg.header.stamp.as_secs_f64(),
                        StatusSample {
                            t: 0.0,
                            topic: ch.topic.clone(),
                            controller: msg.controller,
                            mode: msg.mode,
                            solve_time_s: msg.solve_time,
                            solver_status: msg.solver_status_name,
                        },
                    ));
                }
                s if s == HybridStatus::ROS_TYPE => {
                    let msg: HybridStatus = decode(path, &ch.topic, k, m.log_time, &m.data)?;
                    hybrid_raw.push((
                        msg.header.stamp.as_secs_f64(),
                        HybridSample {
                            t: 0.0,
                            mode: msg.mode,
                            active_candidate: msg.active_candidate,
                            switch_count: msg.switch_count,
                            fallback: msg.fallback,
                        },
                    ));
                }
                s if s == SimulatorStatus::ROS_TYPE => {
                    let msg: SimulatorStatus = decode(path, &ch.topic, k, m.log_time, &m.data)?;
                    sim_raw.push((
                        msg.header.stamp.as_secs_f64(),
                        SimStatusSample {
                            t: 0.0,
                            stale: msg.stale,
                            stale_time: msg.stale_time,
                            latency: msg.latency,
                            missed_deadline: msg.missed_deadline,
                        },
                    ));
                }
                _ => {}
            }
        }
        // Keep stamp order (arrival order can differ by a sample under load).
        js.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Lockstep simulators re-send a pending state until it is answered: keep one sample per stamp.
        js.dedup_by(|b, a| a.0 == b.0);
        let t0 = js.first().map(|s| s.0).unwrap_or(0.0);
        let log0 = scan.messages.iter().map(|m| m.log_time).min().unwrap_or(0);
        let status = status_raw.into_iter().map(|(ts, mut s)| {
            s.t = ts - t0;
            s
        });
        let hybrid = hybrid_raw.into_iter().map(|(ts, mut s)| {
            s.t = ts - t0;
            s
        });
        Ok(Self {
            path: path.to_path_buf(),
            label,
            t: js.iter().map(|s| s.0 - t0).collect(),
            x: js.iter().map(|s| s.1).collect(),
            u_applied: js.iter().map(|s| s.2).collect(),
            t0,
            effort_cmd: effort_raw.into_iter().map(|(lt, u)| ((lt.saturating_sub(log0)) as f64 * 1e-9, u)).collect(),
            status: status.collect(),
            hybrid: hybrid.collect(),
            sim_status: sim_raw
                .into_iter()
                .map(|(ts, mut s)| {
                    s.t = ts - t0;
                    s
                })
                .collect(),
            params: params_from(&metadata),
            metadata,
            counts: scan.counts(),
        })
    }
}

/// A `.mcap` path, or the first `.mcap` listed in a bag directory.
pub fn resolve_mcap(path: &Path) -> BagResult<PathBuf> {
    if path.is_dir() {
        let mut found: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| BagError::from_io(path, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        found.sort();
        return found.into_iter().next().ok_or_else(|| BagError::MissingData {
            path: path.to_path_buf(),
            reason: "bag directory holds no .mcap file".into(),
        });
    }
    if !path.exists() {
        return Err(BagError::from_io(path, std::io::Error::from(std::io::ErrorKind::NotFound)));
    }
    Ok(path.to_path_buf())
}

/// The run has joint states (else a [`BagError::MissingData`] naming the file).
pub fn require_states(run: &RunSeries) -> BagResult<()> {
    if run.t.is_empty() {
        return Err(BagError::MissingData {
            path: run.path.clone(),
            reason: "no sensor_msgs/msg/JointState messages on /joint_states".into(),
        });
    }
    Ok(())
}
