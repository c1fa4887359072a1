//! The launcher: a scenario file → one process per node, discovery, run, clean stop.
//!
//! A scenario (TOML, `acrobot_bringup/scenarios/*.toml`):
//! ```toml
//! name = "lqr_balance"
//! duration = 10.0          # simulated seconds
//! period = 0.02            # control period, injected into every node
//! timing = "lockstep"      # or "realtime"
//! out = "bags/runs"        # runs go to <out>/<name>_<unix time>/ (git-ignored)
//! [[nodes]]
//! name = "lqr"             # ROS node name
//! kind = "lqr"             # `acrobot node <kind>`
//! [nodes.params]           # the node's parameters (see each node's settings struct)
//! effort_topic = "/acrobot/effort"
//! ```
//! [`launch`] writes each node's merged parameters to `<run>/params/<node>.toml`
//! (scenario `period` and `timing` go into every node, `duration` into the
//! simulator, `trajectory_out` defaults to `<run>/simulator_run.json`), starts
//! `acrobot node <kind> --name <name> --params <file> --json` for every node —
//! the simulator last; it waits for its readers and the command writer, i.e.
//! until the graph has discovered itself — and waits for the simulator to
//! finish. Then every other node gets SIGINT, and SIGKILL after `grace`
//! seconds. Each node's stderr goes to `<run>/logs/<node>.log`, its JSON
//! summary to `<run>/logs/<node>.json`. The run fails (non-zero exit of
//! `acrobot run`) when any node exits non-zero, dies by a signal, or has to be
//! killed.
//!
//! **Recorder hook** (bags issue): a node of kind `recorder` is started first
//! and gets, injected into its parameters, `topics` (every topic of the graph
//! as `{name, type, qos}` tables, see [`graph_topics`]), `run_dir` and
//! `scenario_file`; it must subscribe with [`crate::raw::RawSubscription`]
//! and stop cleanly on SIGINT. `acrobot node recorder` dispatches to it.
//! A node of kind `foxglove` (the live view, `acrobot run --foxglove`, added through
//! [`LaunchOptions::extra_nodes`]) is an observer like the recorder: started first, the same
//! injected parameters, subscribes to everything, publishes nothing of the graph.
//!
//! **Hosts** (`acrobot run --two-hosts`, `acrobot_wire`): every node has a host, `plant` or
//! `brain` ([`HOSTS`]): by kind ([`default_host`]: simulator, recorder and foxglove on the plant,
//! controllers and the switcher on the brain), or as named in the scenario's `[placement]` table
//! (`node = "host"`; a name that is not a node of the scenario or not a host is an error of
//! [`Scenario::validate`]). A single-host run ignores the placement. The two-host launcher passes
//! each node's network namespace in [`LaunchOptions::node_netns`] (the child enters it with
//! `setns(2)` before exec) and the environment every node needs in [`LaunchOptions::env`].
//!
//! **Real time** (`timing = "realtime"`): the simulator also publishes `/simulator/status`
//! (`acrobot_msgs/SimulatorStatus`, recorded like every graph topic) and, when the scenario has
//! brain nodes, waits for the command writer before stepping (`wait_command`); a switcher waits
//! for its candidates at most half a period (`candidate_wait`), unless the scenario sets these.
//! [`Scenario::validate`] checks the simulator's settings as it will be started (rate,
//! staleness, …) before any process starts.
//!
//! **Groups** ([`Group`]): the plant (simulator, recorder, Foxglove view) and the brain
//! (controllers, switcher). [`RunningScenario`] is the handle of a started run that can stop a
//! group (SIGKILL: a lost host; or SIGINT) and start it again mid-run.

use std::collections::BTreeMap;
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::error::{Result, RosError};
use crate::estimator_node::ESTIMATED_JOINT_STATES;
use crate::names;
use crate::nodes::{rl_policy_label, NodeKind, DEFAULT_RL_POLICY};
use crate::settings::Timing;

fn default_out() -> String {
    "bags/runs".into()
}
fn default_grace() -> f64 {
    3.0
}
fn default_startup() -> f64 {
    30.0
}
fn default_period() -> f64 {
    0.02
}

/// One node of a scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    pub name: String,
    pub kind: NodeKind,
    #[serde(default)]
    pub params: toml::Table,
}

impl NodeSpec {
    /// A node with no parameters (every setting at its default).
    pub fn new(name: impl Into<String>, kind: NodeKind) -> Self {
        Self { name: name.into(), kind, params: toml::Table::new() }
    }

    /// Add the fields of `params` (a node-settings or node-parameter struct, see [`crate::nodes`]) that
    /// differ from `T::default()` to the table — what a hand-written scenario file would hold, so
    /// scenario-level values (`period`, `timing`) still reach the node unless set here.
    pub fn with<T: Serialize + Default>(mut self, params: &T) -> Result<Self> {
        let table = |v: &T| -> Result<toml::Table> {
            toml::Table::try_from(v).map_err(|e| RosError::Settings { node: self.name.clone(), reason: e.to_string() })
        };
        let default = table(&T::default())?;
        for (k, v) in table(params)? {
            if default.get(&k) != Some(&v) {
                self.params.insert(k, v);
            }
        }
        Ok(self)
    }

    /// Set one parameter (TOML value).
    pub fn set(mut self, key: &str, value: impl Into<toml::Value>) -> Self {
        self.params.insert(key.into(), value.into());
        self
    }
}

/// A scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub duration: f64,
    #[serde(default = "default_period")]
    pub period: f64,
    #[serde(default)]
    pub timing: Timing,
    #[serde(default = "default_out")]
    pub out: String,
    /// SIGINT → SIGKILL grace period [s].
    #[serde(default = "default_grace")]
    pub grace: f64,
    /// Extra wall time allowed for start-up and discovery [s].
    #[serde(default = "default_startup")]
    pub startup_timeout: f64,
    pub nodes: Vec<NodeSpec>,
    /// Node name → host (`plant` or `brain`) for a two-host run; nodes not named go by [`default_host`].
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub placement: BTreeMap<String, String>,
}

