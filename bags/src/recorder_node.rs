//! The recorder node: every topic of a scenario, raw CDR from DDS into MCAP.
//!
//! Started by the launcher (`acrobot node recorder`, kind `recorder`, first of
//! all nodes) with the injected parameters `topics` (`{name, type, qos}` with
//! `qos` = `state` | `command` | `rosout` | `description`, the profile the topic's writer offers, see
//! `acrobot_ros::qos`), `run_dir` and `scenario_file`. It opens one
//! [`acrobot_ros::raw::RawSubscription`] per topic — Reliable, KeepLast with a
//! deep history ([`READER_DEPTH`]; history is not a request/offered policy, so
//! it matches the KeepLast(10) writers). Not KeepAll: rustdds bounds a KeepAll
//! topic cache by the resource limits, 64 samples by default, which at
//! 10 kHz is 6 ms of slack before unread samples are evicted; a KeepLast depth
//! raises that bound to the depth —
//! TransientLocal for the state topics (their writers offer it, so samples
//! published before matching are re-sent) and Volatile for the commands — and
//! hands every sample's bytes, reception time (log time) and source timestamp
//! (publish time) to a [`crate::recorder::Recorder`]. The bag is the rosbag2
//! directory `<run_dir>/<scenario>/` (`<scenario>_0.mcap` + `metadata.yaml`).
//! Metadata records: `run`, `scenario` (file text), `plant_parameters` (the
//! simulator's `params`), `node_parameters` and `controller_settings` (every
//! node's parameter table as JSON).
//!
//! SIGINT/SIGTERM: stop taking new samples once the topics have been quiet for
//! `drain_quiet_s`, then finish the file. Per topic the node checks the DDS
//! writer sequence numbers and reports gaps (`sequence_gaps`), so "nothing
//! lost" is visible in its JSON summary.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use acrobot_sim::AcrobotParams;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};

use crate::error::{BagError, BagResult};
use crate::qos::QosProfile;
use crate::recorder::{stop_on_signals, RawSample, Recorder};
use crate::synth::{write_run_metadata, RunMeta};
use crate::writer::{BagSummary, BagWriter, TopicSpec, WriterSettings};

/// One topic to record.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordTopic {
    pub name: String,
    #[serde(rename = "type")]
    pub ros_type: String,
    /// `state` or `command`.
    #[serde(default = "default_qos")]
    pub qos: String,
}

fn default_qos() -> String {
    "command".into()
}

/// Parameters of the recorder node.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderNodeParams {
    pub topics: Vec<RecordTopic>,
    /// Run folder (the bag directory is created inside it).
    pub run_dir: String,
    /// Scenario file whose text goes into the `scenario` metadata record.
    pub scenario_file: String,
    /// Bag directory name (default: the scenario's `name`, else `run`).
    pub bag_name: String,
    pub flush_interval_s: f64,
    /// After SIGINT/SIGTERM, keep taking samples until the topics were quiet this long.
    pub drain_quiet_s: f64,
    /// Stop by itself after this many seconds (0 = only on a signal).
    pub max_duration_s: f64,
    /// Idle poll interval (ms) when no topic has a sample.
    pub poll_ms: f64,
}

impl Default for RecorderNodeParams {
    fn default() -> Self {
        Self {
            topics: Vec::new(),
            run_dir: "bags/runs".into(),
            scenario_file: String::new(),
            bag_name: String::new(),
            flush_interval_s: 0.5,
            drain_quiet_s: 0.3,
            max_duration_s: 0.0,
            poll_ms: 0.5,
        }
    }
}

impl RecorderNodeParams {
    /// Topics non-empty with known types and `qos` ∈ {state, command}; times finite and ≥ 0.
    pub fn validate(&self) -> BagResult<()> {
        if self.topics.is_empty() {
            return Err(BagError::InvalidSettings("recorder has no topics".into()));
        }
        for t in &self.topics {
            if acrobot_msgs::type_info(&t.ros_type).is_none() {
                return Err(BagError::InvalidSettings(format!(
                    "topic {}: unknown message type {}",
                    t.name, t.ros_type
                )));
            }
            if !["state", "command", "rosout", "description"].contains(&t.qos.as_str()) {
                return Err(BagError::InvalidSettings(format!(
                    "topic {}: qos `{}` (expected state, command, rosout or description)",
                    t.name, t.qos
                )));
            }
        }
        for (n, v) in
            [("drain_quiet_s", self.drain_quiet_s), ("max_duration_s", self.max_duration_s), ("poll_ms", self.poll_ms)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(BagError::InvalidSettings(format!("{n} = {v} must be finite and >= 0")));
            }
        }
        WriterSettings { flush_interval_s: self.flush_interval_s, ..Default::default() }.validate()
    }
}

