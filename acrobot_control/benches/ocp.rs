//! Issue 3 speed: T = 5 s, N = 100 swing-up from the default (linear-interpolation) guess,
//! timed by criterion, with CasADi + IPOPT (peers/ocp_casadi.py) and python-control
//! `solve_ocp` (peers/ocp_pycontrol.py) timed in the same run; the ratios are printed on
//! stderr and written to target/criterion/ocp_peers.json. The default QP solver choice is
//! `QpSolver::Riccati` (the Riccati interior point on every QP); the same solve with
//! `QpSolver::RiccatiPlain` (Clarabel for the elastic QPs) and with Clarabel on every QP is
//! timed in the same run too, and the machine's load average is recorded with the numbers.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use acrobot_control::ocp::{solve, InitialGuess, OcpStatus, QpSolver, SqpSettings, SwingUpProblem};
use criterion::{criterion_group, criterion_main, Criterion};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

fn peer(script: &str, args: &[&str]) -> Option<serde_json::Value> {
    let py = root().join(".venv-peers/bin/python");
    let out = Command::new(&py).arg(root().join("peers").join(script)).args(args).output().ok()?;
    if !out.status.success() {
        eprintln!("peer {script} failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

fn bench(c: &mut Criterion) {
    let problem = SwingUpProblem::default();
    let settings = SqpSettings { validate: false, ..SqpSettings::default() };
    let mut group = c.benchmark_group("ocp");
    group.sample_size(10);
    group.bench_function("swingup_T5_N100_default_guess", |b| {
        b.iter(|| {
            let sol = solve(&problem, &settings, &InitialGuess::LinearInterpolation).expect("valid");
            assert_eq!(sol.status, OcpStatus::Solved);
            sol.cost
        })
    });
    group.finish();

    // Our median over a few solves, measured the same way as the peers (wall clock per solve).
    let median = |settings: &SqpSettings, runs: usize| -> f64 {
        let mut t: Vec<f64> = (0..runs)
            .map(|_| {
                let t0 = Instant::now();
                let _ = solve(&problem, settings, &InitialGuess::LinearInterpolation).expect("valid");
                t0.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let ours_med = median(&settings, 21);
    let clarabel_settings = SqpSettings { qp_solver: QpSolver::Clarabel, ..settings.clone() };
    let clarabel_med = median(&clarabel_settings, 5);
    let riccati_plain = SqpSettings { qp_solver: QpSolver::RiccatiPlain, ..settings.clone() };
    let riccati_plain_med = median(&riccati_plain, 21);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let full = solve(&problem, &SqpSettings::default(), &InitialGuess::LinearInterpolation).expect("valid");
    let casadi = peer("ocp_casadi.py", &["--horizon", "5", "--intervals", "100", "--repeat", "3"]);
    let pyc = peer("ocp_pycontrol.py", &["--horizon", "5"]);
    let get = |v: &Option<serde_json::Value>, k: &str| v.as_ref().and_then(|v| v[k].as_f64()).unwrap_or(f64::NAN);
    let report = serde_json::json!({
        "ours": {"median_s": ours_med, "cost": full.cost, "terminal_error": full.terminal_error(), "iterations": full.iterations,
                 "qp_iterations": full.qp_iterations, "qp_solver": settings.qp_solver},
        "ours_clarabel_qp": {"median_s": clarabel_med},
        "ours_riccati_plain_qps": {"median_s": riccati_plain_med,
                                   "speedup_vs_casadi": get(&casadi, "solve_time_s") / riccati_plain_med},
        "load_average": load.trim(),
        "casadi_ipopt": {"median_s": get(&casadi, "solve_time_s"), "cost": get(&casadi, "cost"), "terminal_error": get(&casadi, "terminal_error")},
        "python_control": {"time_s": get(&pyc, "solve_time_s"), "cost": get(&pyc, "cost"), "terminal_error": get(&pyc, "terminal_error"), "success": pyc.as_ref().map(|v| v["success"].clone())},
        "speedup_vs_casadi": get(&casadi, "solve_time_s") / ours_med,
        "speedup_vs_python_control": get(&pyc, "solve_time_s") / ours_med,
        "speedup_riccati_vs_clarabel_qp": clarabel_med / ours_med,
        "goals": {"median_le_10ms": ours_med <= 0.010, "speedup_vs_casadi_ge_50": get(&casadi, "solve_time_s") / ours_med >= 50.0},
    });
    eprintln!("{}", serde_json::to_string_pretty(&report).expect("json"));
    let dir = root().join("target/criterion");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join("ocp_peers.json"), serde_json::to_string_pretty(&report).expect("json"));
}

criterion_group!(benches, bench);
criterion_main!(benches);