/// The hosts of a two-host run.
pub const HOSTS: [&str; 2] = ["plant", "brain"];

/// Where a node of `kind` runs unless the scenario's `[placement]` says otherwise: the simulator and
/// the observers (recorder, foxglove) on the plant, every controller and the switcher on the brain.
pub fn default_host(kind: NodeKind) -> &'static str {
    match group_of(kind) {
        Group::Plant => "plant",
        Group::Brain => "brain",
    }
}

impl Scenario {
    /// A lockstep scenario with the default period (0.02 s), output directory, grace and start-up time.
    pub fn new(name: impl Into<String>, duration: f64, nodes: Vec<NodeSpec>) -> Self {
        Self {
            name: name.into(),
            description: String::new(),
            duration,
            period: default_period(),
            timing: Timing::Lockstep,
            out: default_out(),
            grace: default_grace(),
            startup_timeout: default_startup(),
            nodes,
            placement: BTreeMap::new(),
        }
    }

    /// The scenario as a scenario file's text.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self)
            .map_err(|e| RosError::Settings { node: format!("scenario {}", self.name), reason: e.to_string() })
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| RosError::File { path: path.display().to_string(), reason: e.to_string() })?;
        let s: Scenario = toml::from_str(&text)
            .map_err(|e| RosError::File { path: path.display().to_string(), reason: e.to_string() })?;
        s.validate()?;
        Ok(s)
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(RosError::Settings { node: format!("scenario {}", self.name), reason: m });
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return bad(format!("duration = {} must be > 0", self.duration));
        }
        if !(self.period.is_finite() && self.period > 0.0) {
            return bad(format!("period = {} must be > 0", self.period));
        }
        if !(self.grace.is_finite()
            && self.grace >= 0.0
            && self.startup_timeout.is_finite()
            && self.startup_timeout > 0.0)
        {
            return bad("grace and startup_timeout must be finite, >= 0 / > 0".into());
        }
        let sims = self.nodes.iter().filter(|n| n.kind == NodeKind::Simulator).count();
        if sims != 1 {
            return bad(format!("needs exactly one simulator node, has {sims}"));
        }
        let mut seen = std::collections::BTreeSet::new();
        for n in &self.nodes {
            if n.name.is_empty()
                || !n.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                || n.name.starts_with(|c: char| c.is_ascii_digit())
            {
                return bad(format!("node name `{}` is not a valid ROS node name", n.name));
            }
            if !seen.insert(n.name.clone()) {
                return bad(format!("node name `{}` used twice", n.name));
            }
        }
        for (node, host) in &self.placement {
            if !seen.contains(node) {
                return bad(format!("placement.{node}: no node `{node}` in the scenario"));
            }
            if !HOSTS.contains(&host.as_str()) {
                return bad(format!("placement.{node} = `{host}`: unknown host (hosts: {})", HOSTS.join(", ")));
            }
        }
        // The simulator's settings as it will be started (rate, staleness, steps…), before any process starts.
        if let Some(sim) = self.nodes.iter().find(|n| n.kind == NodeKind::Simulator) {
            let p = self.node_params(sim, Path::new("run"), Path::new("scenario.toml"));
            let settings: crate::simulator::SimulatorSettings = crate::settings::from_table(&sim.name, p)?;
            settings.validate().map_err(|e| match e {
                RosError::Settings { reason, .. } => RosError::Settings { node: sim.name.clone(), reason },
                e => e,
            })?;
        }
        Ok(())
    }

    /// The host of node `spec` in a two-host run (`[placement]`, else [`default_host`]).
    pub fn host_of(&self, spec: &NodeSpec) -> &str {
        self.placement.get(&spec.name).map(String::as_str).unwrap_or_else(|| default_host(spec.kind))
    }

    /// The timing node `spec` runs with: its own `timing` parameter, else the scenario's.
    pub fn node_timing(&self, spec: &NodeSpec) -> Timing {
        spec.params.get("timing").and_then(|v| v.as_str()).and_then(|t| t.parse().ok()).unwrap_or(self.timing)
    }

    /// The parameters node `spec` is started with (scenario values injected).
    pub fn node_params(&self, spec: &NodeSpec, run_dir: &Path, scenario_file: &Path) -> toml::Table {
        let mut p = spec.params.clone();
        let timing = match self.timing {
            Timing::Lockstep => "lockstep",
            Timing::Realtime => "realtime",
        };
        if !spec.kind.is_observer() {
            p.entry("period").or_insert(toml::Value::Float(self.period));
            p.entry("timing").or_insert(toml::Value::String(timing.into()));
        }
        let realtime = self.node_timing(spec) == Timing::Realtime;
        match spec.kind {
            NodeKind::Hybrid if realtime => {
                // Real time: wait for the candidates' answers to a state at most half a period.
                p.entry("candidate_wait").or_insert(toml::Value::Float(0.5 * self.period));
            }
            NodeKind::Simulator => {
                if realtime && self.nodes.iter().any(|n| group_of(n.kind) == Group::Brain) {
                    // Real time: start stepping once the command writer is matched (no stale start).
                    p.entry("wait_command").or_insert(toml::Value::Boolean(true));
                }
                p.insert("duration".into(), toml::Value::Float(self.duration));
                p.entry("trajectory_out")
                    .or_insert(toml::Value::String(run_dir.join("simulator_run.json").display().to_string()));
                // The readers of the state topic: observers, and every node whose `state_topic` is it
                // (the robust hybrid's controllers read the estimator's topic instead).
                let js = str_param(spec, "joint_states_topic").unwrap_or(names::JOINT_STATES.into());
                let reads = |n: &&NodeSpec| {
                    n.kind.is_observer() || str_param(n, "state_topic").unwrap_or(names::JOINT_STATES.into()) == js
                };
                let readers = self.nodes.iter().filter(|n| n.kind != NodeKind::Simulator).filter(reads).count();
                p.entry("wait_subscribers").or_insert(toml::Value::Integer(readers as i64));
            }
            NodeKind::Recorder | NodeKind::Foxglove => {
                let topics = graph_topics(self)
                    .into_iter()
                    .map(|t| {
                        let mut m = toml::Table::new();
                        m.insert("name".into(), t.name.into());
                        m.insert("type".into(), t.ros_type.into());
                        m.insert("qos".into(), t.qos.into());
                        toml::Value::Table(m)
                    })
                    .collect();
                p.insert("topics".into(), toml::Value::Array(topics));
                p.insert("run_dir".into(), toml::Value::String(run_dir.display().to_string()));
                p.insert("scenario_file".into(), toml::Value::String(scenario_file.display().to_string()));
            }
            _ => {}
        }
        p
    }
}