/// What the node reports when it stops.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RecorderReport {
    pub bag: BagSummary,
    /// Per topic: missing DDS sequence numbers (over all writers).
    pub sequence_gaps: BTreeMap<String, u64>,
    /// Per topic: number of distinct writers seen.
    pub writers: BTreeMap<String, usize>,
    pub wall_s: f64,
    pub stopped_by_signal: bool,
}

fn offered(qos: &str) -> QosProfile {
    let depth = 10;
    if qos == "rosout" {
        // ros2-client's rosout writer (`builtin_topics::rosout::QOS`).
        let mut p = QosProfile::reliable(1).transient_local();
        p.lifespan = crate::qos::RosDuration { sec: 10, nsec: 0 };
        p
    } else if qos == "description" {
        QosProfile::reliable(1).transient_local()
    } else if qos == "state" {
        QosProfile::reliable(depth).transient_local()
    } else {
        QosProfile::reliable(depth)
    }
}

/// Reader history depth: 10 s of JointState at 10 kHz (≈ 15 MB at most).
pub const READER_DEPTH: usize = 100_000;

fn reader_qos(qos: &str) -> ros2_client::QosProfile {
    let base = ros2_client::QosProfile::subscription_default()
        .reliability(Reliability::Reliable { when_full: WhenFull::Wait(Duration::from_secs(1)) })
        .history(History::KeepLast { depth: READER_DEPTH });
    if qos == "state" || qos == "rosout" || qos == "description" {
        base.durability(Durability::TransientLocal)
    } else {
        base.durability(Durability::Volatile)
    }
}

fn toml_to_json(v: &toml::Value) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// Metadata of the run from the scenario file and the launcher's `params/` folder.
fn run_meta(p: &RecorderNodeParams, bag_name: &str) -> RunMeta {
    let mut meta =
        RunMeta { scenario: bag_name.to_string(), scenario_file: p.scenario_file.clone(), ..Default::default() };
    let mut nodes: Vec<(String, String, toml::Table)> = Vec::new();
    if let Ok(text) = std::fs::read_to_string(&p.scenario_file) {
        meta.scenario_text = text.clone();
        if let Ok(t) = text.parse::<toml::Table>() {
            if let Some(toml::Value::Array(ns)) = t.get("nodes") {
                for n in ns {
                    let name = n.get("name").and_then(|v| v.as_str()).unwrap_or("").to_string();
                    let kind = n.get("kind").and_then(|v| v.as_str()).unwrap_or("").to_string();
                    let params = n.get("params").and_then(|v| v.as_table()).cloned().unwrap_or_default();
                    nodes.push((name, kind, params));
                }
            }
        }
    }
    // The launcher's merged per-node parameters take precedence when present.
    let params_dir = Path::new(&p.run_dir).join("params");
    for (name, _, table) in nodes.iter_mut() {
        if let Ok(text) = std::fs::read_to_string(params_dir.join(format!("{name}.toml"))) {
            if let Ok(t) = text.parse::<toml::Table>() {
                *table = t;
            }
        }
    }
    for (name, kind, table) in &nodes {
        if kind == "recorder" {
            continue;
        }
        meta.node_parameters.insert(name.clone(), toml_to_json(&toml::Value::Table(table.clone())));
        if kind == "simulator" {
            if let Some(v) = table.get("params") {
                if let Ok(ap) = v.clone().try_into::<AcrobotParams>() {
                    meta.params = ap;
                }
            }
        } else {
            meta.controller_settings.insert(name.clone(), toml_to_json(&toml::Value::Table(table.clone())));
        }
    }
    meta
}

