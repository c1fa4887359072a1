//! Policy inference per action (issue 8: ≤ 20 µs): state → observation → normalization →
//! 64×64 tanh MLP → clipped torque, through `PolicyController::torque` on the shipped
//! balancing and course swing-up policies; the numpy peer (`peers/policy_inference_bench.py`,
//! the sidecar's recipe) is timed in the same run and the ratio printed.

use std::path::{Path, PathBuf};
use std::process::Command;

use acrobot_rl::PolicyController;
use acrobot_sim::State;
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

fn numpy_us(dir: &Path) -> Option<f64> {
    let py = root().join(".venv-peers/bin/python");
    let out =
        Command::new(py).arg(root().join("peers/policy_inference_bench.py")).arg(dir).arg("20000").output().ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v["numpy_us_per_action"].as_f64()
}

fn bench(c: &mut Criterion) {
    for name in ["balance", "swingup_course"] {
        let dir = root().join("policies").join(name);
        let mut ctl = match PolicyController::load(&dir, acrobot_sim::Mode::Other) {
            Ok(p) => p,
            Err(e) => panic!("shipped policy {}: {e}", dir.display()),
        };
        let states: Vec<State> = (0..256)
            .map(|k| {
                State::new(
                    3.0 + (k as f64 * 0.37).sin(),
                    (k as f64 * 0.91).cos(),
                    (k as f64 * 1.3).sin(),
                    (k as f64 * 0.7).cos(),
                )
            })
            .collect();
        let mut i = 0usize;
        let id = format!("policy_inference/{name}");
        c.bench_function(&id, |b| {
            b.iter(|| {
                i = (i + 1) & 255;
                black_box(ctl.torque(black_box(&states[i])).expect("finite state"))
            })
        });
        match numpy_us(&dir) {
            Some(us) => {
                eprintln!("{id}: numpy peer {us:.2} µs/action (same run; ratio = numpy / criterion mean above)")
            }
            None => eprintln!("{id}: numpy peer unavailable (run scripts/setup-peers)"),
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
