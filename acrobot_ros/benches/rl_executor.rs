//! Issue 8 speed goal: policy inference in the RL executor node, ≤ 20 µs per action.
//!
//! Two criterion benchmarks per policy (no DDS: the transport is the issue-5 round-trip
//! benchmark's business):
//!
//! * `rl_executor/infer/<policy>`: `PolicyController::control(t, x)` — the call the
//!   executor makes per state: x → o = [cos θ1, sin θ1, cos θ2, sin θ2, ω1, ω2] →
//!   normalization → 64×64 tanh MLP → clipped torque;
//! * `rl_executor/message/<policy>`: everything the executor does per received state
//!   besides the DDS write: the JointState CDR bytes decoded, the state looked up by
//!   joint name (`controller_node::state_of`), the policy called, the `std_msgs/Float64`
//!   and `acrobot_msgs/ControllerStatus` answers built and CDR-encoded.
//!
//! The numpy peer (`peers/policy_inference_bench.py`: the sidecar's recipe for one action)
//! is timed in the same run; the ratios are printed as one JSON line on stdout.
//! Policies: the course ones (policies/balance, policies/swingup_course) when shipped, and
//! the Task 5.3 policies/swingup.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use acrobot_msgs::{from_cdr, to_cdr, Float64, Header, JointState, Time};
use acrobot_rl::PolicyController;
use acrobot_ros::controller_node::{state_of, status_message};
use acrobot_ros::stamp::stamp;
use acrobot_sim::{Controller, State};
use criterion::{black_box, Criterion};

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

fn numpy_us(dir: &Path) -> Option<f64> {
    let py = workspace().join(".venv-peers/bin/python");
    let out = Command::new(py)
        .arg(workspace().join("peers/policy_inference_bench.py"))
        .arg(dir)
        .arg("20000")
        .output()
        .ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v["numpy_us_per_action"].as_f64()
}

fn states() -> Vec<State> {
    (0..256)
        .map(|k| {
            State::new(
                3.0 + (k as f64 * 0.37).sin(),
                (k as f64 * 0.91).cos(),
                (k as f64 * 1.3).sin(),
                (k as f64 * 0.7).cos(),
            )
        })
        .collect()
}

/// Mean µs per call of `f` over `n` calls (a plain loop beside criterion's estimate, for the JSON line).
fn mean_us(n: usize, mut f: impl FnMut(usize)) -> f64 {
    for i in 0..n / 10 {
        f(i);
    }
    let t0 = Instant::now();
    for i in 0..n {
        f(i);
    }
    1e6 * t0.elapsed().as_secs_f64() / n as f64
}

/// One executor answer without the DDS write: decode, look up the state, infer, encode both answers.
fn executor_step(bytes: &[u8], seq: u64, ctl: &mut PolicyController) -> (usize, f64) {
    let js: JointState = from_cdr(bytes).expect("decode");
    let x = state_of(&js).expect("state");
    let u = ctl.control(0.0, &x);
    let eff = to_cdr(&Float64 { data: u.u }).expect("encode");
    let st = to_cdr(&status_message("rl", &u, js.header.stamp, Time::ZERO, seq)).expect("encode");
    (eff.len() + st.len(), u.u)
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let mut rows = Vec::new();
    for name in ["balance", "swingup_course", "swingup"] {
        let dir = workspace().join("policies").join(name);
        if !dir.join("policy.json").exists() {
            eprintln!("rl_executor: {} not shipped yet, skipped", dir.display());
            continue;
        }
        let mut ctl = match PolicyController::load(&dir, acrobot_sim::Mode::Other) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("rl_executor: {}: {e}", dir.display());
                std::process::exit(1);
            }
        };
        let xs = states();
        let msgs: Vec<Vec<u8>> = xs
            .iter()
            .enumerate()
            .map(|(k, x)| {
                let js = JointState {
                    header: Header { stamp: stamp(k as f64 * 0.02), frame_id: String::new() },
                    name: vec!["shoulder".into(), "elbow".into()],
                    position: vec![x[0], x[1]],
                    velocity: vec![x[2], x[3]],
                    effort: vec![0.0, 0.0],
                };
                to_cdr(&js).expect("encode")
            })
            .collect();
        let mut i = 0usize;
        c.bench_function(&format!("rl_executor/infer/{name}"), |b| {
            b.iter(|| {
                i = (i + 1) & 255;
                black_box(ctl.control(0.0, black_box(&xs[i])))
            })
        });
        let message = |k: usize, ctl: &mut PolicyController| executor_step(&msgs[k & 255], k as u64, ctl);
        let mut j = 0usize;
        c.bench_function(&format!("rl_executor/message/{name}"), |b| {
            b.iter(|| {
                j += 1;
                black_box(message(j, &mut ctl))
            })
        });
        let infer_us = mean_us(20_000, |k| {
            black_box(ctl.control(0.0, &xs[k & 255]));
        });
        let message_us = mean_us(20_000, |k| {
            black_box(message(k, &mut ctl));
        });
        let numpy = numpy_us(&dir);
        if numpy.is_none() {
            eprintln!("rl_executor: numpy peer unavailable (run scripts/setup-peers)");
        }
        rows.push(serde_json::json!({
            "policy": name,
            "infer_us": infer_us,
            "message_us": message_us,
            "numpy_us_per_action": numpy,
            "numpy_over_infer": numpy.map(|n| n / infer_us),
            "goal_us": 20.0,
            "meets_goal": message_us <= 20.0,
        }));
    }
    c.final_summary();
    println!("{}", serde_json::json!({"bench": "rl_executor", "policies": rows}));
}
