//! The live view of a run: node kind `foxglove` (`acrobot run SCENARIO --foxglove`).
//!
//! Like the recorder, the node is started first by the launcher and gets the graph's topics
//! injected (`topics` = `{name, type, qos}` from `acrobot_ros::launch::graph_topics`). It opens one
//! [`acrobot_ros::raw::RawSubscription`] per topic (the recorder's reader QoS: reliable, transient
//! local for the topics whose writers offer it) and forwards every sample's bytes unchanged — CDR
//! with its 4-byte encapsulation header, as on the wire — to a Foxglove WebSocket server (the
//! Foxglove SDK, crate `foxglove`) listening on **127.0.0.1** only ([`HOST`]; port
//! [`DEFAULT_PORT`] unless `port` is given; `port = 0` takes a free one and reports it).
//!
//! One Foxglove channel per topic: message encoding `cdr`, schema `pkg/msg/Type` with schema
//! encoding `ros2msg` and the complete definition rosbag2 would write
//! ([`acrobot_msgs::RosMessage::DEFINITION`]), so Foxglove (or any client of the Foxglove
//! WebSocket protocol) decodes the messages exactly as it decodes a recorded bag, and the shipped
//! layout (`acrobot_bringup/foxglove/acrobot.json`) works on both. The log time of a message is
//! its DDS source timestamp (wall clock of the writer), else its reception time.
//!
//! **Latched topics.** A DDS reader that joins late gets a transient-local writer's history; a
//! WebSocket client that connects after `/robot_description`, `/tf_static` or a `/rosout` line was
//! published would never see them. For the topics whose writers keep one sample
//! (`qos` = `description` or `rosout`: transient local, keep last 1) the node keeps the last
//! message and sends it to each client when it subscribes (to that client only), which is what the
//! DDS durability gives a late reader.
//!
//! Stops on SIGINT/SIGTERM (the launcher sends SIGINT when the simulator is done), or after
//! `max_duration_s` when that is > 0; the server is shut down gracefully and the node reports per
//! channel how many messages it forwarded.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use acrobot_ros::error::RosError;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, ChannelId, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use serde::{Deserialize, Serialize};

/// The only address the server binds.
pub const HOST: &str = "127.0.0.1";
/// Foxglove's default WebSocket port.
pub const DEFAULT_PORT: u16 = 8765;
/// Reader history depth per topic (the node forwards as it reads, so this is slack only).
pub const READER_DEPTH: usize = 1000;

/// One topic to forward (the launcher's `TopicSpec`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForwardTopic {
    pub name: String,
    #[serde(rename = "type")]
    pub ros_type: String,
    /// `state` | `command` | `rosout` | `description` (the profile the topic's writer offers).
    pub qos: String,
}

/// Parameters of the `foxglove` node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FoxgloveNodeParams {
    pub topics: Vec<ForwardTopic>,
    /// TCP port on 127.0.0.1 (0 = any free port, reported in the log and the summary).
    pub port: u16,
    /// The run folder (injected by the launcher; shown to clients in the server info).
    pub run_dir: String,
    /// The scenario file (injected by the launcher; its `name` names the server).
    pub scenario_file: String,
    /// Stop by itself after this many seconds (0 = only on SIGINT/SIGTERM).
    pub max_duration_s: f64,
    /// Idle poll interval [ms] when no topic has a sample.
    pub poll_ms: f64,
}

impl Default for FoxgloveNodeParams {
    fn default() -> Self {
        Self {
            topics: Vec::new(),
            port: DEFAULT_PORT,
            run_dir: String::new(),
            scenario_file: String::new(),
            max_duration_s: 0.0,
            poll_ms: 1.0,
        }
    }
}

/// Why the node could not run.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveNodeError {
    #[error("foxglove node: `{field}`: {reason}")]
    BadField { field: String, reason: String },
    #[error("foxglove node: DDS: {0}")]
    Dds(#[from] RosError),
    #[error("foxglove node: server on {HOST}:{port}: {reason}")]
    Server { port: u16, reason: String },
    #[error("foxglove node: signal handler: {0}")]
    Signal(std::io::Error),
}

const QOS_KINDS: [&str; 4] = ["state", "command", "rosout", "description"];

