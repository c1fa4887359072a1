//! DDS Security cost, secured vs plain, over real DDS between separate processes (inside
//! `scripts/netns-run`, after `cargo build --release -p acrobot_bringup`, whose default
//! features include `security`):
//!
//! 1. criterion: a whole 1 s (50-step) lockstep run of the simulator + LQR scenario
//!    (`lqr_balance` without its recorder), node start, discovery (and, secured, the
//!    authentication handshakes) included — plain and `--secure`;
//! 2. the per-step round trip simulator → LQR → simulator (`roundtrip_us` of the simulator:
//!    median, p99, max over 500 steps) and the stepping loop's wall time, 3 runs each;
//! 3. the discovery time the simulator waited (secured: SPDP + PKI-DH handshakes + key exchange).
//!
//! Results as one JSON line on stdout (and in BENCHMARKS.md, "DDS Security").

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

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

const SCENARIO: &str = r#"
name = "bench_secure_lqr"
duration = 10.0
period = 0.02
timing = "lockstep"
[[nodes]]
name = "lqr"
kind = "lqr"
[nodes.params]
effort_topic = "/acrobot/effort"
status_topic = "/acrobot/status"
[[nodes]]
name = "simulator"
kind = "simulator"
[nodes.params]
x0 = [3.0915926535897933, 0.05, 0.0, 0.0]
"#;

fn acrobot(args: &[&str]) {
    let st = Command::new(acrobot_exe()).args(args).stdout(Stdio::null()).status().expect("acrobot");
    assert!(st.success(), "acrobot {args:?}");
}

/// `acrobot --json run <file> [--duration d] [--secure ks]` → its report.
fn run(file: &Path, duration: Option<f64>, secure: Option<&Path>, domain: u16) -> serde_json::Value {
    let mut cmd = Command::new(acrobot_exe());
    cmd.args(["--json", "--out", "/tmp/acrobot_bench_runs", "run"]).arg(file);
    if let Some(d) = duration {
        cmd.args(["--duration", &d.to_string()]);
    }
    if let Some(k) = secure {
        cmd.arg("--secure").arg(k);
    }
    let out = cmd.env("ROS_DOMAIN_ID", domain.to_string()).stderr(Stdio::null()).output().expect("acrobot run");
    assert!(out.status.success(), "acrobot run failed");
    serde_json::from_slice(&out.stdout).expect("report JSON")
}

fn sim_summary(report: &serde_json::Value) -> serde_json::Value {
    report["nodes"].as_array().unwrap().iter().find(|n| n["kind"] == "simulator").unwrap()["summary"].clone()
}

fn main() {
    assert_eq!(std::env::var("ACROBOT_NETNS").as_deref(), Ok("1"), "run the DDS benchmark inside scripts/netns-run");
    let dir = std::env::temp_dir().join(format!("acrobot_bench_security_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("scenario.toml");
    std::fs::write(&file, SCENARIO).unwrap();
    let ks = dir.join("keystore");
    acrobot(&["keystore", "init", ks.to_str().unwrap()]);
    acrobot(&["keystore", "enclave", ks.to_str().unwrap(), "--scenario", file.to_str().unwrap()]);

    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10))
        .configure_from_args();
    c.bench_function("lockstep_lqr_1s_end_to_end_plain", |b| b.iter(|| run(&file, Some(1.0), None, 44)));
    c.bench_function("lockstep_lqr_1s_end_to_end_secured", |b| b.iter(|| run(&file, Some(1.0), Some(&ks), 45)));

    let mut res = serde_json::Map::new();
    for (label, sec, dom) in [("plain", None, 44u16), ("secured", Some(ks.as_path()), 45)] {
        let mut rt = Vec::new();
        let mut loop_wall = Vec::new();
        let mut disc = Vec::new();
        let mut wall = Vec::new();
        for _ in 0..3 {
            let r = run(&file, None, sec, dom);
            let s = sim_summary(&r);
            rt.push(s["roundtrip_us"].clone());
            loop_wall.push(s["loop_wall_s"].as_f64().unwrap());
            disc.push(s["discovery_wall_s"].as_f64().unwrap());
            wall.push(r["wall_s"].as_f64().unwrap());
        }
        res.insert(label.into(), serde_json::json!({"steps_per_run": 500, "roundtrip_us": rt, "loop_wall_s": loop_wall, "discovery_wall_s": disc, "run_wall_s": wall}));
    }
    println!("{}", serde_json::Value::Object(res));
    let _ = std::fs::remove_dir_all(&dir);
}
