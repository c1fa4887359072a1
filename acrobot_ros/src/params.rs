//! ROS 2 parameters that mean something: what `ros2 param list/get/set/describe` does on a node.
//!
//! Every node declares its whole settings table (nested tables as `a.b`) as parameters, plus
//! `use_sim_time`. Each parameter has a [`Rule`]:
//! * [`Rule::Live`]: a set is checked ([`Check`]: type, finiteness, range), handed to the node
//!   loop, and applied **between two control periods** by the node's [`LiveParameters`] hook (never
//!   while `Controller::control` runs). The service answers only after the loop applied it (or
//!   refused it, e.g. an LQR redesign that fails), so `successful = true` means the next period
//!   uses the new value. The change is then stored and published on `/parameter_events`
//!   (`rcl_interfaces/msg/ParameterEvent`, `changed_parameters`, node = the fully qualified name).
//! * [`Rule::ReadOnly`]: a set is refused with `read-only: <why>` and nothing changes.
//!
//! A refused set (unknown name, wrong type, NaN/∞, out of range, read-only) never reaches the
//! loop: the node keeps running exactly as before (`tests/tests/dds_params.rs` checks that a run
//! hammered with bad sets equals the undisturbed run bit for bit).
//!
//! # The services (why not ros2-client's)
//! ros2-client 0.12 serves the six `rcl_interfaces` services itself, but with
//! `ServiceMapping::Enhanced` hard-coded (`Spinner` in its `node.rs`: "TODO: parameterize"): no header
//! in the payload, the request identity in the `related_sample_identity` inline QoS, which is what
//! rmw_fastrtps does. rmw_cyclonedds (`rmw_node.cpp` `rmw_send_request`, `serdata.hpp`
//! `cdds_request_header_t`) instead prepends `{uint64 guid; int64 seq}` — the client writer's
//! instance id and a per-process counter — to the CDR payload of every request and echoes the same
//! 16 bytes in the reply; an Enhanced server reads those bytes as the request's first field and
//! fails. So the nodes switch ros2-client's services off and serve
//! `list_parameters`, `get_parameters`, `get_parameter_types`, `set_parameters`,
//! `set_parameters_atomically` and `describe_parameters` here (topics
//! `rq/<node>/<service>Request` / `rr/<node>/<service>Reply`, types
//! `rcl_interfaces::srv::dds_::<Service>_Request_` / `_Response_`), with the mapping of the
//! client's RMW: `RMW_IMPLEMENTATION` = `rmw_fastrtps_cpp` / `rmw_fastrtps_dynamic_cpp` → Enhanced,
//! anything else (unset, `rmw_cyclonedds_cpp`) → the Cyclone header. One mapping per node: both
//! use the same topic names, and a request cannot be told apart reliably from its bytes.
//!
//! `list_parameters` follows rclcpp: no prefixes → the names with fewer than `depth` dots
//! (`depth` 0 = all); with prefixes → the names equal to one or under `prefix.`.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use acrobot_sim::Controller;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces as rcl;
pub use ros2_client::ParameterValue;
use ros2_client::{Context, Name, Node, Publisher, Server, ServiceMapping, ServiceTypeName};

use crate::error::{Result, RosError};

/// The `rcl_interfaces` messages that carry a value, in the field order of the `.msg` files.
///
/// ros2-client 0.12's `parameters::raw::ParameterValue` swaps `bool_array_value` and
/// `integer_array_value` (ParameterValue.msg: `byte[]`, `bool[]`, `int64[]`, `float64[]`,
/// `string[]`), so a non-empty boolean or integer array would reach another RMW as the other
/// array; these structs follow the `.msg` order (checked by the Cyclone peer against the rosbags
/// Jazzy type store).
pub mod wire {
    use serde::{Deserialize, Serialize};

    use super::ParameterValue as Pv;

    /// rcl_interfaces/msg/ParameterValue.
    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct ParameterValue {
        pub r#type: u8,
        pub bool_value: bool,
        pub integer_value: i64,
        pub double_value: f64,
        pub string_value: String,
        pub byte_array_value: Vec<u8>,
        pub bool_array_value: Vec<bool>,
        pub integer_array_value: Vec<i64>,
        pub double_array_value: Vec<f64>,
        pub string_array_value: Vec<String>,
    }

    impl From<&Pv> for ParameterValue {
        fn from(v: &Pv) -> Self {
            let mut w = ParameterValue { r#type: Pv::to_parameter_type_raw(v), ..Default::default() };
            match v {
                Pv::NotSet => {}
                Pv::Boolean(b) => w.bool_value = *b,
                Pv::Integer(i) => w.integer_value = *i,
                Pv::Double(x) => w.double_value = *x,
                Pv::String(s) => w.string_value = s.clone(),
                Pv::ByteArray(a) => w.byte_array_value = a.clone(),
                Pv::BooleanArray(a) => w.bool_array_value = a.clone(),
                Pv::IntegerArray(a) => w.integer_array_value = a.clone(),
                Pv::DoubleArray(a) => w.double_array_value = a.clone(),
                Pv::StringArray(a) => w.string_array_value = a.clone(),
            }
            w
        }
    }