/// A topic of the graph, for the recorder.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct TopicSpec {
    pub name: String,
    pub ros_type: String,
    /// `state` or `command` (the [`crate::qos`] profile its writer offers), or `rosout`
    /// (ros2-client's `/rosout` writer: reliable, transient local, keep last 1, lifespan 10 s), or
    /// `description` (`/robot_description`, `/tf_static`: reliable, transient local, keep last 1).
    pub qos: String,
}

fn str_param(spec: &NodeSpec, key: &str) -> Option<String> {
    spec.params.get(key).and_then(|v| v.as_str()).filter(|s| !s.is_empty()).map(String::from)
}

/// Every topic the scenario's nodes publish (default names unless overridden in their params).
pub fn graph_topics(s: &Scenario) -> Vec<TopicSpec> {
    let mut out: Vec<TopicSpec> = Vec::new();
    let mut add = |name: String, ty: &str, qos: &str| {
        if !out.iter().any(|t| t.name == name) {
            out.push(TopicSpec { name, ros_type: ty.into(), qos: qos.into() });
        }
    };
    for n in &s.nodes {
        match n.kind {
            NodeKind::Simulator => {
                add(
                    str_param(n, "joint_states_topic").unwrap_or(names::JOINT_STATES.into()),
                    "sensor_msgs/msg/JointState",
                    "state",
                );
                add(names::ROBOT_DESCRIPTION.into(), "std_msgs/msg/String", "description");
                add(names::TF.into(), "tf2_msgs/msg/TFMessage", "state");
                add(names::TF_STATIC.into(), "tf2_msgs/msg/TFMessage", "description");
                if n.params.get("publish_clock").and_then(|v| v.as_bool()) != Some(false) {
                    add(str_param(n, "clock_topic").unwrap_or(names::CLOCK.into()), "rosgraph_msgs/msg/Clock", "state");
                }
                if s.node_timing(n) == Timing::Realtime {
                    add(
                        str_param(n, "sim_status_topic").unwrap_or(names::SIMULATOR_STATUS.into()),
                        "acrobot_msgs/msg/SimulatorStatus",
                        "command",
                    );
                }
            }
            NodeKind::Hybrid | NodeKind::Composed => {
                add(str_param(n, "effort_topic").unwrap_or(names::EFFORT.into()), "std_msgs/msg/Float64", "command");
                add(
                    str_param(n, "status_topic").unwrap_or(names::EFFORT_STATUS.into()),
                    "acrobot_msgs/msg/ControllerStatus",
                    "command",
                );
                if n.kind == NodeKind::Hybrid {
                    add(
                        str_param(n, "hybrid_status_topic").unwrap_or(names::HYBRID_STATUS.into()),
                        "acrobot_msgs/msg/HybridStatus",
                        "command",
                    );
                }
            }
            NodeKind::Rl => {
                let label = rl_policy_label(&str_param(n, "policy").unwrap_or(DEFAULT_RL_POLICY.into()));
                add(
                    str_param(n, "effort_topic").unwrap_or(format!("/rl/{label}/effort")),
                    "std_msgs/msg/Float64",
                    "command",
                );
                add(
                    str_param(n, "status_topic").unwrap_or(format!("/rl/{label}/status")),
                    "acrobot_msgs/msg/ControllerStatus",
                    "command",
                );
            }
            NodeKind::Recorder | NodeKind::Foxglove => continue,
            NodeKind::Estimator => {
                let topic = str_param(n, "estimate_topic").unwrap_or(ESTIMATED_JOINT_STATES.into());
                add(topic, "sensor_msgs/msg/JointState", "state");
            }
            NodeKind::Lqr | NodeKind::Mpc | NodeKind::Tvlqr | NodeKind::Constant => {
                add(
                    str_param(n, "effort_topic").unwrap_or(format!("/{}/effort", n.name)),
                    "std_msgs/msg/Float64",
                    "command",
                );
                add(
                    str_param(n, "status_topic").unwrap_or(format!("/{}/status", n.name)),
                    "acrobot_msgs/msg/ControllerStatus",
                    "command",
                );
            }
        }
        // Every node but the recorder logs through `RosNode::log`: `/rosout` (rcl_interfaces/msg/Log).
        add(names::ROSOUT.into(), "rcl_interfaces/msg/Log", "rosout");
    }
    out
}

/// What one node of a scenario publishes and subscribes (ROS topic names, defaults applied
/// as the node binaries apply them). The DDS Security permissions of a node's enclave
/// (`acrobot keystore enclave`) are derived from this.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct NodeEndpoints {
    pub name: String,
    pub kind: NodeKind,
    pub publish: Vec<String>,
    pub subscribe: Vec<String>,
    /// The recorder: may subscribe to every topic (and publishes none of the graph's).
    pub subscribe_all: bool,
}