impl FoxgloveNodeParams {
    /// Topics non-empty, each with an embedded type and a known `qos`; times finite and ≥ 0 / > 0.
    pub fn validate(&self) -> Result<(), FoxgloveNodeError> {
        let bad = |field: String, reason: String| Err(FoxgloveNodeError::BadField { field, reason });
        if self.topics.is_empty() {
            return bad("topics".into(), "no topics to forward".into());
        }
        for (i, t) in self.topics.iter().enumerate() {
            if acrobot_msgs::type_info(&t.ros_type).is_none() {
                return bad(format!("topics[{i}].type"), format!("{}: unknown message type {}", t.name, t.ros_type));
            }
            if !QOS_KINDS.contains(&t.qos.as_str()) {
                return bad(format!("topics[{i}].qos"), format!("`{}` is not one of {QOS_KINDS:?}", t.qos));
            }
            acrobot_ros::names::dds_topic_name(&t.name).map_err(|e| FoxgloveNodeError::BadField {
                field: format!("topics[{i}].name"),
                reason: e.to_string(),
            })?;
        }
        if !(self.max_duration_s.is_finite() && self.max_duration_s >= 0.0) {
            return bad("max_duration_s".into(), format!("{} must be finite and >= 0", self.max_duration_s));
        }
        if !(self.poll_ms.is_finite() && self.poll_ms > 0.0 && self.poll_ms <= 1000.0) {
            return bad("poll_ms".into(), format!("{} must be in (0, 1000]", self.poll_ms));
        }
        Ok(())
    }
}

/// One forwarded channel in the node's summary.
#[derive(Clone, Debug, Serialize)]
pub struct ChannelReport {
    pub topic: String,
    pub ros_type: String,
    pub channel_id: u64,
    pub forwarded: u64,
    pub latched: bool,
}

/// What the node reports when it stops.
#[derive(Clone, Debug, Serialize)]
pub struct FoxgloveReport {
    pub host: &'static str,
    pub port: u16,
    pub channels: Vec<ChannelReport>,
    /// The most clients connected at once (sampled every poll).
    pub max_clients: usize,
    /// Latched messages sent to newly subscribed clients.
    pub latched_sent: usize,
    pub wall_s: f64,
    pub stopped_by_signal: bool,
}

/// A latched channel's last message: the channel, its CDR bytes and log time [ns].
type LastMessage = (Arc<RawChannel>, Vec<u8>, u64);

/// The last message of each latched channel, replayed to every new subscriber.
#[derive(Default)]
struct Latch {
    last: Mutex<HashMap<ChannelId, LastMessage>>,
    sent: AtomicUsize,
}

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let last = self.last.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((ch, bytes, t)) = last.get(&channel.id()) {
            ch.log_with_meta_to_sink(bytes, PartialMetadata::with_log_time(*t), client.sink_id());
            self.sent.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn reader_qos(qos: &str) -> ros2_client::QosProfile {
    let base = ros2_client::QosProfile::subscription_default()
        .reliability(Reliability::Reliable { when_full: WhenFull::Wait(Duration::from_secs(1)) })
        .history(History::KeepLast { depth: READER_DEPTH });
    if qos == "command" {
        base.durability(Durability::Volatile)
    } else {
        base.durability(Durability::TransientLocal)
    }
}

fn stop_on_signals() -> Result<Arc<AtomicBool>, FoxgloveNodeError> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag)).map_err(FoxgloveNodeError::Signal)?;
    }
    Ok(flag)
}

fn channel(ctx: &Arc<Context>, t: &ForwardTopic) -> Result<Arc<RawChannel>, FoxgloveNodeError> {
    let info = acrobot_msgs::type_info(&t.ros_type).ok_or_else(|| FoxgloveNodeError::BadField {
        field: "topics".into(),
        reason: format!("unknown message type {}", t.ros_type),
    })?;
    let schema = Schema::new(info.ros_type, "ros2msg", info.definition.as_bytes());
    ChannelBuilder::new(&t.name)
        .message_encoding("cdr")
        .schema(schema)
        .context(ctx)
        .build_raw()
        .map_err(|e| FoxgloveNodeError::BadField { field: "topics".into(), reason: format!("{}: {e}", t.name) })
}

