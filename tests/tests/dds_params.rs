//! ROS 2 parameters of every node kind, from an independent client: Cyclone DDS Python
//! (`peers/dds_params_cyclone.py`) calling the `rcl_interfaces` services the way
//! `ros2 param` does under rmw_cyclonedds (its request header, its topic and type names).
//!
//! 1. Every kind (simulator, lqr, mpc, tvlqr, estimator, hybrid, rl, constant, recorder) lists,
//!    gets (the values it was started with), describes, and answers sets: the live ones are
//!    applied and reported on `/parameter_events`, the refused ones say why (`read-only: …`) and change nothing.
//! 2. A live change changes the torque: lowering the LQR's `u_max` clips the effort it answers to the
//!    new limit, and new weights `q` give the gain python-control's `lqr` computes for them.
//! 3. Bad values (NaN, wrong type, out of range, unknown name, read-only `period`) sent to the LQR
//!    while a lockstep run goes on are refused, and the run equals the in-process run bit for bit.

mod dds_common;

use std::time::Duration;

use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_sim::{simulate_sampled, AcrobotParams, Integrator, Plant, SampledOptions, State};
use dds_common::*;
use serde_json::{json, Value};

fn peer(domain: u16, plan: &Value) -> Value {
    peer_watching(domain, plan, &mut [])
}

/// [`peer`]; when an operation fails, the thread stacks of `nodes` still running are printed first
/// (a node that never served its parameters shows where it stopped).
fn peer_watching(domain: u16, plan: &Value, nodes: &mut [std::process::Child]) -> Value {
    let d = domain.to_string();
    let out = tests::peer::run_peer_with_env(
        "dds_params_cyclone.py",
        &[],
        Some(&plan.to_string()),
        &[("ROS_DOMAIN_ID", d.as_str())],
    );
    assert_eq!(out["msg_fields_match"], true, "rcl_interfaces field orders differ from rosbags: {}", out["mismatch"]);
    for op in out["ops"].as_array().expect("ops") {
        if op.get("error").is_some() {
            for c in nodes.iter_mut() {
                if !matches!(c.try_wait(), Ok(None)) {
                    continue;
                }
                let stacks = acrobot_ros::launch::thread_stacks(c.id()).unwrap_or_default();
                eprintln!("stacks of pid {}:\n{}", c.id(), acrobot_ros::launch::stack_summary(&stacks).join("\n"));
            }
        }
        assert!(op.get("error").is_none(), "peer op failed: {op}");
    }
    out
}

fn results(op: &Value) -> Vec<(bool, String)> {
    op["results"]
        .as_array()
        .expect("results")
        .iter()
        .map(|r| (r["successful"].as_bool().unwrap(), r["reason"].as_str().unwrap().to_string()))
        .collect()
}

fn dbl(name: &str, v: Value) -> Value {
    json!({"name": name, "type": "double", "value": v})
}

