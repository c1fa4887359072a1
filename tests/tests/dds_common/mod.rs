//! Helpers shared by the `dds_*` integration tests: the netns requirement, the
//! `acrobot` binary, node processes and their outputs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Every DDS test runs inside `scripts/netns-run`; outside it fails with this message.
pub fn require_netns() {
    assert_eq!(
        std::env::var("ACROBOT_NETNS").as_deref(),
        Ok("1"),
        "DDS tests open DDS participants and must run inside the private network namespace: \
         build first (cargo build --release -p acrobot_bringup && cargo test --release -p tests --no-run), \
         then `scripts/netns-run cargo test --release -p tests --test <dds_file>`"
    );
}

/// The `acrobot` binary of this workspace (release build).
pub fn acrobot_exe() -> PathBuf {
    let target = std::env::var("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| tests::peer::workspace_root().join("target"));
    let exe = target.join("release").join("acrobot");
    assert!(
        exe.exists(),
        "{} not found: run `cargo build --release -p acrobot_bringup` before the DDS tests",
        exe.display()
    );
    exe
}

/// A fresh scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("acrobot_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Start (on DDS domain `domain`: tests in one file run in parallel, each on its own domain) `acrobot --json node <kind> --name <name> --set ...`, stdout/stderr into `dir/<name>.{json,log}`.
pub fn spawn_node(dir: &Path, domain: u16, kind: &str, name: &str, sets: &[String]) -> Child {
    let mut cmd = Command::new(acrobot_exe());
    cmd.env("ROS_DOMAIN_ID", domain.to_string());
    cmd.arg("--json").arg("node").arg(kind).arg("--name").arg(name);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    cmd.stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join(format!("{name}.json"))).expect("stdout file"))
        .stderr(std::fs::File::create(dir.join(format!("{name}.log"))).expect("stderr file"));
    cmd.spawn().unwrap_or_else(|e| panic!("cannot start acrobot node {kind}: {e}"))
}

/// Wait for a child at most `timeout`; kill it (and fail) when it hangs.
pub fn wait_child(child: &mut Child, timeout: Duration, what: &str) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return s;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Send SIGINT and wait (SIGKILL after 3 s).
pub fn stop_child(child: &mut Child) -> std::process::ExitStatus {
    unsafe_kill(child.id(), 2);
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return s;
        }
        if start.elapsed() > Duration::from_secs(3) {
            let _ = child.kill();
            return child.wait().expect("wait");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// kill(pid, sig) through the `kill` command (no libc dependency in the tests crate).
pub fn unsafe_kill(pid: u32, sig: i32) {
    let _ = Command::new("kill").arg(format!("-{sig}")).arg(pid.to_string()).status();
}

pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(text.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("{} is not JSON ({e}): {text}", path.display()))
}

pub fn read_log(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap_or_default()
}

/// The simulator's recorded run: (t, x, u, stats).
pub struct SimRun {
    pub t: Vec<f64>,
    pub x: Vec<[f64; 4]>,
    pub u: Vec<f64>,
    pub stats: serde_json::Value,
}

pub fn load_run(path: &Path) -> SimRun {
    let v = read_json(path);
    let f = |a: &serde_json::Value| a.as_f64().expect("number");
    SimRun {
        t: v["t"].as_array().expect("t").iter().map(f).collect(),
        x: v["x"]
            .as_array()
            .expect("x")
            .iter()
            .map(|r| {
                let r = r.as_array().expect("row");
                [f(&r[0]), f(&r[1]), f(&r[2]), f(&r[3])]
            })
            .collect(),
        u: v["u"].as_array().expect("u").iter().map(f).collect(),
        stats: v["stats"].clone(),
    }
}

/// Write a scenario file and run `acrobot --json run <file>` on DDS domain `domain`; returns (exit status, report JSON, stderr).
pub fn run_scenario(
    dir: &Path,
    domain: u16,
    toml_text: &str,
    timeout: Duration,
) -> (std::process::ExitStatus, serde_json::Value, String) {
    let file = dir.join("scenario.toml");
    std::fs::write(&file, toml_text).expect("write scenario");
    let mut child = Command::new(acrobot_exe())
        .arg("--json")
        .arg("--out")
        .arg(dir.join("runs"))
        .arg("run")
        .arg(&file)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join("run.json")).expect("run stdout"))
        .stderr(std::fs::File::create(dir.join("run.log")).expect("run stderr"))
        .spawn()
        .expect("start acrobot run");
    let status = wait_child(&mut child, timeout, "acrobot run");
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap_or_default();
    let text = std::fs::read_to_string(dir.join("run.json")).unwrap_or_default();
    let report = serde_json::from_str(text.lines().last().unwrap_or("null")).unwrap_or(serde_json::Value::Null);
    (status, report, log)
}

/// Run the shipped scenario `acrobot_bringup/scenarios/<name>.toml` from the workspace root for `duration`
/// simulated seconds (`acrobot --json --out <dir>/runs run … --duration D`) on DDS domain `domain`; returns
/// (exit status, report JSON, stderr).
pub fn run_shipped(
    dir: &Path,
    domain: u16,
    name: &str,
    duration: f64,
    timeout: Duration,
) -> (std::process::ExitStatus, serde_json::Value, String) {
    let root = tests::peer::workspace_root();
    let mut child = Command::new(acrobot_exe())
        .args(["--json", "--out"])
        .arg(dir.join("runs"))
        .arg("run")
        .arg(root.join("acrobot_bringup/scenarios").join(format!("{name}.toml")))
        .arg("--duration")
        .arg(duration.to_string())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .current_dir(&root)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join("run.json")).expect("run stdout"))
        .stderr(std::fs::File::create(dir.join("run.log")).expect("run stderr"))
        .spawn()
        .expect("start acrobot run");
    let status = wait_child(&mut child, timeout, &format!("acrobot run {name}"));
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap_or_default();
    (status, read_json(&dir.join("run.json")), log)
}

/// Max |a − b| over every state component.
pub fn max_state_diff(a: &[[f64; 4]], b: &[acrobot_sim::State]) -> f64 {
    assert_eq!(a.len(), b.len(), "trajectory lengths differ");
    a.iter().zip(b).map(|(p, q)| (0..4).map(|i| (p[i] - q[i]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max)
}

/// The typed parameters of a scenario node: (node settings, kind parameters).
pub fn typed<S, P>(n: &acrobot_ros::launch::NodeSpec) -> (S, P)
where
    S: serde::Serialize + serde::de::DeserializeOwned + Default,
    P: serde::de::DeserializeOwned,
{
    use acrobot_ros::settings::{from_table, split_keys};
    let mut t = n.params.clone();
    let s = from_table::<S>(&n.name, split_keys::<S>(&mut t)).expect("node settings");
    (s, from_table::<P>(&n.name, t).expect("kind parameters"))
}
