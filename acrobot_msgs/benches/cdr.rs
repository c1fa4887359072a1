//! CDR encode/decode speed of the two hot messages (JointState every step from the simulator,
//! HybridStatus every step from the switcher), with Cyclone DDS's Python serializer timed in the
//! same run on the same values (`peers/cdr_bench.py`) for the ratio reported in BENCHMARKS.md.

use acrobot_msgs::*;
use criterion::{black_box, criterion_group, Criterion};
use std::time::Instant;

fn joint_state() -> JointState {
    JointState {
        header: Header::new(Time { sec: 12, nanosec: 340_000_000 }, ""),
        name: vec!["shoulder".into(), "elbow".into()],
        position: vec![3.1, -0.05],
        velocity: vec![0.2, 0.01],
        effort: vec![1.5, 0.0],
    }
}

fn hybrid_status() -> HybridStatus {
    HybridStatus {
        header: Header::new(Time { sec: 12, nanosec: 340_000_000 }, ""),
        mode: "balance".into(),
        active_candidate: "lqr".into(),
        effort: 1.5,
        state_stamp: Time { sec: 12, nanosec: 320_000_000 },
        switch_count: 1,
        last_switch_stamp: Time { sec: 4, nanosec: 0 },
        candidates: vec!["lqr".into(), "mpc".into()],
        candidate_age: vec![0.0, 0.02],
        candidate_stale: vec![false, false],
        fallback: false,
        fallback_reason: 0,
        fallback_detail: String::new(),
    }
}

fn bench(c: &mut Criterion) {
    let js = joint_state();
    let hs = hybrid_status();
    let js_bytes = to_cdr(&js).unwrap();
    let hs_bytes = to_cdr(&hs).unwrap();
    c.bench_function("to_cdr JointState", |b| b.iter(|| to_cdr(black_box(&js)).unwrap()));
    c.bench_function("from_cdr JointState", |b| b.iter(|| from_cdr::<JointState>(black_box(&js_bytes)).unwrap()));
    c.bench_function("to_cdr HybridStatus", |b| b.iter(|| to_cdr(black_box(&hs)).unwrap()));
    c.bench_function("from_cdr HybridStatus", |b| b.iter(|| from_cdr::<HybridStatus>(black_box(&hs_bytes)).unwrap()));
}

/// Best-of-5 mean time per call over `n` calls (the same statistic the Python peer reports).
fn best_of_5(n: u32, mut f: impl FnMut()) -> f64 {
    (0..5)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..n {
                f();
            }
            t0.elapsed().as_secs_f64() / n as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// Times ours and the Cyclone peer the same way in this run and prints the ratios.
fn ratios() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf();
    let py =
        std::env::var("ACROBOT_PEER_PYTHON").map(Into::into).unwrap_or_else(|_| root.join(".venv-peers/bin/python"));
    let out = std::process::Command::new(&py).arg(root.join("peers/cdr_bench.py")).arg("5000").output();
    let peer: serde_json::Value = match out {
        Ok(o) if o.status.success() => serde_json::from_slice(&o.stdout).expect("peer JSON"),
        Ok(o) => panic!("peers/cdr_bench.py failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => panic!("cannot run {} (run scripts/setup-peers): {e}", py.display()),
    };
    let js = joint_state();
    let hs = hybrid_status();
    let js_bytes = to_cdr(&js).unwrap();
    let hs_bytes = to_cdr(&hs).unwrap();
    let n = 200_000;
    let ours = [
        ("joint_state", "serialize_s", best_of_5(n, || drop(black_box(to_cdr(black_box(&js)).unwrap())))),
        (
            "joint_state",
            "deserialize_s",
            best_of_5(n, || drop(black_box(from_cdr::<JointState>(black_box(&js_bytes)).unwrap()))),
        ),
        ("hybrid_status", "serialize_s", best_of_5(n, || drop(black_box(to_cdr(black_box(&hs)).unwrap())))),
        (
            "hybrid_status",
            "deserialize_s",
            best_of_5(n, || drop(black_box(from_cdr::<HybridStatus>(black_box(&hs_bytes)).unwrap()))),
        ),
    ];
    let mut rows = Vec::new();
    for (case, what, t) in ours {
        let theirs = peer[case][what].as_f64().expect("peer time");
        eprintln!(
            "{case} {what}: ours {:.1} ns, Cyclone Python {:.1} ns, ratio {:.0}x",
            t * 1e9,
            theirs * 1e9,
            theirs / t
        );
        rows.push(serde_json::json!({"case": case, "op": what, "ours_s": t, "cyclone_python_s": theirs, "speedup": theirs / t}));
    }
    println!("{}", serde_json::json!({"cdr_vs_cyclone_python": rows}));
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    ratios();
}