/// Every node's endpoints (see [`NodeEndpoints`]).
///
/// | kind | publishes | subscribes |
/// |---|---|---|
/// | simulator | `joint_states_topic`, `clock_topic`, `/robot_description`, `/tf[_static]` | `effort_topic`, `status_topic` |
/// | hybrid (switcher) | `effort_topic`, `status_topic`, `hybrid_status_topic` | `state_topic`, each candidate's status topic |
/// | composed (switcher + candidates) | `effort_topic`, `status_topic` (default `/acrobot/…`) | `state_topic` |
/// | rl | `effort_topic`, `status_topic` (default `/rl/<policy>/…`) | `state_topic` |
/// | estimator | `estimate_topic` (default `/estimated/joint_states`) | `state_topic` |
/// | recorder | nothing | everything |
/// | any controller | `effort_topic`, `status_topic` (default `/<name>/…`) | `state_topic` |
pub fn node_endpoints(s: &Scenario) -> Vec<NodeEndpoints> {
    let state = |n: &NodeSpec| str_param(n, "state_topic").unwrap_or(names::JOINT_STATES.into());
    s.nodes
        .iter()
        .map(|n| {
            let (publish, subscribe, all) = match n.kind {
                NodeKind::Simulator => {
                    let mut p = vec![
                        str_param(n, "joint_states_topic").unwrap_or(names::JOINT_STATES.into()),
                        names::ROBOT_DESCRIPTION.into(),
                        names::TF.into(),
                        names::TF_STATIC.into(),
                    ];
                    if n.params.get("publish_clock").and_then(|v| v.as_bool()) != Some(false) {
                        p.push(str_param(n, "clock_topic").unwrap_or(names::CLOCK.into()));
                    }
                    if s.node_timing(n) == Timing::Realtime {
                        p.push(str_param(n, "sim_status_topic").unwrap_or(names::SIMULATOR_STATUS.into()));
                    }
                    let sub = vec![
                        str_param(n, "effort_topic").unwrap_or(names::EFFORT.into()),
                        str_param(n, "status_topic").unwrap_or(names::EFFORT_STATUS.into()),
                    ];
                    (p, sub, false)
                }
                NodeKind::Hybrid => {
                    let p = vec![
                        str_param(n, "effort_topic").unwrap_or(names::EFFORT.into()),
                        str_param(n, "status_topic").unwrap_or(names::EFFORT_STATUS.into()),
                        str_param(n, "hybrid_status_topic").unwrap_or(names::HYBRID_STATUS.into()),
                    ];
                    let strs = |k: &str| -> Option<Vec<String>> {
                        n.params
                            .get(k)
                            .and_then(|v| v.as_array())
                            .map(|a| a.iter().filter_map(|x| x.as_str().map(String::from)).collect())
                    };
                    let cands = strs("candidates")
                        .unwrap_or_else(|| crate::switcher_node::SwitcherNodeSettings::default().candidates);
                    let status = strs("candidate_status_topics")
                        .filter(|v| !v.is_empty())
                        .unwrap_or_else(|| cands.iter().map(|c| format!("/{c}/status")).collect());
                    let mut sub = vec![state(n)];
                    sub.extend(status);
                    (p, sub, false)
                }
                NodeKind::Composed => {
                    let p = vec![
                        str_param(n, "effort_topic").unwrap_or(names::EFFORT.into()),
                        str_param(n, "status_topic").unwrap_or(names::EFFORT_STATUS.into()),
                    ];
                    (p, vec![state(n)], false)
                }
                NodeKind::Rl => {
                    let label = rl_policy_label(&str_param(n, "policy").unwrap_or(DEFAULT_RL_POLICY.into()));
                    let p = vec![
                        str_param(n, "effort_topic").unwrap_or(format!("/rl/{label}/effort")),
                        str_param(n, "status_topic").unwrap_or(format!("/rl/{label}/status")),
                    ];
                    (p, vec![state(n)], false)
                }
                NodeKind::Recorder | NodeKind::Foxglove => {
                    (Vec::new(), graph_topics(s).into_iter().map(|t| t.name).collect(), true)
                }
                NodeKind::Estimator => (
                    vec![str_param(n, "estimate_topic").unwrap_or(ESTIMATED_JOINT_STATES.into())],
                    vec![state(n)],
                    false,
                ),
                NodeKind::Lqr | NodeKind::Mpc | NodeKind::Tvlqr | NodeKind::Constant => {
                    let p = vec![
                        str_param(n, "effort_topic").unwrap_or(format!("/{}/effort", n.name)),
                        str_param(n, "status_topic").unwrap_or(format!("/{}/status", n.name)),
                    ];
                    (p, vec![state(n)], false)
                }
            };
            NodeEndpoints { name: n.name.clone(), kind: n.kind, publish, subscribe, subscribe_all: all }
        })
        .collect()
}

/// How one node ended.
#[derive(Clone, Debug, Serialize)]
pub struct NodeOutcome {
    pub name: String,
    pub kind: NodeKind,
    pub exit_code: Option<i32>,
    pub signal: Option<i32>,
    /// Needed SIGKILL after the grace period.
    pub killed: bool,
    pub ok: bool,
    pub log: String,
    /// The node's `--json` summary, when it printed one.
    pub summary: Option<serde_json::Value>,
    /// What went wrong, in words.
    pub problem: Option<String>,
}

/// The launcher's result.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    pub scenario: String,
    pub run_dir: String,
    pub ok: bool,
    pub wall_s: f64,
    pub nodes: Vec<NodeOutcome>,
    /// Node instances ended mid-run by [`RunningScenario::stop_group`] (a restarted node also appears in `nodes`).
    pub stopped: Vec<NodeOutcome>,
    /// The keystore of a secured run (`acrobot run --secure`), each node with enclave `/<name>`.
    pub secured: Option<String>,
}

/// Launcher options.
#[derive(Clone, Debug, Default)]
pub struct LaunchOptions {
    /// The executable that understands `node <kind>` (normally `std::env::current_exe()`).
    pub exe: PathBuf,
    pub duration: Option<f64>,
    pub out: Option<PathBuf>,
    /// Nodes added to the scenario's for this run (e.g. the `foxglove` live view).
    pub extra_nodes: Vec<NodeSpec>,
    /// Node name → the network namespace it is started in (two hosts); absent: the launcher's own.
    pub node_netns: BTreeMap<String, Arc<OwnedFd>>,
    /// Environment variables set for every node (e.g. `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`).
    pub env: Vec<(String, String)>,
}