    impl From<ParameterValue> for Pv {
        fn from(w: ParameterValue) -> Pv {
            match w.r#type {
                1 => Pv::Boolean(w.bool_value),
                2 => Pv::Integer(w.integer_value),
                3 => Pv::Double(w.double_value),
                4 => Pv::String(w.string_value),
                5 => Pv::ByteArray(w.byte_array_value),
                6 => Pv::BooleanArray(w.bool_array_value),
                7 => Pv::IntegerArray(w.integer_array_value),
                8 => Pv::DoubleArray(w.double_array_value),
                9 => Pv::StringArray(w.string_array_value),
                _ => Pv::NotSet,
            }
        }
    }

    /// rcl_interfaces/msg/Parameter.
    #[derive(Clone, Debug, Serialize, Deserialize)]
    pub struct Parameter {
        pub name: String,
        pub value: ParameterValue,
    }

    /// rcl_interfaces/msg/ParameterEvent.
    #[derive(Clone, Debug, Serialize, Deserialize)]
    pub struct ParameterEvent {
        pub stamp: ros2_client::builtin_interfaces::Time,
        pub node: String,
        pub new_parameters: Vec<Parameter>,
        pub changed_parameters: Vec<Parameter>,
        pub deleted_parameters: Vec<Parameter>,
    }

    /// rcl_interfaces/srv/GetParameters response.
    #[derive(Clone, Debug, Serialize, Deserialize)]
    pub struct GetParametersResponse {
        pub values: Vec<ParameterValue>,
    }

    /// rcl_interfaces/srv/SetParameters and SetParametersAtomically request.
    #[derive(Clone, Debug, Serialize, Deserialize)]
    pub struct SetParametersRequest {
        pub parameters: Vec<Parameter>,
    }

    impl ros2_client::Message for ParameterEvent {}
    impl ros2_client::Message for GetParametersResponse {}
    impl ros2_client::Message for SetParametersRequest {}
}

/// How long a set waits for the node loop to reach a period boundary.
pub const APPLY_TIMEOUT: Duration = Duration::from_secs(5);

/// The value check of a live parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Check {
    /// A finite double with `min < v` (or `min <= v` when `min_inclusive`) and `v <= max`.
    Double { min: f64, min_inclusive: bool, max: f64 },
    /// A double array of exactly `len` finite entries, each `>= min`.
    DoubleArray { len: usize, min: f64 },
    /// An integer in `[min, max]`.
    Integer { min: i64, max: i64 },
}

impl Check {
    /// A finite double > 0.
    pub const POSITIVE: Check = Check::Double { min: 0.0, min_inclusive: false, max: f64::INFINITY };
    /// Any finite double.
    pub const FINITE: Check = Check::Double { min: f64::NEG_INFINITY, min_inclusive: true, max: f64::INFINITY };

    /// A double array of `len` finite entries >= 0.
    pub fn nonneg_array(len: usize) -> Check {
        Check::DoubleArray { len, min: 0.0 }
    }

    fn check(&self, name: &str, v: &ParameterValue) -> std::result::Result<(), String> {
        match (self, v) {
            (Check::Double { min, min_inclusive, max }, ParameterValue::Double(x)) => {
                let lower = if *min_inclusive { *x >= *min } else { *x > *min };
                if !x.is_finite() {
                    Err(format!("`{name}` = {x}: must be finite"))
                } else if !lower || *x > *max {
                    Err(format!("`{name}` = {x}: out of range ({})", self.text()))
                } else {
                    Ok(())
                }
            }
            (Check::DoubleArray { len, min }, ParameterValue::DoubleArray(a)) => {
                if a.len() != *len {
                    Err(format!("`{name}` has {} entries: must have {len}", a.len()))
                } else if let Some(x) = a.iter().find(|x| !x.is_finite() || **x < *min) {
                    Err(format!("`{name}` entry {x}: every entry must be finite and >= {min}"))
                } else {
                    Ok(())
                }
            }
            (Check::Integer { min, max }, ParameterValue::Integer(i)) => {
                if i < min || i > max {
                    Err(format!("`{name}` = {i}: out of range ({})", self.text()))
                } else {
                    Ok(())
                }
            }
            _ => Err(format!("`{name}`: wrong type {}", type_name(v))),
        }
    }

    /// The constraint in words (the descriptor's `additional_constraints`).
    pub fn text(&self) -> String {
        match self {
            Check::Double { min, min_inclusive, max } => {
                let lo = if min.is_finite() {
                    format!("{} {min}", if *min_inclusive { ">=" } else { ">" })
                } else {
                    "".into()
                };
                let hi = if max.is_finite() { format!("<= {max}") } else { "".into() };
                let parts: Vec<String> = ["finite".to_string(), lo, hi].into_iter().filter(|s| !s.is_empty()).collect();
                parts.join(", ")
            }
            Check::DoubleArray { len, min } => format!("{len} finite entries, each >= {min}"),
            Check::Integer { min, max } => format!("integer in [{min}, {max}]"),
        }
    }
}

/// What a set of one parameter does.
#[derive(Clone, Debug, PartialEq)]
pub enum Rule {
    /// Applied at the next period boundary after the check passes.
    Live(Check),
    /// Refused with `read-only: <reason>`.
    ReadOnly(String),
}

#[derive(Clone, Debug)]
struct Entry {
    value: ParameterValue,
    rule: Rule,
    description: String,
}

/// The parameters of one node: values, rules and descriptions.
#[derive(Clone, Debug, Default)]
pub struct ParamSpec {
    entries: BTreeMap<String, Entry>,
}

