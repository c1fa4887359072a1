//! Issue 5 speed goals, over real DDS between separate processes (run inside
//! `scripts/netns-run`, after `cargo build --release -p acrobot_bringup`):
//!
//! 1. round trip simulator → controller → simulator: `acrobot run
//!    lqr_balance` in lockstep; the simulator times every step from publishing
//!    the state to receiving the command that answers it (`roundtrip_us` in its
//!    summary: median, p99, max over all steps of all runs). Criterion times a
//!    whole 1 s (50-step) lockstep run, start and discovery included.
//!    `peers/dds_roundtrip_cyclone.py` times the same exchange on Cyclone DDS
//!    (Python) in the same run;
//! 2. `acrobot run hybrid_mpc_lqr` (lockstep, 15 s at 0.02 s) end to end,
//!    node start and discovery included, wall time (3 runs).
//!
//! Results as one JSON line on stdout (and in BENCHMARKS.md, "Issue 5").

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use criterion::Criterion;

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn acrobot_exe() -> PathBuf {
    let target = std::env::var("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|_| workspace().join("target"));
    let exe = target.join("release/acrobot");
    assert!(exe.exists(), "build the CLI first: cargo build --release -p acrobot_bringup");
    exe
}

/// `acrobot --json run <scenario> [--duration d]` → its report.
fn run(scenario: &str, duration: Option<f64>, domain: u16) -> serde_json::Value {
    let mut cmd = Command::new(acrobot_exe());
    cmd.args(["--json", "--out", "/tmp/acrobot_bench_runs", "run", scenario]);
    if let Some(d) = duration {
        cmd.args(["--duration", &d.to_string()]);
    }
    let out = cmd
        .current_dir(workspace())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stderr(Stdio::null())
        .output()
        .expect("acrobot run");
    assert!(out.status.success(), "acrobot run {scenario} failed");
    serde_json::from_slice(&out.stdout).expect("report JSON")
}

fn sim_summary(report: &serde_json::Value) -> serde_json::Value {
    report["nodes"].as_array().unwrap().iter().find(|n| n["kind"] == "simulator").unwrap()["summary"].clone()
}

fn main() {
    assert_eq!(std::env::var("ACROBOT_NETNS").as_deref(), Ok("1"), "run the DDS benchmark inside scripts/netns-run");
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8))
        .configure_from_args();
    c.bench_function("lockstep_lqr_balance_1s_end_to_end", |b| b.iter(|| run("lqr_balance", Some(1.0), 41)));
    // Round-trip distribution over 3 × 500 lockstep steps.
    let mut medians = Vec::new();
    let mut p99s = Vec::new();
    let mut maxs = Vec::new();
    for _ in 0..3 {
        let s = sim_summary(&run("lqr_balance", None, 41));
        medians.push(s["roundtrip_us"]["median"].as_f64().unwrap());
        p99s.push(s["roundtrip_us"]["p99"].as_f64().unwrap());
        maxs.push(s["roundtrip_us"]["max"].as_f64().unwrap());
    }
    let py = workspace().join(".venv-peers/bin/python");
    let cy = Command::new(&py)
        .arg(workspace().join("peers/dds_roundtrip_cyclone.py"))
        .args(["--n", "1500"])
        .env("ROS_DOMAIN_ID", "42")
        .output()
        .ok()
        .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok())
        .unwrap_or(serde_json::Value::Null);
    let mut e2e = Vec::new();
    let mut hybrid_rt = Vec::new();
    for _ in 0..3 {
        let t0 = Instant::now();
        let r = run("hybrid_mpc_lqr", None, 43);
        e2e.push(t0.elapsed().as_secs_f64());
        hybrid_rt.push(sim_summary(&r)["roundtrip_us"].clone());
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (m, p) = (med(&mut medians.clone()), med(&mut p99s.clone()));
    let out = serde_json::json!({
        "lqr_lockstep_roundtrip_us": {"runs": 3, "steps_per_run": 500, "median_of_medians": m, "medians": medians, "p99s": p99s, "maxs": maxs, "goal_median_us": 500.0},
        "cyclone_python_roundtrip_us": cy,
        "ratio_median_ours_over_cyclone_python": cy["median_us"].as_f64().map(|c| m / c),
        "ratio_p99_ours_over_cyclone_python": cy["p99_us"].as_f64().map(|c| p / c),
        "hybrid_mpc_lqr_lockstep_15s_wall_s": e2e,
        "hybrid_roundtrip_us": hybrid_rt,
        "goal_wall_s": 5.0,
    });
    println!("{out}");
}
