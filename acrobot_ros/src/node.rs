//! The common part of every node process: the ros2-client `Node` with its
//! parameters served by [`crate::params`] (rules, live changes, the rmw_cyclonedds request header), log lines on stderr and `/rosout` ([`RosNode::log`]), typed publishers/subscriptions with explicit QoS, the
//! parameter-service spinner, and SIGINT/SIGTERM → a shutdown flag.
//! With `ACROBOT_RT_PRIORITY=P` (`acrobot run --rt-priority P`) the node runs `SCHED_FIFO`: its
//! DDS threads at P, its node loop at P + 1 ([`RT_PRIORITY_ENV`]). [`TypedSubscription::recv_next`]
//! is the one receive step of the node loops (real time: the newest sample, the skipped ones counted).
//!
//! Type hashes: rmw_cyclonedds / rmw_fastrtps announce each endpoint's RIHS01 type hash as
//! `typehash=RIHS01_<hex>;` in its DDS USER_DATA QoS. So do these endpoints: rustdds 0.15.1 could not send
//! USER_DATA and ros2-client 0.12's `QosProfile` cannot carry it, so the workspace uses a patched rustdds
//! (`vendor/rustdds/ACROBOT_PATCH.md`) with a per-type USER_DATA registry that
//! [`crate::env::register_type_hashes`] fills from [`acrobot_msgs::type_hash`] when a participant opens.
//! Bags record the same hash per topic; `tests/tests/dds_cyclone.rs` checks what Cyclone DDS discovers.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use acrobot_msgs::RosMessage;
use futures::StreamExt;
pub use ros2_client::ros2::LogLevel;
use ros2_client::rosout::RosoutRaw;
use ros2_client::{Context, NodeName, NodeOptions, ParameterValue, Publisher, QosProfile, Subscription};

use crate::env::{context, DdsEnv};
use crate::error::{Result, RosError};
use crate::names;
use crate::params::{ParamInbox, ParamServer, ParamSpec};

/// A settings struct turned into ROS parameters (`a.b` for nested tables).
pub fn parameters_of(settings: &impl serde::Serialize) -> Vec<(String, ParameterValue)> {
    let v = serde_json::to_value(settings).unwrap_or(serde_json::Value::Null);
    let mut out = Vec::new();
    flatten("", &v, &mut out);
    out
}

fn flatten(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, ParameterValue)>) {
    use serde_json::Value as V;
    let pv = match v {
        V::Null => return,
        V::Bool(b) => ParameterValue::Boolean(*b),
        V::Number(n) => match n.as_i64() {
            Some(i) => ParameterValue::Integer(i),
            None => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        },
        V::String(s) => ParameterValue::String(s.clone()),
        V::Array(a) => {
            if a.iter().all(|x| x.is_number()) {
                ParameterValue::DoubleArray(a.iter().filter_map(|x| x.as_f64()).collect())
            } else if a.iter().all(|x| x.is_string()) {
                ParameterValue::StringArray(a.iter().filter_map(|x| x.as_str().map(String::from)).collect())
            } else {
                ParameterValue::String(v.to_string())
            }
        }
        V::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, x, out);
            }
            return;
        }
    };
    out.push((prefix.to_string(), pv));
}

/// The environment variable asking a node for real-time scheduling (`acrobot run --rt-priority P`).
pub const RT_PRIORITY_ENV: &str = "ACROBOT_RT_PRIORITY";

/// With [`RT_PRIORITY_ENV`] = P (1–99) set: `SCHED_FIFO` at priority P for the calling thread, so
/// for every thread it creates afterwards (Linux threads inherit the policy): the node loop and
/// its DDS participant's event loop then preempt the machine's ordinary (`SCHED_OTHER`) work, as
/// a real controller's loop would. The nodes block on their inputs and timers (no busy loop), and
/// the kernel keeps 5 % of each second for other work (`sched_rt_runtime_us`). None when unset;
/// an error (bad value, no permission) leaves the node at normal priority (logged by the caller).
/// `acrobot node` calls it first thing too, so a node's start-up work (e.g. the switcher's basin
/// estimate) runs at that priority: a brain restarted on a loaded machine answers sooner.
pub fn apply_rt_priority() -> Option<std::result::Result<i32, String>> {
    let v = std::env::var(RT_PRIORITY_ENV).ok().filter(|v| !v.is_empty())?;
    let p = match v.parse::<i32>() {
        Ok(p) if (1..=99).contains(&p) => p,
        _ => return Some(Err(format!("`{v}` is not a priority in 1..=99"))),
    };
    Some(set_fifo(p).map(|_| p))
}