struct Running {
    spec: NodeSpec,
    child: Child,
    log: PathBuf,
    json: PathBuf,
    killed: bool,
}

fn send_signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a pid we spawned and have not reaped yet.
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig);
    }
}

fn wait_deadline(child: &mut Child, deadline: Instant) -> Option<std::process::ExitStatus> {
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Run a scenario file.
pub fn launch(scenario_file: &Path, opts: &LaunchOptions) -> Result<RunReport> {
    launch_secured(scenario_file, opts, None)
}

/// DDS Security settings of a launch ([`launch_secured`]).
#[derive(Clone, Debug)]
pub struct SecureLaunch {
    /// The SROS2 keystore (`acrobot keystore init`); every node `n` runs with enclave
    /// `/<n>` (`<keystore>/enclaves/<n>/`, made by `acrobot keystore enclave`).
    pub keystore: PathBuf,
    /// `ROS_SECURITY_STRATEGY` given to the nodes (`Enforce` unless told otherwise).
    pub strategy: String,
}

/// The environment variables that secure node `name` (the rcl conventions).
pub fn security_env(sec: &SecureLaunch, name: &str) -> Vec<(String, String)> {
    vec![
        ("ROS_SECURITY_ENABLE".into(), "true".into()),
        ("ROS_SECURITY_STRATEGY".into(), sec.strategy.clone()),
        ("ROS_SECURITY_KEYSTORE".into(), sec.keystore.display().to_string()),
        ("ROS_SECURITY_ENCLAVE_OVERRIDE".into(), format!("/{name}")),
    ]
}

/// [`launch`], with every node secured by `security` (None = a plain run). Before anything is
/// started, every node's enclave must exist in the keystore (else a [`RosError::Security`]
/// naming the missing enclaves and the command that makes them).
pub fn launch_secured(
    scenario_file: &Path,
    opts: &LaunchOptions,
    security: Option<&SecureLaunch>,
) -> Result<RunReport> {
    let sc = Scenario::load(scenario_file)?;
    launch_scenario(&sc, Some(scenario_file), opts, security)
}

/// Run a scenario given as a value ([`Scenario::new`], [`NodeSpec::with`]). `source` is the file it was
/// read from, copied into the run directory as `scenario.toml` (None: the value is written there).
pub fn launch_scenario(
    scenario: &Scenario,
    source: Option<&Path>,
    opts: &LaunchOptions,
    security: Option<&SecureLaunch>,
) -> Result<RunReport> {
    Ok(RunningScenario::start(scenario, source, opts, security)?.finish())
}

/// The two groups of a scenario's nodes, the two "hosts" of a distributed run: the **plant**
/// (simulator, recorder, Foxglove view) and the **brain** (the controllers and the switcher).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Group {
    Plant,
    Brain,
}

/// The group of a node kind.
pub fn group_of(kind: NodeKind) -> Group {
    match kind {
        NodeKind::Simulator | NodeKind::Recorder | NodeKind::Foxglove => Group::Plant,
        NodeKind::Lqr
        | NodeKind::Mpc
        | NodeKind::Tvlqr
        | NodeKind::Estimator
        | NodeKind::Hybrid
        | NodeKind::Composed
        | NodeKind::Constant
        | NodeKind::Rl => Group::Brain,
    }
}

/// How [`RunningScenario::stop_group`] stops its nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// SIGKILL: the host is lost (nothing is flushed, nothing said on the graph).
    Kill,
    /// SIGINT, then SIGKILL after the scenario's `grace`.
    Interrupt,
}

/// A scenario whose nodes are running: [`RunningScenario::start`] spawns every node (as
/// [`launch_scenario`] does), [`RunningScenario::stop_group`] / [`RunningScenario::start_group`]
/// take a group of nodes away and bring it back mid-run (the lost-host tests), and
/// [`RunningScenario::finish`] waits for the simulator, stops the rest and reports. A restarted
/// node `n` gets the same parameter file and logs to `logs/<n>.restart<i>.{log,json}`; the
/// instances a `stop_group` ended are reported in [`RunReport::stopped`] and do not fail the run.
pub struct RunningScenario {
    sc: Scenario,
    run_dir: PathBuf,
    scenario_file: PathBuf,
    opts: LaunchOptions,
    security: Option<SecureLaunch>,
    running: Vec<Running>,
    statuses: Vec<Option<std::process::ExitStatus>>,
    start: Instant,
    spawn_err: Option<String>,
    stopped: Vec<NodeOutcome>,
    restarts: std::collections::BTreeMap<String, usize>,
}