/// The ROS 2 name of a value's type (as `ros2 param describe` prints it).
pub fn type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "boolean",
        ParameterValue::Integer(_) => "integer",
        ParameterValue::Double(_) => "double",
        ParameterValue::String(_) => "string",
        ParameterValue::ByteArray(_) => "byte array",
        ParameterValue::BooleanArray(_) => "boolean array",
        ParameterValue::IntegerArray(_) => "integer array",
        ParameterValue::DoubleArray(_) => "double array",
        ParameterValue::StringArray(_) => "string array",
    }
}

/// Why a parameter of a running node cannot change (the default reasons by name).
pub fn default_reason(name: &str) -> String {
    let last = name.rsplit('.').next().unwrap_or(name);
    if name == "use_sim_time" {
        "the nodes take time from the state stamps (lockstep) or the wall clock, never from /clock".into()
    } else if last == "period" {
        "the period fixes the lockstep time recovery t = round(stamp/period)·period and every \
         discretization; restart the node (--set period=...)"
            .into()
    } else if last == "timing" {
        "the timing mode (lockstep / realtime) is the protocol every node of the run follows".into()
    } else if last.ends_with("topic") || last.ends_with("topics") || last == "candidates" || last == "topics" {
        "the node's publishers and subscriptions are created when it starts".into()
    } else if name.starts_with("params.") {
        "the plant model is fixed for a run (a model change is a new experiment: restart)".into()
    } else {
        "fixed when the node starts; restart the node with --set to change it".into()
    }
}

impl ParamSpec {
    /// Every `(name, value)` declared read-only (reasons from [`default_reason`]), plus `use_sim_time`.
    pub fn new(values: Vec<(String, ParameterValue)>) -> Self {
        let mut s = ParamSpec::default();
        s = s.declare(vec![("use_sim_time".into(), ParameterValue::Boolean(false))]);
        s.declare(values)
    }

    /// Declare more parameters (read-only, default reasons; a name declared again is replaced).
    pub fn declare(mut self, values: Vec<(String, ParameterValue)>) -> Self {
        for (name, value) in values {
            let rule = Rule::ReadOnly(default_reason(&name));
            self.entries.insert(name, Entry { value, rule, description: String::new() });
        }
        self
    }

    /// Make `name` live with `check` (applied to later sets, not to the value the node started with:
    /// the constant node may start at `nan` for fault tests); `description` says what a change does.
    /// Unknown names are an error.
    pub fn live(mut self, name: &str, check: Check, description: &str) -> Result<Self> {
        let e = self.entries.get_mut(name).ok_or_else(|| RosError::Settings {
            node: "-".into(),
            reason: format!("live parameter `{name}` is not declared"),
        })?;
        e.rule = Rule::Live(check);
        e.description = description.to_string();
        Ok(self)
    }

    /// Refuse `name` (or every parameter under `name.`) with this reason.
    pub fn read_only(mut self, name: &str, reason: &str) -> Self {
        for (k, e) in self.entries.iter_mut() {
            if k == name || k.strip_prefix(name).is_some_and(|r| r.starts_with('.')) {
                e.rule = Rule::ReadOnly(reason.to_string());
            }
        }
        self
    }

    /// The rule of `name`.
    pub fn rule(&self, name: &str) -> Option<&Rule> {
        self.entries.get(name).map(|e| &e.rule)
    }

    /// The current value (`NotSet` for unknown names).
    pub fn get(&self, name: &str) -> ParameterValue {
        self.entries.get(name).map(|e| e.value.clone()).unwrap_or(ParameterValue::NotSet)
    }

    /// Names of the live parameters.
    pub fn live_names(&self) -> Vec<String> {
        self.entries.iter().filter(|(_, e)| matches!(e.rule, Rule::Live(_))).map(|(k, _)| k.clone()).collect()
    }

    /// Every rule applied to a set of `name` to `value`, without applying it.
    pub fn check_set(&self, name: &str, value: &ParameterValue) -> std::result::Result<(), String> {
        let e = self.entries.get(name).ok_or_else(|| format!("unknown parameter `{name}` (not declared)"))?;
        match &e.rule {
            Rule::ReadOnly(why) => Err(format!("read-only: `{name}`: {why}")),
            Rule::Live(check) => {
                if std::mem::discriminant(&e.value) != std::mem::discriminant(value) {
                    return Err(format!(
                        "wrong type: `{name}` is of type {}, got type {} (doubles need a decimal point: 2.0, not 2)",
                        type_name(&e.value),
                        type_name(value)
                    ));
                }
                check.check(name, value)
            }
        }
    }

    fn store(&mut self, name: &str, value: ParameterValue) {
        if let Some(e) = self.entries.get_mut(name) {
            e.value = value;
        }
    }

    /// Answer `list_parameters` (rclcpp's semantics, see the module docs).
    pub fn list(&self, prefixes: &[String], depth: u64) -> rcl::ListParametersResult {
        let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
        let mut out = rcl::ListParametersResult { names: vec![], prefixes: vec![] };
        for name in self.entries.keys() {
            let all = prefixes.is_empty() && within(name);
            let under = prefixes.iter().any(|p| {
                name == p || name.strip_prefix(p.as_str()).and_then(|r| r.strip_prefix('.')).is_some_and(within)
            });
            if all || under {
                out.names.push(name.clone());
                if let Some((ns, _)) = name.rsplit_once('.') {
                    if !out.prefixes.iter().any(|p| p == ns) {
                        out.prefixes.push(ns.to_string());
                    }
                }
            }
        }
        out
    }