/// `SCHED_FIFO` priority `p` for the calling thread.
fn set_fifo(p: i32) -> std::result::Result<(), String> {
    let param = libc::sched_param { sched_priority: p };
    // SAFETY: sched_setscheduler(2) on the calling thread (pid 0) with a valid sched_param.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(format!("sched_setscheduler: {}", std::io::Error::last_os_error()))
    }
}

/// One running node.
pub struct RosNode {
    pub ctx: Context,
    pub node: ros2_client::Node,
    name: String,
    shutdown: Arc<AtomicBool>,
    // Declared last: dropped (its thread stopped) before the node.
    _params: Option<ParamServer>,
}

impl RosNode {
    /// Open the participant (netns guard, ROS env vars), create node `name` in
    /// `namespace` with `params` declared **read-only** (see [`crate::params::default_reason`]), start its
    /// spinner (graph events) and its parameter services on threads, and install SIGINT/SIGTERM handlers.
    pub fn new(name: &str, namespace: &str, params: Vec<(String, ParameterValue)>) -> Result<Self> {
        Ok(Self::with_parameters(name, namespace, ParamSpec::new(params))?.0)
    }

    /// [`Self::new`] with the node's parameter rules: the returned [`ParamInbox`] delivers the
    /// live sets to the node loop (call [`ParamInbox::apply`] between periods).
    pub fn with_parameters(name: &str, namespace: &str, spec: ParamSpec) -> Result<(Self, ParamInbox)> {
        // Before the participant: its threads (event loop, discovery) inherit the policy.
        let rt = apply_rt_priority();
        let env = DdsEnv::from_env()?;
        let ctx = context(&env)?;
        let node_name = NodeName::new(namespace, name)
            .map_err(|e| RosError::Settings { node: name.into(), reason: format!("bad node name: {e:?}") })?;
        // ros2-client's own services use the Enhanced mapping only; crate::params serves them instead.
        let opts = NodeOptions::new().enable_rosout(true).start_parameter_services(false);
        let mut node =
            ctx.new_node(node_name, opts).map_err(|e| RosError::create(format!("node {name}"), format!("{e:?}")))?;
        let shutdown = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, Arc::clone(&shutdown)).map_err(RosError::Io)?;
        }
        let (server, inbox) = ParamServer::start(&ctx, &mut node, spec, Arc::clone(&shutdown))?;
        let spinner = node.spinner().map_err(|e| RosError::create("spinner", e))?;
        std::thread::Builder::new()
            .name(format!("{name}-spin"))
            .spawn(move || {
                let _ = smol::block_on(spinner.spin());
            })
            .map_err(RosError::Io)?;
        let me = Self { ctx, node, name: name.to_string(), shutdown, _params: Some(server) };
        match rt {
            Some(Ok(p)) => {
                // The node loop one level above its DDS threads: woken by its reader, it preempts them.
                let top = set_fifo((p + 1).min(99)).map(|_| (p + 1).min(99)).unwrap_or(p);
                me.log(LogLevel::Info, format!("{RT_PRIORITY_ENV}: SCHED_FIFO priority {p} (node loop {top})"))
            }
            Some(Err(e)) => me.log(LogLevel::Warn, format!("{RT_PRIORITY_ENV}: {e}; running at normal priority")),
            None => {}
        }
        Ok((me, inbox))
    }

    /// Log one line: on stderr as `[name] msg`, and as `rcl_interfaces/msg/Log` on `/rosout`
    /// (ros2-client's rosout writer: reliable, transient local, keep last 1; wall-clock stamp,
    /// logger name = the node's name, the caller's file and line).
    #[track_caller]
    pub fn log(&self, level: LogLevel, msg: impl AsRef<str>) {
        let msg = msg.as_ref();
        eprintln!("[{}] {msg}", self.name);
        let at = std::panic::Location::caller();
        self.node.rosout_raw(
            ros2_client::builtin_interfaces::Time::now(),
            level,
            &self.name,
            msg,
            at.file(),
            "",
            at.line(),
        );
    }

    /// The node's base name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// True once SIGINT/SIGTERM arrived (or [`Self::request_shutdown`] was called).
    pub fn shutdown_requested(&self) -> bool {
        self.shutdown.load(Ordering::SeqCst)
    }

    /// Ask the node loop to stop.
    pub fn request_shutdown(&self) {
        self.shutdown.store(true, Ordering::SeqCst)
    }

    /// A shared handle to the shutdown flag.
    pub fn shutdown_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.shutdown)
    }

    /// A typed publisher on `topic` with the writer profile `qos`.
    pub fn publisher<M: RosMessage + std::fmt::Debug>(
        &mut self,
        topic: &str,
        qos: QosProfile,
    ) -> Result<TypedPublisher<M>> {
        let t = self
            .node
            .create_topic(&names::topic_name(topic)?, names::message_type_name(M::ROS_TYPE)?, &qos)
            .map_err(|e| RosError::create(format!("topic {topic}"), e))?;
        let p = self
            .node
            .create_publisher::<M>(&t, Some(qos))
            .map_err(|e| RosError::create(format!("publisher {topic}"), e))?;
        Ok(TypedPublisher { topic: topic.to_string(), inner: p })
    }

    /// A typed subscription on `topic` with the reader profile `qos`.
    pub fn subscription<M: RosMessage + 'static>(
        &mut self,
        topic: &str,
        qos: QosProfile,
    ) -> Result<TypedSubscription<M>> {
        let t = self
            .node
            .create_topic(&names::topic_name(topic)?, names::message_type_name(M::ROS_TYPE)?, &qos)
            .map_err(|e| RosError::create(format!("topic {topic}"), e))?;
        let s = self
            .node
            .create_subscription::<M>(&t, Some(qos))
            .map_err(|e| RosError::create(format!("subscription {topic}"), e))?;
        Ok(TypedSubscription { topic: topic.to_string(), inner: s })
    }

    /// Remote readers discovered on `topic`.
    pub fn subscriber_count(&self, topic: &str) -> usize {
        self.node.subscription_count(topic)
    }

    /// Remote writers discovered on `topic`.
    pub fn publisher_count(&self, topic: &str) -> usize {
        self.node.publisher_count(topic)
    }

    /// Wait (polling every 20 ms) until `ready()` holds, the shutdown flag is set, or `timeout` passes.
    pub fn wait_until(&self, timeout: Duration, what: &str, ready: impl Fn(&Self) -> bool) -> Result<bool> {
        let start = std::time::Instant::now();
        loop {
            if ready(self) {
                return Ok(true);
            }
            if self.shutdown_requested() {
                return Ok(false);
            }
            if start.elapsed() >= timeout {
                return Err(RosError::DiscoveryTimeout { seconds: timeout.as_secs_f64(), what: what.to_string() });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// A publisher that knows its topic (for error messages).
pub struct TypedPublisher<M: RosMessage + std::fmt::Debug> {
    topic: String,
    inner: Publisher<M>,
}

impl<M: RosMessage + std::fmt::Debug> TypedPublisher<M> {
    pub fn publish(&self, m: M) -> Result<()> {
        self.inner.publish(m).map_err(|e| RosError::Write { topic: self.topic.clone(), reason: format!("{e:?}") })
    }
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A subscription that knows its topic.
pub struct TypedSubscription<M: RosMessage + 'static> {
    topic: String,
    inner: Subscription<M>,
}

impl<M: RosMessage + 'static> TypedSubscription<M> {
    /// Take one waiting sample (non-blocking). Undecodable samples are an error
    /// (the caller logs and counts them; it does not stop).
    pub fn take(&self) -> Result<Option<M>> {
        match self.inner.take() {
            Ok(Some((m, _info))) => Ok(Some(m)),
            Ok(None) => Ok(None),
            Err(e) => Err(RosError::Read { topic: self.topic.clone(), reason: format!("{e:?}") }),
        }
    }

    /// Wait for the next sample at most `timeout` (None on timeout).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<M>> {
        if let Some(m) = self.take()? {
            return Ok(Some(m));
        }
        let fut = async {
            let stream = self.inner.async_stream();
            futures::pin_mut!(stream);
            let mut timer = futures::FutureExt::fuse(smol::Timer::after(timeout));
            futures::select! {
                r = stream.next() => match r {
                    Some(Ok((m, _))) => Ok(Some(m)),
                    Some(Err(e)) => Err(RosError::Read { topic: self.topic.clone(), reason: format!("{e:?}") }),
                    None => Ok(None),
                },
                _ = timer => Ok(None),
            }
        };
        smol::block_on(fut)
    }

    /// One receive step of a node loop: the next sample within `timeout` (None on timeout). With
    /// `newest` (real time) it is the newest of the samples waiting, and the older ones are handed to
    /// `skipped` in arrival order (a node that fell behind answers the newest state only: an answer
    /// to an old state is of no use to the plant; the estimator still records the torques the
    /// skipped states carry). Lockstep (`newest = false`) takes the samples one by one.
    pub fn recv_next(&self, timeout: Duration, newest: bool, mut skipped: impl FnMut(M)) -> Result<Option<M>> {
        let Some(mut latest) = self.recv_timeout(timeout)? else { return Ok(None) };
        if newest {
            while let Ok(Some(m)) = self.take() {
                skipped(std::mem::replace(&mut latest, m));
            }
        }
        Ok(Some(latest))
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}