/// What each kind is started with, one live set (if any) and its read-only parameter.
struct Kind {
    kind: &'static str,
    name: &'static str,
    sets: Vec<String>,
    /// (name, the value we started it with)
    started: Vec<(&'static str, Value)>,
    live: Option<(&'static str, Value)>,
    /// A NaN for this live double must be refused.
    nan_target: Option<&'static str>,
    /// A double parameter whose set must be refused as read-only.
    refused: &'static str,
}

fn kinds(dir: &std::path::Path) -> Vec<Kind> {
    let d = |x: f64| json!({"type": "double", "value": x});
    let root = tests::peer::workspace_root();
    let policy = root.join("policies/balance").display().to_string();
    let trajectory = root.join("trajectories/swingup_T5_N100.json").display().to_string();
    let robust_trajectory = root.join(acrobot_control::robust::TRAJECTORY).display().to_string();
    vec![
        Kind {
            kind: "simulator",
            name: "simulator",
            sets: vec!["duration=7.5".into(), "wait_subscribers=99".into(), "discovery_timeout=100.0".into()],
            started: vec![("duration", d(7.5)), ("period", d(0.02))],
            live: None,
            nan_target: None,
            refused: "period",
        },
        Kind {
            kind: "lqr",
            name: "lqr",
            sets: vec!["u_max=4.5".into(), "r=2.0".into()],
            started: vec![("u_max", d(4.5)), ("r", d(2.0)), ("period", d(0.02))],
            live: Some(("u_max", json!(3.25))),
            nan_target: Some("r"),
            refused: "period",
        },
        Kind {
            kind: "mpc",
            name: "mpc",
            sets: vec!["u_max=4.0".into(), "horizon=30".into(), format!("trajectory=\"{trajectory}\"")],
            started: vec![("u_max", d(4.0)), ("horizon", json!({"type": "integer", "value": 30}))],
            live: Some(("u_max", json!(3.5))),
            nan_target: Some("u_max"),
            refused: "period",
        },
        Kind {
            kind: "tvlqr",
            name: "tvlqr",
            sets: vec![format!("trajectory=\"{robust_trajectory}\""), "threshold=0.5".into()],
            started: vec![("threshold", d(0.5)), ("k_p", d(20.0))],
            live: None,
            nan_target: None,
            refused: "threshold",
        },
        Kind {
            kind: "estimator",
            name: "estimator",
            sets: vec!["velocity_gain=0.25".into()],
            started: vec![("velocity_gain", d(0.25)), ("period", d(0.02))],
            live: None,
            nan_target: None,
            refused: "delay_s",
        },
        Kind {
            kind: "hybrid",
            name: "hybrid_switcher",
            sets: vec!["enter_level=2.0".into()],
            started: vec![("enter_level", d(2.0)), ("u_max", d(5.0))],
            live: Some(("enter_level", json!(1.5))),
            nan_target: Some("enter_level"),
            refused: "period",
        },
        Kind {
            kind: "rl",
            name: "rl",
            // The shipped balance policy runs at 20 Hz.
            sets: vec![format!("policy=\"{policy}\""), "period=0.05".into()],
            started: vec![("period", d(0.05)), ("policy", json!({"type": "string", "value": policy}))],
            live: None,
            nan_target: None,
            refused: "period",
        },
        Kind {
            kind: "constant",
            name: "constant",
            sets: vec!["value=0.25".into()],
            started: vec![("value", d(0.25))],
            live: Some(("value", json!(-1.75))),
            nan_target: Some("value"),
            refused: "period",
        },
        Kind {
            kind: "recorder",
            name: "recorder",
            sets: vec![
                r#"topics=[{name="/joint_states", type="sensor_msgs/msg/JointState", qos="state"}]"#.into(),
                format!("run_dir=\"{}\"", dir.join("bags").display()),
                "bag_name=\"params_test\"".into(),
            ],
            started: vec![("bag_name", json!({"type": "string", "value": "params_test"}))],
            live: None,
            nan_target: None,
            refused: "flush_interval_s",
        },
    ]
}

#[test]
fn every_node_kind_lists_gets_describes_and_sets() {
    require_netns();
    let dir = scratch("dds_params_kinds");
    let domain = 91;
    let ks = kinds(&dir);
    let mut children: Vec<_> = ks.iter().map(|k| spawn_node(&dir, domain, k.kind, k.name, &k.sets)).collect();
    let mut ops = Vec::new();
    for k in &ks {
        let mut names: Vec<&str> = k.started.iter().map(|s| s.0).collect();
        names.push(k.refused);
        ops.push(json!({"op": "wait", "node": k.name, "timeout": 60.0}));
        ops.push(json!({"op": "list", "node": k.name}));
        ops.push(json!({"op": "get", "node": k.name, "names": names}));
        ops.push(json!({"op": "describe", "node": k.name, "names": [k.refused, "use_sim_time"]}));
        let mut params = vec![dbl(k.refused, json!(0.01))];
        if let Some((n, v)) = &k.live {
            params.push(dbl(n, v.clone()));
        }
        if let Some(n) = k.nan_target {
            params.push(dbl(n, json!("nan")));
        }
        ops.push(json!({"op": "set", "node": k.name, "parameters": params}));
        let mut after: Vec<&str> = vec![k.refused];
        if let Some((n, _)) = &k.live {
            after.push(n);
        }
        ops.push(json!({"op": "get", "node": k.name, "names": after}));
    }
    let out = peer_watching(domain, &json!({"ops": ops, "linger": 1.0}), &mut children);
    for c in &mut children {
        stop_child(c);
    }
    let ops = out["ops"].as_array().unwrap();
    let events = out["events"].as_array().unwrap();
    for (i, k) in ks.iter().enumerate() {
        let log = read_log(&dir, k.name);
        let o = &ops[i * 6..i * 6 + 6];
        let listed: Vec<&str> = o[1]["names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        for (n, _) in &k.started {
            assert!(listed.contains(n), "{}: `{n}` not listed in {listed:?}\n{log}", k.name);
        }
        assert!(listed.contains(&"use_sim_time"), "{}: {listed:?}", k.name);
        // get: the values the node was started with.
        for (j, (n, v)) in k.started.iter().enumerate() {
            assert_eq!(&o[2]["values"][j], v, "{}: get {n}", k.name);
        }
        // describe: the refused parameter and use_sim_time are read-only, with the reason.
        for d in o[3]["descriptors"].as_array().unwrap() {
            assert_eq!(d["read_only"], true, "{}: {d}", k.name);
            assert!(d["description"].as_str().unwrap().starts_with("read-only: "), "{}: {d}", k.name);
        }
        let r = results(&o[4]);
        let period_reason = &r[0].1;
        let want = format!("read-only: `{}`", k.refused);
        assert!(!r[0].0 && period_reason.starts_with(&want), "{}: {period_reason}", k.name);
        let mut j = 1;
        if let Some((n, v)) = &k.live {
            assert!(r[j].0, "{}: live set of {n} refused: {}\n{log}", k.name, r[j].1);
            // The get afterwards reads the new value, and /parameter_events reported exactly it.
            assert_eq!(o[5]["values"][1]["value"], *v, "{}: get {n} after the set", k.name);
            let fq = format!("/{}", k.name);
            let ev: Vec<&Value> = events.iter().filter(|e| e["node"] == fq.as_str()).collect();
            assert_eq!(ev.len(), 1, "{}: parameter events {ev:?}", k.name);
            assert_eq!(ev[0]["changed"], json!([{"name": n, "type": "double", "value": v}]), "{}", k.name);
            assert!(log.contains("parameter set:"), "{}: the node did not log the change:\n{log}", k.name);
            j += 1;
        } else {
            assert!(!events.iter().any(|e| e["node"] == format!("/{}", k.name).as_str()), "{}", k.name);
        }
        if let Some(n) = k.nan_target {
            assert!(!r[j].0 && r[j].1.contains("finite"), "{}: NaN for {n}: {:?}", k.name, r[j]);
        }
        // The refused parameter kept its value.
        assert_eq!(o[5]["values"][0], o[2]["values"][k.started.len()], "{}: {} changed", k.name, k.refused);
        assert_eq!(o[5]["values"][0]["type"], "double", "{}", k.name);
        eprintln!("{}: {} parameters; refused period: {period_reason}", k.name, listed.len());
    }
}

const X_PROBE: [f64; 4] = [std::f64::consts::PI - 0.05, 0.03, 0.1, -0.05];

fn probe(k: u32) -> Value {
    json!({"op": "probe", "topic": "/probe/joint_states", "effort_topic": "/lqr/effort", "k": k,
           "x": X_PROBE, "period": 0.02})
}

#[test]
fn live_lqr_parameters_change_the_torque() {
    require_netns();
    let dir = scratch("dds_params_live");
    let domain = 92;
    let mut lqr = spawn_node(&dir, domain, "lqr", "lqr", &["state_topic=\"/probe/joint_states\"".into()]);
    let bad = vec![
        dbl("period", json!(0.01)),
        dbl("u_max", json!("nan")),
        json!({"name": "u_max", "type": "integer", "value": 2}),
        json!({"name": "u_max", "type": "string", "value": "low"}),
        dbl("u_max", json!(-1.0)),
        dbl("r", json!(0.0)),
        json!({"name": "q", "type": "double_array", "value": [1.0, 1.0, 1.0]}),
        json!({"name": "q", "type": "double_array", "value": [1.0, "nan", 1.0, 1.0]}),
        dbl("no_such_parameter", json!(1.0)),
        dbl("params.m1", json!(2.0)),
    ];
    let plan = json!({"ops": [
        {"op": "wait", "node": "lqr"},
        probe(1),
        {"op": "get", "node": "lqr", "names": ["u_max"]},
    ]});
    let first = peer(domain, &plan);
    let e1 = first["ops"][1]["effort"].as_f64().expect("effort");
    assert!(e1.abs() > 0.2 && e1.abs() < 5.0, "probe state should need an unsaturated torque, got {e1}");
    let low = (e1.abs() / 2.0 * 1e6).round() / 1e6;
    let q2 = [30.0, 5.0, 2.0, 0.5];
    let plan = json!({"ops": [
        {"op": "wait", "node": "lqr"},
        {"op": "set", "node": "lqr", "parameters": [dbl("u_max", json!(low))]},
        probe(2),
        {"op": "set", "node": "lqr", "parameters": bad},
        probe(3),
        {"op": "get", "node": "lqr", "names": ["u_max", "q", "r", "period"]},
        {"op": "atomic", "node": "lqr", "parameters": [
            json!({"name": "q", "type": "double_array", "value": q2}), dbl("u_max", json!(50.0))]},
        probe(4),
    ]});
    let out = peer(domain, &plan);
    stop_child(&mut lqr);
    let ops = out["ops"].as_array().unwrap();
    let log = read_log(&dir, "lqr");
    assert_eq!(results(&ops[1]), vec![(true, String::new())], "{log}");
    // Lower u_max: the answer to the same state is clipped to the new limit.
    let e2 = ops[2]["effort"].as_f64().unwrap();
    assert_eq!(e2, e1.signum() * low, "after u_max = {low}: effort {e2} (was {e1})");
    // Every bad value refused with its reason; the node answers exactly as before.
    let r = results(&ops[3]);
    assert_eq!(r.len(), 10);
    assert!(r.iter().all(|(ok, _)| !ok), "{r:?}");
    let expect = [
        "read-only: `period`",
        "finite",
        "wrong type",
        "wrong type",
        "out of range",
        "out of range",
        "3 entries",
        "finite",
        "unknown parameter",
        "read-only: `params.m1`",
    ];
    for ((_, reason), want) in r.iter().zip(expect) {
        assert!(reason.contains(want), "reason `{reason}` should say `{want}`");
    }
    assert_eq!(ops[4]["effort"].as_f64().unwrap(), e2, "a refused set changed the torque");
    assert_eq!(ops[5]["values"][0]["value"], json!(low));
    assert_eq!(ops[5]["values"][1]["value"], json!([10.0, 10.0, 1.0, 1.0]));
    assert_eq!(ops[5]["values"][3]["value"], json!(0.02));
    // New weights: the gain python-control's lqr computes for Q = diag(q2), R = 1 (limit lifted).
    assert_eq!(results(&ops[6]), vec![(true, String::new())], "{log}");
    let e4 = ops[7]["effort"].as_f64().unwrap();
    let p = AcrobotParams::default();
    let q_rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| if i == j { q2[i] } else { 0.0 }).collect()).collect();
    let reference = tests::peer::run_peer(
        "lqr_control.py",
        &[],
        Some(&json!({"params": serde_json::to_value(p).unwrap(), "cases": [{"q": q_rows, "r": 1.0}]}).to_string()),
    );
    let k: Vec<f64> = reference["cases"][0]["K"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().clone())
        .map(|v| v.as_f64().unwrap())
        .collect();
    let e = [X_PROBE[0] - std::f64::consts::PI, X_PROBE[1], X_PROBE[2], X_PROBE[3]];
    let u_ref: f64 = -(0..4).map(|i| k[i] * e[i]).sum::<f64>();
    assert!((e4 - u_ref).abs() <= 1e-6 * (1.0 + u_ref.abs()), "q = {q2:?}: effort {e4}, python-control {u_ref}");
    assert!((e4 - e1).abs() > 1e-3, "the new weights did not change the torque ({e4} vs {e1})");
    // Two accepted sets → two events (the second with both parameters), none for the refusals.
    let ev = out["events"].as_array().unwrap();
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!(ev[0]["changed"], json!([{"name": "u_max", "type": "double", "value": low}]));
    eprintln!("u_max {low}: {e1} -> {e2}; q {q2:?}: {e4} (python-control {u_ref}); refusals: {r:?}");
}