/// Run the recorder until SIGINT/SIGTERM (or `max_duration_s`). Opens a DDS
/// participant: run it inside `scripts/netns-run`.
pub fn run_recorder_node(node_name: &str, p: &RecorderNodeParams) -> BagResult<RecorderReport> {
    p.validate()?;
    let stop = stop_on_signals()?;
    let scenario_name = std::fs::read_to_string(&p.scenario_file)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("name").and_then(|v| v.as_str()).map(String::from));
    let bag_name =
        if !p.bag_name.is_empty() { p.bag_name.clone() } else { scenario_name.unwrap_or_else(|| "run".into()) };
    let dir: PathBuf = Path::new(&p.run_dir).join(&bag_name);
    let mut w =
        BagWriter::create_bag_dir(&dir, WriterSettings { flush_interval_s: p.flush_interval_s, ..Default::default() })?;
    write_run_metadata(&mut w, &run_meta(p, &bag_name))?;
    let specs: Vec<TopicSpec> = p
        .topics
        .iter()
        .map(|t| {
            let info = acrobot_msgs::type_info(&t.ros_type)
                .ok_or_else(|| BagError::InvalidSettings(format!("unknown type {}", t.ros_type)))?;
            let type_hash = acrobot_msgs::type_hash(info.ros_type)
                .map_err(|e| BagError::InvalidSettings(format!("type hash of {}: {e}", info.ros_type)))?;
            Ok(TopicSpec {
                topic: t.name.clone(),
                ros_type: info.ros_type.to_string(),
                definition: info.definition.to_string(),
                qos: vec![offered(&t.qos)],
                type_hash,
            })
        })
        .collect::<BagResult<_>>()?;
    let dds = |e: acrobot_ros::error::RosError| BagError::Io {
        path: dir.clone(),
        source: std::io::Error::other(format!("DDS: {e}")),
    };
    // A ROS node (parameter services, /rosout, ros_discovery_info) on the participant the raw readers use;
    // every parameter is read-only (the topics and the bag are fixed when the bag is opened).
    let node = acrobot_ros::node::RosNode::new(node_name, "/", acrobot_ros::node::parameters_of(p)).map_err(dds)?;
    let ctx = node.ctx.clone();
    let subs = p
        .topics
        .iter()
        .map(|t| acrobot_ros::raw::RawSubscription::new(&ctx, &t.name, &t.ros_type, &reader_qos(&t.qos)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(dds)?;
    let rec = Recorder::start(w, &specs, Duration::from_secs_f64(p.flush_interval_s / 2.0))?;
    let handle = rec.handle();
    eprintln!("{node_name}: recording {} topics into {}", specs.len(), dir.display());
    let started = Instant::now();
    let mut last_seq: Vec<HashMap<[u8; 16], i64>> = vec![HashMap::new(); subs.len()];
    let mut gaps = vec![0u64; subs.len()];
    let mut last_sample = Instant::now();
    let mut stopping: Option<Instant> = None;
    let poll = Duration::from_secs_f64(p.poll_ms * 1e-3);
    loop {
        let mut any = false;
        for (i, sub) in subs.iter().enumerate() {
            while let Some(s) = sub.take().map_err(dds)? {
                any = true;
                let prev = last_seq[i].insert(s.writer_guid, s.sequence_number);
                if let Some(prev) = prev {
                    if s.sequence_number > prev + 1 {
                        gaps[i] += (s.sequence_number - prev - 1) as u64;
                    }
                }
                let log = u64::try_from(s.receive_timestamp_ns).unwrap_or(0);
                let publ = s.source_timestamp_ns.and_then(|v| u64::try_from(v).ok()).unwrap_or(log);
                handle.push(RawSample { topic: i, log_time_ns: log, publish_time_ns: publ, data: s.bytes })?;
            }
        }
        if any {
            last_sample = Instant::now();
        }
        let signalled = stop.load(Ordering::Relaxed);
        let timed_out = p.max_duration_s > 0.0 && started.elapsed().as_secs_f64() >= p.max_duration_s;
        if (signalled || timed_out) && stopping.is_none() {
            stopping = Some(Instant::now());
        }
        if let Some(since) = stopping {
            let quiet = last_sample.elapsed().as_secs_f64() >= p.drain_quiet_s;
            if quiet || since.elapsed() > Duration::from_secs(2) {
                break;
            }
        }
        if !any {
            std::thread::sleep(poll);
        }
    }
    let bag = rec.finish()?;
    Ok(RecorderReport {
        bag,
        sequence_gaps: p.topics.iter().zip(&gaps).map(|(t, g)| (t.name.clone(), *g)).collect(),
        writers: p.topics.iter().zip(&last_seq).map(|(t, m)| (t.name.clone(), m.len())).collect(),
        wall_s: started.elapsed().as_secs_f64(),
        stopped_by_signal: stop.load(Ordering::Relaxed),
    })
}