    /// Answer `describe_parameters` for one name.
    pub fn describe(&self, name: &str) -> raw::ParameterDescriptor {
        let (ptype, description, constraints, read_only) = match self.entries.get(name) {
            None => (0, "unknown parameter".to_string(), String::new(), true),
            Some(e) => {
                let t = ParameterValue::to_parameter_type_raw(&e.value);
                match &e.rule {
                    Rule::Live(c) => (t, format!("live: {}", e.description), c.text(), false),
                    Rule::ReadOnly(why) => (t, format!("read-only: {why}"), String::new(), true),
                }
            }
        };
        raw::ParameterDescriptor {
            name: name.to_string(),
            r#type: ptype,
            description,
            additional_constraints: constraints,
            read_only,
            dynamic_typing: false,
            floating_point_range: vec![],
            integer_range: vec![],
        }
    }
}

/// The hook a node's controller (or switching rule) offers for live parameters.
pub trait LiveParameters {
    /// Apply `changes` together — all or none — between two periods. The names and values
    /// passed the node's [`ParamSpec`] rules; an error (e.g. a redesign that fails) leaves the
    /// controller as it was and is the reason the client reads.
    fn set_parameters(&mut self, changes: &[(String, ParameterValue)]) -> std::result::Result<(), String>;

    /// One change.
    fn set_parameter(&mut self, name: &str, value: ParameterValue) -> std::result::Result<(), String> {
        self.set_parameters(&[(name.to_string(), value)])
    }
}

/// A controller with the live-parameter hook (what the controller node runs).
pub trait LiveController: Controller + LiveParameters {}
impl<T: Controller + LiveParameters> LiveController for T {}

/// A controller with no live parameters (every set is refused by the rules before it gets here).
pub struct NoLive<'a>(pub &'a mut dyn Controller);

impl Controller for NoLive<'_> {
    fn control(&mut self, t: f64, x: &acrobot_sim::State) -> acrobot_sim::Control {
        self.0.control(t, x)
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn name(&self) -> &str {
        self.0.name()
    }
}

impl LiveParameters for NoLive<'_> {
    fn set_parameters(&mut self, _: &[(String, ParameterValue)]) -> std::result::Result<(), String> {
        Err("this node has no live parameters".into())
    }
}

/// A parameter value as a TOML value (for rebuilding a settings struct from its table).
pub fn to_toml(v: &ParameterValue) -> Option<toml::Value> {
    use toml::Value as T;
    Some(match v {
        ParameterValue::NotSet | ParameterValue::ByteArray(_) => return None,
        ParameterValue::Boolean(b) => T::Boolean(*b),
        ParameterValue::Integer(i) => T::Integer(*i),
        ParameterValue::Double(x) => T::Float(*x),
        ParameterValue::String(s) => T::String(s.clone()),
        ParameterValue::BooleanArray(a) => T::Array(a.iter().map(|b| T::Boolean(*b)).collect()),
        ParameterValue::IntegerArray(a) => T::Array(a.iter().map(|i| T::Integer(*i)).collect()),
        ParameterValue::DoubleArray(a) => T::Array(a.iter().map(|x| T::Float(*x)).collect()),
        ParameterValue::StringArray(a) => T::Array(a.iter().map(|s| T::String(s.clone())).collect()),
    })
}