/// Run the node until SIGINT/SIGTERM (or `max_duration_s`).
pub fn run_foxglove_node(node_name: &str, p: &FoxgloveNodeParams) -> Result<FoxgloveReport, FoxgloveNodeError> {
    p.validate()?;
    let stop = stop_on_signals()?;
    let env = acrobot_ros::env::DdsEnv::from_env()?;
    let dds = acrobot_ros::env::context(&env)?;
    // Subscribe first: the simulator waits for the readers of /joint_states.
    let subs = p
        .topics
        .iter()
        .map(|t| acrobot_ros::raw::RawSubscription::new(&dds, &t.name, &t.ros_type, &reader_qos(&t.qos)))
        .collect::<Result<Vec<_>, _>>()?;
    let ctx = Context::new();
    let channels = p.topics.iter().map(|t| channel(&ctx, t)).collect::<Result<Vec<_>, _>>()?;
    let latched: Vec<bool> = p.topics.iter().map(|t| t.qos == "description" || t.qos == "rosout").collect();
    let latch = Arc::new(Latch::default());
    let scenario = std::fs::read_to_string(&p.scenario_file)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("name").and_then(|v| v.as_str()).map(String::from))
        .unwrap_or_else(|| "run".into());
    let info = HashMap::from([("run_dir".to_string(), p.run_dir.clone()), ("node".to_string(), node_name.into())]);
    let server = WebSocketServer::new()
        .name(format!("acrobot {scenario}"))
        .bind(HOST, p.port)
        .context(&ctx)
        .server_info(info)
        .listener(latch.clone())
        .start_blocking()
        .map_err(|e| FoxgloveNodeError::Server { port: p.port, reason: e.to_string() })?;
    let port = server.port();
    eprintln!(
        "{node_name}: Foxglove WebSocket server on ws://{HOST}:{port} forwarding {} topics (open it in Foxglove: \
         Open connection → Foxglove WebSocket)",
        channels.len()
    );
    let started = Instant::now();
    let mut forwarded = vec![0u64; subs.len()];
    let mut max_clients = 0usize;
    let poll = Duration::from_secs_f64(p.poll_ms * 1e-3);
    loop {
        if stop.load(Ordering::Relaxed)
            || (p.max_duration_s > 0.0 && started.elapsed().as_secs_f64() >= p.max_duration_s)
        {
            break;
        }
        let mut any = false;
        for (i, sub) in subs.iter().enumerate() {
            while let Some(s) = sub.take()? {
                any = true;
                forwarded[i] += 1;
                let t = u64::try_from(s.source_timestamp_ns.unwrap_or(s.receive_timestamp_ns)).unwrap_or(0);
                if latched[i] {
                    // Store before logging: a client subscribing in between gets it at least once.
                    let mut last = latch.last.lock().unwrap_or_else(|p| p.into_inner());
                    last.insert(channels[i].id(), (channels[i].clone(), s.bytes.clone(), t));
                }
                channels[i].log_with_meta(&s.bytes, PartialMetadata::with_log_time(t));
            }
        }
        max_clients = max_clients.max(server.client_count());
        if !any {
            std::thread::sleep(poll);
        }
    }
    let stopped_by_signal = stop.load(Ordering::Relaxed);
    let report = FoxgloveReport {
        host: HOST,
        port,
        channels: p
            .topics
            .iter()
            .zip(&channels)
            .zip(forwarded.iter().zip(&latched))
            .map(|((t, ch), (&n, &l))| ChannelReport {
                topic: t.name.clone(),
                ros_type: t.ros_type.clone(),
                channel_id: u64::from(ch.id()),
                forwarded: n,
                latched: l,
            })
            .collect(),
        max_clients,
        latched_sent: latch.sent.load(Ordering::Relaxed),
        wall_s: started.elapsed().as_secs_f64(),
        stopped_by_signal,
    };
    server.stop().wait_blocking();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn topic(name: &str, ty: &str, qos: &str) -> ForwardTopic {
        ForwardTopic { name: name.into(), ros_type: ty.into(), qos: qos.into() }
    }

    #[test]
    fn bad_params_name_the_field() {
        let ok =
            FoxgloveNodeParams { topics: vec![topic("/tf", "tf2_msgs/msg/TFMessage", "state")], ..Default::default() };
        assert!(ok.validate().is_ok());
        let field = |p: FoxgloveNodeParams| match p.validate() {
            Err(FoxgloveNodeError::BadField { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(field(FoxgloveNodeParams::default()), "topics");
        let mut p = ok.clone();
        p.topics.push(topic("/x", "no_pkg/msg/Nothing", "state"));
        assert_eq!(field(p), "topics[1].type");
        let mut p = ok.clone();
        p.topics[0].qos = "best_effort".into();
        assert_eq!(field(p), "topics[0].qos");
        let mut p = ok.clone();
        p.topics[0].name = "tf".into();
        assert_eq!(field(p), "topics[0].name");
        assert_eq!(field(FoxgloveNodeParams { poll_ms: f64::NAN, ..ok.clone() }), "poll_ms");
        assert_eq!(field(FoxgloveNodeParams { max_duration_s: -1.0, ..ok }), "max_duration_s");
    }
}