impl RunningScenario {
    /// Validate, make the run directory, start every node (recorder first, simulator last).
    pub fn start(
        scenario: &Scenario,
        source: Option<&Path>,
        opts: &LaunchOptions,
        security: Option<&SecureLaunch>,
    ) -> Result<Self> {
        let security = match security {
            None => None,
            Some(s) => Some(SecureLaunch { keystore: std::path::absolute(&s.keystore)?, strategy: s.strategy.clone() }),
        };
        let mut sc = scenario.clone();
        if let Some(d) = opts.duration {
            sc.duration = d;
        }
        if let Some(o) = &opts.out {
            sc.out = o.display().to_string();
        }
        sc.nodes.extend(opts.extra_nodes.iter().cloned());
        sc.validate()?;
        if let Some(sec) = &security {
            check_enclaves(&sc, source, sec)?;
        }
        let stamp =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis()).unwrap_or(0);
        let run_dir = PathBuf::from(&sc.out).join(format!("{}_{}", sc.name, stamp));
        std::fs::create_dir_all(run_dir.join("params"))?;
        std::fs::create_dir_all(run_dir.join("logs"))?;
        let scenario_file = run_dir.join("scenario.toml");
        match source {
            Some(f) => std::fs::copy(f, &scenario_file).map(|_| ())?,
            None => std::fs::write(&scenario_file, scenario.to_toml()?)?,
        }
        let start = Instant::now();
        let (running, spawn_err) = spawn_nodes(&sc, &run_dir, &scenario_file, opts, security.as_ref());
        let statuses = vec![None; running.len()];
        Ok(Self {
            sc,
            run_dir,
            scenario_file,
            opts: opts.clone(),
            security,
            running,
            statuses,
            start,
            spawn_err,
            stopped: Vec::new(),
            restarts: Default::default(),
        })
    }

    /// The run directory (`<out>/<name>_<ms>/`).
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    /// The scenario as run (options applied).
    pub fn scenario(&self) -> &Scenario {
        &self.sc
    }

    /// Names and process ids of the running nodes of `group`.
    pub fn pids(&self, group: Group) -> Vec<(String, u32)> {
        self.running
            .iter()
            .zip(&self.statuses)
            .filter(|(r, st)| st.is_none() && group_of(r.spec.kind) == group)
            .map(|(r, _)| (r.spec.name.clone(), r.child.id()))
            .collect()
    }

    /// The simulator has exited (the run is over).
    pub fn simulator_done(&mut self) -> bool {
        self.running.iter_mut().any(|r| r.spec.kind == NodeKind::Simulator && matches!(r.child.try_wait(), Ok(Some(_))))
    }

    /// Stop every running node of `group`; returns how each ended (also kept in [`RunReport::stopped`]).
    pub fn stop_group(&mut self, group: Group, how: Stop) -> Vec<NodeOutcome> {
        let idx: Vec<usize> = (0..self.running.len())
            .filter(|&i| self.statuses[i].is_none() && group_of(self.running[i].spec.kind) == group)
            .collect();
        for &i in &idx {
            let sig = if how == Stop::Kill { libc::SIGKILL } else { libc::SIGINT };
            send_signal(&self.running[i].child, sig);
        }
        let deadline = Instant::now() + Duration::from_secs_f64(if how == Stop::Kill { 5.0 } else { self.sc.grace });
        for &i in &idx {
            let r = &mut self.running[i];
            self.statuses[i] = wait_deadline(&mut r.child, deadline).or_else(|| {
                let _ = r.child.kill();
                r.killed = how == Stop::Interrupt;
                r.child.wait().ok()
            });
        }
        let mut out = Vec::new();
        for i in idx.into_iter().rev() {
            let r = self.running.remove(i);
            let st = self.statuses.remove(i);
            let mut o = outcome(&r, st, self.sc.grace);
            if how == Stop::Kill {
                // Killed on purpose: not a failure of the node.
                o.ok = true;
                o.problem = None;
            }
            out.push(o);
        }
        out.reverse();
        eprintln!("[launch] stopped {group:?}: {}", out.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", "));
        self.stopped.extend(out.iter().cloned());
        out
    }

    /// Start again every node of `group` that is not running (same parameters, new log files).
    pub fn start_group(&mut self, group: Group) -> Result<()> {
        let specs: Vec<NodeSpec> = self
            .sc
            .nodes
            .iter()
            .filter(|n| group_of(n.kind) == group)
            .filter(|n| !self.running.iter().zip(&self.statuses).any(|(r, st)| r.spec.name == n.name && st.is_none()))
            .cloned()
            .collect();
        for spec in specs {
            let gen = self.restarts.entry(spec.name.clone()).or_insert(0);
            *gen += 1;
            let tag = format!("{}.restart{gen}", spec.name);
            let r = spawn_node(
                &self.sc,
                &spec,
                &self.run_dir,
                &self.scenario_file,
                &self.opts,
                self.security.as_ref(),
                &tag,
            )?;
            eprintln!("[launch] restarted {} ({}) pid {}", spec.name, spec.kind, r.child.id());
            self.running.push(r);
            self.statuses.push(None);
        }
        Ok(())
    }

    /// Wait for the simulator (bounded), stop every other node, report.
    pub fn finish(mut self) -> RunReport {
        let sc = &self.sc;
        if self.spawn_err.is_none() {
            wait_for_simulator(sc, &mut self.running, &mut self.statuses, self.start);
        }
        stop_all(&mut self.running, &mut self.statuses, sc.grace);
        let outcomes: Vec<NodeOutcome> =
            self.running.iter().zip(self.statuses.iter().copied()).map(|(r, st)| outcome(r, st, sc.grace)).collect();
        let ok = self.spawn_err.is_none() && outcomes.iter().all(|o| o.ok);
        if let Some(e) = &self.spawn_err {
            eprintln!("[launch] {e}");
        }
        for o in &outcomes {
            eprintln!("[launch] {:<18} {:<10} {}", o.name, o.kind, o.problem.as_deref().unwrap_or("ok"));
        }
        RunReport {
            scenario: sc.name.clone(),
            run_dir: self.run_dir.display().to_string(),
            ok,
            wall_s: self.start.elapsed().as_secs_f64(),
            nodes: outcomes,
            stopped: self.stopped,
            secured: self.security.map(|s| s.keystore.display().to_string()),
        }
    }
}

/// Every node of a secured launch needs its enclave in the keystore.
fn check_enclaves(sc: &Scenario, source: Option<&Path>, sec: &SecureLaunch) -> Result<()> {
    let missing: Vec<&str> =
        sc.nodes.iter().map(|n| n.name.as_str()).filter(|n| !sec.keystore.join("enclaves").join(n).is_dir()).collect();
    if missing.is_empty() {
        return Ok(());
    }
    let scenario = source.map(|f| f.display().to_string()).unwrap_or_else(|| "SCENARIO.toml".into());
    Err(RosError::Security {
        what: format!("keystore {}", sec.keystore.display()),
        reason: format!(
            "no enclave for node(s) {}: make them with `acrobot keystore enclave {} {} --scenario {scenario}`",
            missing.join(", "),
            sec.keystore.display(),
            missing.join(" "),
        ),
    })
}