/// Set the dotted key `name` of `table` to `v`.
pub fn set_in_table(table: &mut toml::Table, name: &str, v: &ParameterValue) -> std::result::Result<(), String> {
    let value = to_toml(v).ok_or_else(|| format!("`{name}`: a {} cannot be stored", type_name(v)))?;
    let parts: Vec<&str> = name.split('.').collect();
    let mut cur = table;
    for p in &parts[..parts.len() - 1] {
        cur = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| format!("`{name}`: `{p}` is not a table"))?;
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// A controller rebuilt from its parameter table on every live change: `rebuild(table)` is the
/// same function that built it at start (e.g. the LQR design from `q`, `r`, `u_max`), so a live
/// change gives exactly the controller a restart with the new value would give.
pub struct Rebuild<C, F> {
    pub controller: C,
    table: toml::Table,
    rebuild: F,
}

impl<C: Controller, F: FnMut(&toml::Table) -> std::result::Result<C, String>> Rebuild<C, F> {
    /// `table` = the controller's full parameter table (defaults included).
    pub fn new(controller: C, table: toml::Table, rebuild: F) -> Self {
        Self { controller, table, rebuild }
    }
}

impl<C: Controller, F: Send> Controller for Rebuild<C, F> {
    fn control(&mut self, t: f64, x: &acrobot_sim::State) -> acrobot_sim::Control {
        self.controller.control(t, x)
    }
    fn reset(&mut self) {
        self.controller.reset()
    }
    fn name(&self) -> &str {
        self.controller.name()
    }
}

impl<C: Controller, F: FnMut(&toml::Table) -> std::result::Result<C, String>> LiveParameters for Rebuild<C, F> {
    fn set_parameters(&mut self, changes: &[(String, ParameterValue)]) -> std::result::Result<(), String> {
        let mut t = self.table.clone();
        for (name, v) in changes {
            set_in_table(&mut t, name, v)?;
        }
        let c = (self.rebuild)(&t)?;
        self.controller = c;
        self.table = t;
        Ok(())
    }
}

/// Live parameters of the LTV-MPC tracker: `u_max` (bounds and clamp of the next step),
/// `max_time_s` and `max_iter` (the QP caps). The plan of the last solve is kept.
impl LiveParameters for acrobot_control::mpc::MpcTracker {
    fn set_parameters(&mut self, changes: &[(String, ParameterValue)]) -> std::result::Result<(), String> {
        let mut next = self.settings().clone();
        for (name, v) in changes {
            match (name.as_str(), v) {
                ("u_max", ParameterValue::Double(x)) => next.u_max = *x,
                ("max_time_s", ParameterValue::Double(x)) => next.max_time_s = *x,
                ("max_iter", ParameterValue::Integer(i)) => {
                    next.max_iter = u32::try_from(*i).map_err(|_| format!("max_iter = {i} out of range"))?
                }
                _ => return Err(format!("`{name}` is not a live parameter of the MPC tracker")),
            }
        }
        next.validate().map_err(|e| e.to_string())?;
        let (old_iter, old_time) = (self.settings().max_iter, self.settings().max_time_s);
        self.set_solver_limits(next.max_iter, next.max_time_s).map_err(|e| e.to_string())?;
        if let Err(e) = self.set_u_max(next.u_max) {
            let _ = self.set_solver_limits(old_iter, old_time);
            return Err(e.to_string());
        }
        Ok(())
    }
}

/// Live parameter of the hybrid switching rule: `enter_level` (c_in; c_out keeps its ratio).
impl LiveParameters for acrobot_control::hybrid::Switcher {
    fn set_parameters(&mut self, changes: &[(String, ParameterValue)]) -> std::result::Result<(), String> {
        let mut level = self.settings().enter_level;
        for (name, v) in changes {
            match (name.as_str(), v) {
                ("enter_level", ParameterValue::Double(x)) => level = *x,
                _ => return Err(format!("`{name}` is not a live parameter of the switcher")),
            }
        }
        self.set_enter_level(level).map_err(|e| e.to_string())
    }
}

/// The rules of the `lqr` node (`acrobot node lqr`): `q`, `r`, `u_max` live (the gain K is
/// redesigned by the same CARE solve as at start; `u_max` is the clamp |u| ≤ u_max), the plant
/// model `params.*` read-only.
pub fn lqr_rules(spec: ParamSpec) -> Result<ParamSpec> {
    Ok(spec
        .live("q", Check::nonneg_array(4), "Q = diag(q); K is redesigned (CARE) for the next period")?
        .live("r", Check::POSITIVE, "R; K is redesigned (CARE) for the next period")?
        .live("u_max", Check::POSITIVE, "torque limit: |u| <= u_max from the next period")?
        .read_only("params", "the LQR's plant model is fixed for a run (restart with --set params.<name>=...)"))
}

/// The rules of the `mpc` node: `u_max` (the QP bounds and the clamp of the next step),
/// `max_time_s` and `max_iter` (the QP caps) live; the reference, horizon, weights and terminal
/// cost read-only (the condensed QP and the terminal Riccati sweep are built for them at start).
pub fn mpc_rules(spec: ParamSpec) -> Result<ParamSpec> {
    let why = "the condensed QP and the terminal Riccati sweep along the reference are built for it at start";
    Ok(spec
        .live("u_max", Check::POSITIVE, "torque limit of the next QP and its clamp")?
        .live("max_time_s", Check::POSITIVE, "time cap of the next QP solves [s]")?
        .live("max_iter", Check::Integer { min: 1, max: 100_000 }, "iteration cap of the next QP solves")?
        .read_only("trajectory", why)
        .read_only("horizon", why)
        .read_only("q", why)
        .read_only("r", why)
        .read_only("terminal", why))
}

/// The rules of the `tvlqr` node: nothing live (the Riccati ODE along the reference is solved for
/// these weights and this limit at start; the fallback's settings decide when the tracker is lost,
/// which a run must not change under it).
pub fn tvlqr_rules(spec: ParamSpec) -> ParamSpec {
    let why = "the TVLQR gains along the reference are solved for it at start";
    let lost = "when the tracker counts as lost is part of the design fixed at start";
    let energy = "the energy fallback is built at start (the study's tvlqr-lqr design)";
    let mut spec = spec;
    for k in ["trajectory", "q", "r", "u_max"] {
        spec = spec.read_only(k, why);
    }
    for k in ["energy_fallback", "error_weights", "threshold", "grace_s"] {
        spec = spec.read_only(k, lost);
    }
    for k in ["k_e", "k_p", "k_d", "kick_torque", "kick_energy"] {
        spec = spec.read_only(k, energy);
    }
    spec
}

/// The rules of the `estimator` node: nothing live (the observer's estimate and its torque
/// history were built with these gains and this model; a change mid-run has no in-process twin).
pub fn estimator_rules(spec: ParamSpec) -> ParamSpec {
    let why = "the estimate carried from period to period was built with it";
    let mut spec = spec;
    for k in ["position_gain", "position_to_velocity_gain", "velocity_gain", "delay_s", "u_max", "substeps"] {
        spec = spec.read_only(k, why);
    }
    spec.read_only("params", "the estimator's model is fixed for a run (restart with --set params.<name>=...)")
}

/// The rules of the `hybrid` switcher node: `enter_level` (c_in of V(x) = eᵀ S e < c_in) live;
/// `u_max` read-only (c_in was estimated from the basin of the LQR saturated at this u_max), the
/// LQR design and the basin estimate read-only.
pub fn hybrid_rules(spec: ParamSpec) -> Result<ParamSpec> {
    let why = "S and the estimated switching level come from this LQR design at start";
    Ok(spec
        .live("enter_level", Check::POSITIVE, "switching level c_in of the next decision (c_out keeps its ratio)")?
        .read_only("u_max", "the switching level was estimated from the basin of the LQR saturated at this u_max")
        .read_only("lqr_q", why)
        .read_only("lqr_r", why)
        .read_only("params", why)
        .read_only("basin_samples", why)
        .read_only("basin_grid", why)
        .read_only("seed", why))
}

/// The rules of the `constant` node: `value` live (any finite torque; start the node with
/// `value = nan` for fault tests — a live set must be finite).
pub fn constant_rules(spec: ParamSpec, value: f64) -> Result<ParamSpec> {
    // Declared explicitly: a JSON round trip (`node::parameters_of`) turns NaN and ±∞ into null.
    spec.declare(vec![("value".into(), ParameterValue::Double(value))]).live(
        "value",
        Check::FINITE,
        "the torque published from the next period",
    )
}

/// The rules of the `rl` node: nothing live (the policy is loaded and checked at start: observation
/// size, control period; its topics are named after it).
pub fn rl_rules(spec: ParamSpec) -> ParamSpec {
    spec.read_only("policy", "the policy is loaded and checked (observation size, control period) at start")
        .read_only("mode", "the mode the policy reports is part of the hybrid graph fixed at start")
}

const WAITING: u8 = 0;
const APPLIED: u8 = 1;
const CANCELLED: u8 = 2;

/// One set waiting for the node loop.
struct Pending {
    changes: Vec<(String, ParameterValue)>,
    state: Arc<Mutex<u8>>,
    reply: mpsc::Sender<std::result::Result<(), String>>,
}

/// The node loop's end of the parameter channel: call [`ParamInbox::apply`] between periods.
pub struct ParamInbox {
    rx: mpsc::Receiver<Pending>,
}

impl ParamInbox {
    /// Apply every waiting set to `target` (non-blocking); returns one log line per set.
    pub fn apply(&self, target: &mut dyn LiveParameters) -> Vec<String> {
        let mut lines = Vec::new();
        while let Ok(p) = self.rx.try_recv() {
            let Ok(mut state) = p.state.lock() else { continue };
            if *state == CANCELLED {
                continue;
            }
            let r = target.set_parameters(&p.changes);
            let what: Vec<String> = p.changes.iter().map(|(k, v)| format!("{k} = {}", show(v))).collect();
            lines.push(match &r {
                Ok(()) => format!("parameter set: {} (from the next period)", what.join(", ")),
                Err(e) => format!("parameter set refused: {}: {e}", what.join(", ")),
            });
            if r.is_ok() {
                *state = APPLIED;
            }
            let _ = p.reply.send(r);
        }
        lines
    }
}

/// A value as `ros2 param get` would print it.
pub fn show(v: &ParameterValue) -> String {
    match v {
        ParameterValue::NotSet => "not set".into(),
        ParameterValue::Boolean(b) => b.to_string(),
        ParameterValue::Integer(i) => i.to_string(),
        ParameterValue::Double(x) => format!("{x:?}"),
        ParameterValue::String(s) => s.clone(),
        ParameterValue::DoubleArray(a) => format!("{a:?}"),
        ParameterValue::IntegerArray(a) => format!("{a:?}"),
        ParameterValue::BooleanArray(a) => format!("{a:?}"),
        ParameterValue::StringArray(a) => format!("{a:?}"),
        ParameterValue::ByteArray(a) => format!("{a:?}"),
    }
}

/// The service mapping of the clients' RMW (see the module docs).
pub fn service_mapping_from_env() -> ServiceMapping {
    match std::env::var("RMW_IMPLEMENTATION").as_deref() {
        Ok("rmw_fastrtps_cpp") | Ok("rmw_fastrtps_dynamic_cpp") => ServiceMapping::Enhanced,
        _ => ServiceMapping::Cyclone,
    }
}

struct Servers {
    list: Server<rcl::ListParametersRequest, rcl::ListParametersResponse>,
    get: Server<rcl::GetParametersRequest, wire::GetParametersResponse>,
    types: Server<rcl::GetParameterTypesRequest, rcl::GetParameterTypesResponse>,
    set: Server<wire::SetParametersRequest, rcl::SetParametersResponse>,
    atomic: Server<wire::SetParametersRequest, rcl::SetParametersAtomicallyResponse>,
    describe: Server<rcl::DescribeParametersRequest, rcl::DescribeParametersResponse>,
}

struct Shared {
    spec: Mutex<ParamSpec>,
    to_loop: Mutex<mpsc::Sender<Pending>>,
    events: Publisher<wire::ParameterEvent>,
    fq_name: String,
    label: String,
}

/// The parameter services of one node, answered on their own thread until dropped or shutdown.
pub struct ParamServer {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for ParamServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn server<Req, Resp>(node: &mut Node, mapping: ServiceMapping, service: &str, ty: &str) -> Result<Server<Req, Resp>>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let fq = node.fully_qualified_name();
    let name = Name::new(&fq, service).map_err(|e| RosError::create(format!("service {service}"), format!("{e:?}")))?;
    let qos = crate::qos::command();
    node.create_server(mapping, &name, &ServiceTypeName::new("rcl_interfaces", ty), qos.clone(), qos)
        .map_err(|e| RosError::create(format!("service {fq}/{service}"), format!("{e:?}")))
}

impl ParamServer {
    /// Create the six services and the `/parameter_events` writer on `node` and start answering.
    pub fn start(
        ctx: &Context,
        node: &mut Node,
        spec: ParamSpec,
        shutdown: Arc<AtomicBool>,
    ) -> Result<(Self, ParamInbox)> {
        let m = service_mapping_from_env();
        let servers = Servers {
            list: server(node, m, "list_parameters", "ListParameters")?,
            get: server(node, m, "get_parameters", "GetParameters")?,
            types: server(node, m, "get_parameter_types", "GetParameterTypes")?,
            set: server(node, m, "set_parameters", "SetParameters")?,
            atomic: server(node, m, "set_parameters_atomically", "SetParametersAtomically")?,
            describe: server(node, m, "describe_parameters", "DescribeParameters")?,
        };
        let topic = ctx.get_parameter_events_topic();
        let events = node
            .create_publisher::<wire::ParameterEvent>(&topic, None)
            .map_err(|e| RosError::create("publisher /parameter_events", e))?;
        let (tx, rx) = mpsc::channel();
        let fq_name = node.fully_qualified_name();
        let label = fq_name.trim_start_matches('/').to_string();
        let shared = Arc::new(Shared { spec: Mutex::new(spec), to_loop: Mutex::new(tx), events, fq_name, label });
        let stop = Arc::new(AtomicBool::new(false));
        let st = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("params".into())
            .spawn(move || serve(&servers, &shared, &st, &shutdown))
            .map_err(RosError::Io)?;
        Ok((Self { stop, thread: Some(thread) }, ParamInbox { rx }))
    }
}

fn serve(s: &Servers, sh: &Shared, stop: &AtomicBool, shutdown: &AtomicBool) {
    let mut errors = 0u64;
    let mut report = |what: &str, e: String| {
        errors += 1;
        if errors <= 5 || errors.is_multiple_of(100) {
            eprintln!("[{}] parameter service {what}: {e} ({errors} so far)", sh.label);
        }
    };
    while !stop.load(Ordering::SeqCst) && !shutdown.load(Ordering::SeqCst) {
        let mut busy = false;
        match s.list.receive_request() {
            Ok(Some((id, req))) => {
                busy = true;
                let result = lock(&sh.spec).list(&req.prefixes, req.depth);
                if let Err(e) = s.list.send_response(id, rcl::ListParametersResponse { result }) {
                    report("list reply", format!("{e:?}"));
                }
            }
            Ok(None) => {}
            Err(e) => report("list request", format!("{e:?}")),
        }
        match s.get.receive_request() {
            Ok(Some((id, req))) => {
                busy = true;
                let spec = lock(&sh.spec);
                let values = req.names.iter().map(|n| wire::ParameterValue::from(&spec.get(n))).collect();
                drop(spec);
                if let Err(e) = s.get.send_response(id, wire::GetParametersResponse { values }) {
                    report("get reply", format!("{e:?}"));
                }
            }
            Ok(None) => {}
            Err(e) => report("get request", format!("{e:?}")),
        }
        match s.types.receive_request() {
            Ok(Some((id, req))) => {
                busy = true;
                let spec = lock(&sh.spec);
                let values = req.names.iter().map(|n| ParameterValue::to_parameter_type_raw(&spec.get(n))).collect();
                drop(spec);
                if let Err(e) = s.types.send_response(id, rcl::GetParameterTypesResponse { values }) {
                    report("get_parameter_types reply", format!("{e:?}"));
                }
            }
            Ok(None) => {}
            Err(e) => report("get_parameter_types request", format!("{e:?}")),
        }
        match s.describe.receive_request() {
            Ok(Some((id, req))) => {
                busy = true;
                let spec = lock(&sh.spec);
                let values = req.names.iter().map(|n| spec.describe(n)).collect();
                drop(spec);
                if let Err(e) = s.describe.send_response(id, rcl::DescribeParametersResponse { values }) {
                    report("describe reply", format!("{e:?}"));
                }
            }
            Ok(None) => {}
            Err(e) => report("describe request", format!("{e:?}")),
        }
        match s.set.receive_request() {
            Ok(Some((id, req))) => {
                busy = true;
                // rclcpp's set_parameters: each parameter on its own, one result each.
                let results =
                    req.parameters.into_iter().map(|p| set_many(sh, vec![(p.name, p.value.into())]).into()).collect();
                if let Err(e) = s.set.send_response(id, rcl::SetParametersResponse { results }) {
                    report("set reply", format!("{e:?}"));
                }
            }
            Ok(None) => {}
            Err(e) => report("set request", format!("{e:?}")),
        }
        match s.atomic.receive_request() {
            Ok(Some((id, req))) => {
                busy = true;
                let changes = req.parameters.into_iter().map(|p| (p.name, p.value.into())).collect();
                let result = set_many(sh, changes).into();
                if let Err(e) = s.atomic.send_response(id, rcl::SetParametersAtomicallyResponse { result }) {
                    report("set_parameters_atomically reply", format!("{e:?}"));
                }
            }
            Ok(None) => {}
            Err(e) => report("set_parameters_atomically request", format!("{e:?}")),
        }
        if !busy {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Check `changes` against the rules, hand them to the loop, wait until applied, store, publish.
fn set_many(sh: &Shared, changes: Vec<(String, ParameterValue)>) -> std::result::Result<(), String> {
    if changes.is_empty() {
        return Ok(());
    }
    {
        let spec = lock(&sh.spec);
        for (name, v) in &changes {
            spec.check_set(name, v)?;
        }
    }
    let state = Arc::new(Mutex::new(WAITING));
    let (reply, answer) = mpsc::channel();
    lock(&sh.to_loop)
        .send(Pending { changes: changes.clone(), state: Arc::clone(&state), reply })
        .map_err(|_| "not applied: the node loop has stopped".to_string())?;
    match answer.recv_timeout(APPLY_TIMEOUT) {
        Ok(r) => r?,
        Err(_) => {
            let mut st = lock(&state);
            if *st != APPLIED {
                *st = CANCELLED;
                return Err(format!(
                    "not applied: the node did not reach a period boundary within {} s",
                    APPLY_TIMEOUT.as_secs()
                ));
            }
        }
    }
    let mut spec = lock(&sh.spec);
    for (name, v) in &changes {
        spec.store(name, v.clone());
    }
    drop(spec);
    let event = wire::ParameterEvent {
        stamp: ros2_client::builtin_interfaces::Time::now(),
        node: sh.fq_name.clone(),
        new_parameters: vec![],
        changed_parameters: changes
            .into_iter()
            .map(|(name, v)| wire::Parameter { value: wire::ParameterValue::from(&v), name })
            .collect(),
        deleted_parameters: vec![],
    };
    if let Err(e) = sh.events.publish(event) {
        eprintln!("[{}] /parameter_events: {e:?}", sh.label);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ParamSpec {
        ParamSpec::new(vec![
            ("period".into(), ParameterValue::Double(0.02)),
            ("u_max".into(), ParameterValue::Double(5.0)),
            ("q".into(), ParameterValue::DoubleArray(vec![10.0, 10.0, 1.0, 1.0])),
            ("params.m1".into(), ParameterValue::Double(1.0)),
            ("params.l1".into(), ParameterValue::Double(1.0)),
        ])
        .live("u_max", Check::POSITIVE, "clamp")
        .unwrap()
        .live("q", Check::nonneg_array(4), "redesign")
        .unwrap()
    }

    #[test]
    fn rules_refuse_with_reasons() {
        let s = spec();
        assert!(s.check_set("u_max", &ParameterValue::Double(2.0)).is_ok());
        let e = s.check_set("period", &ParameterValue::Double(0.01)).unwrap_err();
        assert!(e.starts_with("read-only: `period`"), "{e}");
        assert!(s.check_set("u_max", &ParameterValue::Double(f64::NAN)).unwrap_err().contains("finite"));
        assert!(s.check_set("u_max", &ParameterValue::Double(-1.0)).unwrap_err().contains("out of range"));
        assert!(s.check_set("u_max", &ParameterValue::Integer(2)).unwrap_err().starts_with("wrong type"));
        assert!(s.check_set("nope", &ParameterValue::Double(1.0)).unwrap_err().contains("unknown"));
        assert!(s.check_set("q", &ParameterValue::DoubleArray(vec![1.0; 3])).unwrap_err().contains("3 entries"));
        assert!(s.check_set("params.m1", &ParameterValue::Double(2.0)).unwrap_err().contains("plant model"));
        assert!(ParamSpec::new(vec![]).live("x", Check::FINITE, "").is_err());
    }

    #[test]
    fn list_follows_rclcpp() {
        let s = spec();
        let all = s.list(&[], 0);
        assert_eq!(all.names.len(), 6);
        assert_eq!(all.prefixes, vec!["params".to_string()]);
        assert_eq!(s.list(&[], 1).names, vec!["period", "q", "u_max", "use_sim_time"]);
        assert_eq!(s.list(&["params".into()], 0).names, vec!["params.l1", "params.m1"]);
        assert!(s.describe("period").read_only && !s.describe("u_max").read_only);
    }

    #[test]
    fn rebuild_applies_all_or_nothing() {
        struct K(f64);
        impl Controller for K {
            fn control(&mut self, _: f64, _: &acrobot_sim::State) -> acrobot_sim::Control {
                acrobot_sim::Control::new(self.0, acrobot_sim::Mode::Other)
            }
        }
        let mut t = toml::Table::new();
        t.insert("u_max".into(), toml::Value::Float(5.0));
        let mut r = Rebuild::new(K(5.0), t, |t: &toml::Table| {
            let u = t["u_max"].as_float().unwrap_or(0.0);
            if u > 3.0 {
                Err(format!("u_max = {u} too big"))
            } else {
                Ok(K(u))
            }
        });
        assert!(r.set_parameter("u_max", ParameterValue::Double(4.0)).is_err());
        assert_eq!(r.controller.0, 5.0);
        r.set_parameter("u_max", ParameterValue::Double(2.0)).unwrap();
        assert_eq!(r.controller.0, 2.0);
    }
}