#[test]
fn refused_sets_during_a_lockstep_run_leave_it_bit_identical() {
    require_netns();
    let dir = scratch("dds_params_run");
    let domain = 93;
    let x0 = [std::f64::consts::PI - 0.05, 0.05, 0.0, 0.0];
    let duration = 30.0;
    let traj = dir.join("sim.json");
    let mut lqr = spawn_node(
        &dir,
        domain,
        "lqr",
        "lqr",
        &["effort_topic=\"/acrobot/effort\"".into(), "status_topic=\"/acrobot/status\"".into()],
    );
    let mut sim = spawn_node(
        &dir,
        domain,
        "simulator",
        "simulator",
        &[
            format!("duration={duration}"),
            format!("x0=[{}, {}, {}, {}]", x0[0], x0[1], x0[2], x0[3]),
            "wait_subscribers=2".into(),
            format!("trajectory_out=\"{}\"", traj.display()),
        ],
    );
    let bad = json!([
        dbl("u_max", json!("nan")),
        json!({"name": "u_max", "type": "integer", "value": 1}),
        dbl("u_max", json!(-2.0)),
        dbl("period", json!(0.01)),
        dbl("nope", json!(1.0))
    ]);
    // The simulator waits for two readers of /joint_states: the LQR and, once its services are
    // matched, this client — so the run starts when the client is ready to send.
    let mut ops = vec![
        json!({"op": "wait", "node": "lqr"}),
        json!({"op": "subscribe_states"}),
        json!({"op": "wait_states", "n": 1}),
    ];
    for _ in 0..8 {
        ops.push(json!({"op": "set", "node": "lqr", "parameters": bad}));
    }
    ops.push(json!({"op": "wait_states", "n": 1501, "timeout": 60.0}));
    let out = peer(domain, &json!({"ops": ops}));
    let status = wait_child(&mut sim, Duration::from_secs(120), "simulator");
    assert!(status.success(), "simulator failed: {}", read_log(&dir, "simulator"));
    stop_child(&mut lqr);
    let run = load_run(&traj);
    let ops = out["ops"].as_array().unwrap();
    let n_states = out["joint_states"].as_array().unwrap().len();
    assert_eq!(run.t.len(), 1501);
    // The refusals happened while the run went on.
    let during = ops[3..11]
        .iter()
        .filter(|o| {
            o["states_before"].as_u64().unwrap() >= 1 && (o["states_after"].as_u64().unwrap() as usize) < n_states
        })
        .count();
    assert!(during >= 1, "no set landed during the run: {ops:?}");
    for o in &ops[3..11] {
        assert!(results(o).iter().all(|(ok, _)| !ok), "{o}");
    }
    assert!(out["events"].as_array().unwrap().is_empty());
    // And the run is the in-process run, bit for bit.
    let params = AcrobotParams::default();
    let plant = Plant::new(params, Integrator::default()).unwrap();
    let mut c = LqrController::upright(&params, &diag_q(&[10.0, 10.0, 1.0, 1.0]).unwrap(), 1.0, Some(5.0)).unwrap();
    let reference =
        simulate_sampled(&plant, &mut c, &State::from(x0), &SampledOptions::new(0.02, duration).with_u_max(5.0))
            .unwrap();
    let dx = max_state_diff(&run.x, &reference.x);
    let du = run.u.iter().zip(&reference.u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert_eq!(dx, 0.0, "state differs from the undisturbed in-process run by {dx:e}");
    assert_eq!(du, 0.0, "torque differs by {du:e}");
    eprintln!("{during} of 8 refused-set rounds landed during the {n_states}-state run; max |dx| = {dx}");
}