/// Start every node (recorder first, controllers next, simulator last); stops at the first node that
/// cannot be started and says why.
fn spawn_nodes(
    sc: &Scenario,
    run_dir: &Path,
    scenario_file: &Path,
    opts: &LaunchOptions,
    security: Option<&SecureLaunch>,
) -> (Vec<Running>, Option<String>) {
    let mut order: Vec<&NodeSpec> = sc.nodes.iter().collect();
    order.sort_by_key(|n| match n.kind {
        NodeKind::Recorder | NodeKind::Foxglove => 0,
        NodeKind::Simulator => 2,
        _ => 1,
    });
    let mut running: Vec<Running> = Vec::new();
    for spec in order {
        match spawn_node(sc, spec, run_dir, scenario_file, opts, security, &spec.name) {
            Ok(r) => {
                eprintln!("[launch] started {} ({}) pid {}", spec.name, spec.kind, r.child.id());
                running.push(r);
            }
            Err(e) => return (running, Some(format!("cannot start {} ({}): {e}", spec.name, spec.kind))),
        }
    }
    (running, None)
}

#[allow(clippy::too_many_arguments)]
fn spawn_node(
    sc: &Scenario,
    spec: &NodeSpec,
    run_dir: &Path,
    scenario_file: &Path,
    opts: &LaunchOptions,
    security: Option<&SecureLaunch>,
    log_name: &str,
) -> Result<Running> {
    let params = sc.node_params(spec, run_dir, scenario_file);
    let pfile = run_dir.join("params").join(format!("{}.toml", spec.name));
    std::fs::write(&pfile, toml::to_string(&params).map_err(|e| RosError::Launch(e.to_string()))?)?;
    let log = run_dir.join("logs").join(format!("{log_name}.log"));
    let json = run_dir.join("logs").join(format!("{log_name}.json"));
    let mut cmd = Command::new(&opts.exe);
    cmd.envs(opts.env.iter().map(|(k, v)| (k, v)));
    if let Some(sec) = security {
        cmd.envs(security_env(sec, &spec.name));
    }
    if let Some(ns) = opts.node_netns.get(&spec.name) {
        enter_netns_before_exec(&mut cmd, ns.clone());
    }
    let child = cmd
        .arg("--json")
        .arg("node")
        .arg(spec.kind.as_str())
        .arg("--name")
        .arg(&spec.name)
        .arg("--params")
        .arg(&pfile)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&json)?)
        .stderr(std::fs::File::create(&log)?)
        .spawn()?;
    Ok(Running { spec: spec.clone(), child, log, json, killed: false })
}

/// The child of `cmd` enters the network namespace `ns` (an open `/proc/…/ns/net`) before exec.
fn enter_netns_before_exec(cmd: &mut Command, ns: Arc<OwnedFd>) {
    use std::os::unix::process::CommandExt;
    let raw = ns.as_raw_fd();
    // SAFETY: only setns(2) (async-signal-safe) runs between fork and exec; the descriptor is open in
    // the parent (the Arc lives in the closure) and therefore in the forked child.
    unsafe {
        cmd.pre_exec(move || {
            let _keep = &ns;
            if libc::setns(raw, libc::CLONE_NEWNET) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Wait (bounded) for the simulator, which ends the run; notes nodes that exit early.
fn wait_for_simulator(
    sc: &Scenario,
    running: &mut [Running],
    statuses: &mut [Option<std::process::ExitStatus>],
    start: Instant,
) {
    let Some(sim_i) = running.iter().position(|r| r.spec.kind == NodeKind::Simulator) else { return };
    let budget = sc.startup_timeout
        + match sc.timing {
            Timing::Realtime => sc.duration * 1.5 + 2.0,
            Timing::Lockstep => sc.duration * 10.0 + 10.0,
        };
    let deadline = start + Duration::from_secs_f64(budget);
    loop {
        if let Ok(Some(s)) = running[sim_i].child.try_wait() {
            statuses[sim_i] = Some(s);
            return;
        }
        for (i, r) in running.iter_mut().enumerate() {
            if i != sim_i && statuses[i].is_none() {
                if let Ok(Some(s)) = r.child.try_wait() {
                    eprintln!("[launch] {} exited early: {s}", r.spec.name);
                    statuses[i] = Some(s);
                }
            }
        }
        if Instant::now() >= deadline {
            eprintln!("[launch] simulator did not finish within {budget:.1} s; stopping the run");
            dump_stacks(running, statuses);
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A run that hangs says where: the threads of every node still running, by `gdb` (when it is on
/// the PATH), in full to `<node>.stacks.txt` beside the node's log and, on stderr, the top frames of
/// each thread that are in the project's or the DDS stack's code (what CI output can show).
fn dump_stacks(running: &[Running], statuses: &[Option<std::process::ExitStatus>]) {
    let gdb_found =
        std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join("gdb").is_file()));
    if !gdb_found {
        eprintln!("[launch] no gdb on the PATH: no thread stacks of the stuck nodes");
        return;
    }
    for (r, _) in running.iter().zip(statuses).filter(|(_, s)| s.is_none()) {
        let pid = r.child.id().to_string();
        let Some(text) = thread_stacks(r.child.id()) else { continue };
        let _ = std::fs::write(r.log.with_extension("stacks.txt"), text.as_bytes());
        eprintln!(
            "[launch] stacks of {} (pid {pid}), in full in {}:",
            r.spec.name,
            r.log.with_extension("stacks.txt").display()
        );
        for line in stack_summary(&text) {
            eprintln!("[launch]   {line}");
        }
    }
}

/// Every thread's stack of process `pid` (`gdb -batch`, at most 60 s; None without gdb or on failure).
pub fn thread_stacks(pid: u32) -> Option<String> {
    let out = Command::new("timeout")
        .args(["60", "gdb", "-q", "-batch", "-ex", "thread apply all bt 24", "-p", &pid.to_string()])
        .stdin(Stdio::null())
        .output()
        .ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Per thread of a `gdb thread apply all bt` dump: its name and its first four frames in rustdds,
/// ros2_client or the acrobot crates (function paths without arguments).
pub fn stack_summary(gdb: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut frames = 0;
    for line in gdb.lines() {
        if line.starts_with("Thread ") {
            out.push(line.chars().take(100).collect());
            frames = 0;
        } else if line.starts_with('#') && frames < 4 {
            let func = line.split(" in ").nth(1).unwrap_or(line).split(" (").next().unwrap_or("");
            // Drop the mangling hash (`::h0123456789abcdef`).
            let func = match func.rfind("::h") {
                Some(i) if func.len() - i == 19 => &func[..i],
                _ => func,
            };
            if ["rustdds::", "ros2_client::", "acrobot"].iter().any(|k| func.contains(k)) {
                out.push(format!("  {}", func.chars().take(110).collect::<String>()));
                frames += 1;
            }
        }
    }
    out
}

/// SIGINT to everything still running, SIGKILL after `grace` seconds.
fn stop_all(running: &mut [Running], statuses: &mut [Option<std::process::ExitStatus>], grace: f64) {
    for (i, r) in running.iter().enumerate() {
        if statuses[i].is_none() {
            send_signal(&r.child, libc::SIGINT);
        }
    }
    let grace_deadline = Instant::now() + Duration::from_secs_f64(grace);
    for (i, r) in running.iter_mut().enumerate() {
        if statuses[i].is_none() {
            statuses[i] = wait_deadline(&mut r.child, grace_deadline);
            if statuses[i].is_none() {
                let _ = r.child.kill();
                r.killed = true;
                statuses[i] = r.child.wait().ok();
            }
        }
    }
}

/// How one node ended, in words.
fn outcome(r: &Running, st: Option<std::process::ExitStatus>, grace: f64) -> NodeOutcome {
    use std::os::unix::process::ExitStatusExt;
    let exit_code = st.and_then(|s| s.code());
    let signal = st.and_then(|s| s.signal());
    let summary =
        std::fs::read_to_string(&r.json).ok().and_then(|t| t.lines().last().and_then(|l| serde_json::from_str(l).ok()));
    let problem = if r.killed {
        Some(format!("did not stop within {grace} s of SIGINT; killed"))
    } else if let Some(sig) = signal {
        Some(format!("died by signal {sig}"))
    } else if exit_code != Some(0) {
        let tail = std::fs::read_to_string(&r.log).unwrap_or_default();
        let last = tail.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_string();
        Some(format!("exit code {exit_code:?}: {last}"))
    } else {
        None
    };
    NodeOutcome {
        name: r.spec.name.clone(),
        kind: r.spec.kind,
        exit_code,
        signal,
        killed: r.killed,
        ok: problem.is_none(),
        log: r.log.display().to_string(),
        summary,
        problem,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stack_summary_keeps_thread_names_and_project_frames() {
        let gdb = "Thread 2 (Thread 0x7f (LWP 12) \"RustDDS Partici\"):\n\
            #0  0x1 in syscall () from /lib/libc.so.6\n\
            #1  0x2 in std::sys::sync::mutex::futex::Mutex::lock_contended ()\n\
            #2  0x3 in rustdds::security::security_plugins::SecurityPluginsHandle::get_plugins (self=0x5)\n\
            #3  0x4 in rustdds::rtps::writer::Writer::security_encode::h0123456789abcdef ()\n\
            Thread 1 (Thread 0x7e (LWP 11) \"acrobot\"):\n\
            #0  0x9 in acrobot_ros::simulator::run_simulator ()\n";
        let s = stack_summary(gdb);
        assert_eq!(s.len(), 5, "{s:?}");
        assert!(s[0].starts_with("Thread 2"));
        assert_eq!(s[1], "  rustdds::security::security_plugins::SecurityPluginsHandle::get_plugins");
        assert_eq!(s[2], "  rustdds::rtps::writer::Writer::security_encode");
        assert_eq!(s[4], "  acrobot_ros::simulator::run_simulator");
    }

    const SC: &str = r#"
name = "t"
duration = 1.0
[[nodes]]
name = "simulator"
kind = "simulator"
[[nodes]]
name = "lqr"
kind = "lqr"
[nodes.params]
effort_topic = "/acrobot/effort"
"#;

    #[test]
    fn scenario_parsing_and_params() {
        let s: Scenario = toml::from_str(SC).unwrap();
        s.validate().unwrap();
        let p = s.node_params(&s.nodes[0], Path::new("/tmp/run"), Path::new("sc.toml"));
        assert_eq!(p["duration"].as_float(), Some(1.0));
        assert_eq!(p["wait_subscribers"].as_integer(), Some(1));
        assert_eq!(p["timing"].as_str(), Some("lockstep"));
        let topics: Vec<String> = graph_topics(&s).into_iter().map(|t| t.name).collect();
        assert_eq!(
            topics,
            vec![
                "/joint_states",
                "/robot_description",
                "/tf",
                "/tf_static",
                "/clock",
                "/rosout",
                "/acrobot/effort",
                "/lqr/status"
            ]
        );
        let mut two = s.clone();
        two.nodes.push(two.nodes[0].clone());
        assert!(two.validate().is_err());
        assert!(toml::from_str::<Scenario>("name='x'\nduration=1\nbogus=2\nnodes=[]").is_err());
    }

    #[test]
    fn placement() {
        let mut s: Scenario = toml::from_str(SC).unwrap();
        assert_eq!(s.host_of(&s.nodes[0]), "plant");
        assert_eq!(s.host_of(&s.nodes[1]), "brain");
        s.placement.insert("lqr".into(), "plant".into());
        s.validate().unwrap();
        assert_eq!(s.host_of(&s.nodes[1]), "plant");
        let back: Scenario = toml::from_str(&s.to_toml().unwrap()).unwrap();
        assert_eq!(back.placement, s.placement);
        let mut unknown_node = s.clone();
        unknown_node.placement.insert("ghost".into(), "brain".into());
        let e = unknown_node.validate().unwrap_err().to_string();
        assert!(e.contains("placement.ghost"), "{e}");
        let mut unknown_host = s.clone();
        unknown_host.placement.insert("lqr".into(), "moon".into());
        let e = unknown_host.validate().unwrap_err().to_string();
        assert!(e.contains("placement.lqr") && e.contains("unknown host"), "{e}");
    }
}
