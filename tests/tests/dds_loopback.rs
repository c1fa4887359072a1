//! LOCALHOST discovery stays on loopback, and so needs no namespace guard.
//!
//! * `localhost_sends_nothing_through_a_veth_subnet_does`: inside the test's private namespace
//!   (scripts/netns-run) a veth pair gets link-local addresses (169.254.77.1/24 here, the peer end
//!   169.254.77.2/24 in a second namespace made with `unshare -n` inside this one; IPv6 off on
//!   both ends so the kernel's own router solicitations do not count). The shipped `lqr_balance`
//!   scenario runs twice through `acrobot run`: with the default `ROS_AUTOMATIC_DISCOVERY_RANGE`
//!   (LOCALHOST) not one packet may leave through the veth (tx counter of our end, rx counter of
//!   the peer end, from `/proc/net/dev` of each namespace); with `SUBNET` some must (so the
//!   counting can fail).
//! * `demo_runs_as_an_unprivileged_user`: `acrobot --json demo` (its defaults: the three hybrids over
//!   DDS for 30 s simulated, then the comparison and the study report) as uid/gid 65534 (`setpriv`),
//!   without `ACROBOT_NETNS` / `ACROBOT_ALLOW_HOST_NETWORK`, in a fresh namespace whose `lo` looks
//!   like a host's (up, no MULTICAST flag, no multicast route), writing bags and report to a temp
//!   dir it owns: it must succeed without re-running itself under `unshare`.
//! * `wide_range_outside_a_namespace_is_refused`: SUBNET without the namespace or the opt-in is
//!   refused before any participant exists.

mod dds_common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use dds_common::*;

fn sh(cmd: &str) {
    let st = Command::new("sh").arg("-c").arg(cmd).status().expect("sh");
    assert!(st.success(), "`{cmd}` failed: {st}");
}

/// (rx_packets, tx_packets) of `dev` from `/proc/net/dev` as seen by `prefix` (empty: this namespace;
/// `nsenter -t PID -n`: another one).
fn counters(prefix: &str, dev: &str) -> (u64, u64) {
    let out =
        Command::new("sh").arg("-c").arg(format!("{prefix} cat /proc/net/dev")).output().expect("cat /proc/net/dev");
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{dev}:")))
        .unwrap_or_else(|| panic!("{dev} not in /proc/net/dev:\n{text}"));
    let f: Vec<u64> = line.split_once(':').unwrap().1.split_whitespace().map(|x| x.parse().expect("counter")).collect();
    (f[1], f[9])
}

/// The veth pair and the peer namespace; removed on drop.
struct Veth {
    peer: std::process::Child,
}

const DEV: &str = "aclo0";
const PEER_DEV: &str = "aclo1";

impl Veth {
    fn new() -> Self {
        let _ = Command::new("ip").args(["link", "del", DEV]).stderr(Stdio::null()).status();
        let peer =
            Command::new("unshare").args(["-n", "sleep", "600"]).spawn().expect("unshare -n sleep (peer namespace)");
        std::thread::sleep(Duration::from_millis(200));
        let pid = peer.id();
        let v = Veth { peer };
        sh(&format!("ip link add {DEV} type veth peer name {PEER_DEV}"));
        // No IPv6 on either end: its link-local autoconfiguration would send on its own.
        let _ = std::fs::write(format!("/proc/sys/net/ipv6/conf/{DEV}/disable_ipv6"), "1");
        sh(&format!("ip link set {PEER_DEV} netns {pid}"));
        sh(&format!(
            "nsenter -t {pid} -n sh -c 'echo 1 > /proc/sys/net/ipv6/conf/{PEER_DEV}/disable_ipv6 2>/dev/null; ip link set lo up; ip addr add 169.254.77.2/24 dev {PEER_DEV}; ip link set {PEER_DEV} up'"
        ));
        sh(&format!("ip addr add 169.254.77.1/24 dev {DEV} && ip link set {DEV} up"));
        // Wait for the carrier, then let the link settle.
        for _ in 0..50 {
            let out = Command::new("ip").args(["-o", "link", "show", DEV]).output().expect("ip link");
            if String::from_utf8_lossy(&out.stdout).contains("LOWER_UP") {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(500));
        v
    }
    fn peer_prefix(&self) -> String {
        format!("nsenter -t {} -n", self.peer.id())
    }
    /// (our tx, peer rx) packets.
    fn sample(&self) -> (u64, u64) {
        (counters("", DEV).1, counters(&self.peer_prefix(), PEER_DEV).0)
    }
}

impl Drop for Veth {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["link", "del", DEV]).status();
        let _ = self.peer.kill();
        let _ = self.peer.wait();
    }
}

fn shipped_scenario(name: &str) -> PathBuf {
    tests::peer::workspace_root().join("acrobot_bringup/scenarios").join(format!("{name}.toml"))
}

/// `acrobot --json --out DIR run lqr_balance --duration 2` with `range` (None: unset).
fn run_lqr_balance(dir: &Path, domain: u16, range: Option<&str>) -> serde_json::Value {
    let mut cmd = Command::new(acrobot_exe());
    cmd.arg("--json")
        .arg("--out")
        .arg(dir.join("runs"))
        .arg("run")
        .arg(shipped_scenario("lqr_balance"))
        .arg("--duration")
        .arg("2");
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .env_remove("ACROBOT_ALLOW_HOST_NETWORK");
    if let Some(r) = range {
        cmd.env("ROS_AUTOMATIC_DISCOVERY_RANGE", r);
    }
    let tag = range.unwrap_or("default");
    cmd.current_dir(tests::peer::workspace_root())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(dir.join(format!("run_{tag}.json"))).unwrap())
        .stderr(std::fs::File::create(dir.join(format!("run_{tag}.log"))).unwrap());
    let mut child = cmd.spawn().expect("start acrobot run");
    let status = wait_child(&mut child, Duration::from_secs(120), "acrobot run lqr_balance");
    let log = std::fs::read_to_string(dir.join(format!("run_{tag}.log"))).unwrap_or_default();
    let report = read_json(&dir.join(format!("run_{tag}.json")));
    assert!(status.success() && report["ok"] == true, "lqr_balance ({tag}) failed: {status}\n{log}\n{report}");
    report
}

#[test]
fn localhost_sends_nothing_through_a_veth_subnet_does() {
    require_netns();
    let dir = scratch("dds_loopback_veth");
    let veth = Veth::new();

    let before = veth.sample();
    let report = run_lqr_balance(&dir, 71, None);
    let after = veth.sample();
    let (tx, rx) = (after.0 - before.0, after.1 - before.1);
    eprintln!("LOCALHOST (default): {DEV} tx {tx} packets, peer {PEER_DEV} rx {rx} packets; run {}", report["run_dir"]);
    assert_eq!((tx, rx), (0, 0), "LOCALHOST sent packets through the veth");
    // The run really happened (and was recorded).
    let run_dir = PathBuf::from(report["run_dir"].as_str().expect("run_dir"));
    assert!(run_dir.join("simulator_run.json").exists());

    let before = veth.sample();
    run_lqr_balance(&dir, 72, Some("SUBNET"));
    let after = veth.sample();
    let (tx, rx) = (after.0 - before.0, after.1 - before.1);
    eprintln!("SUBNET: {DEV} tx {tx} packets, peer {PEER_DEV} rx {rx} packets");
    assert!(tx > 0 && rx > 0, "SUBNET sent nothing through the veth: the count cannot tell the two apart");
}

#[test]
fn demo_runs_as_an_unprivileged_user() {
    require_netns();
    let dir = scratch("dds_loopback_demo");
    let work = dir.join("nobody");
    std::fs::create_dir_all(&work).unwrap();
    std::os::unix::fs::chown(&work, Some(65534), Some(65534)).expect("chown the temp dir to 65534");
    // A fresh namespace whose loopback looks like a host's: up, no MULTICAST flag, no route for 224/4.
    let script = "ip link set lo up && exec setpriv --reuid=65534 --regid=65534 --clear-groups \"$0\" \"$@\"";
    let out = Command::new("unshare")
        .arg("-n")
        .arg("sh")
        .arg("-c")
        .arg(script)
        .arg(acrobot_exe())
        .arg("--json")
        .arg("demo")
        .arg("--bags")
        .arg(work.join("bags"))
        .arg("--report")
        .arg(work.join("report"))
        .env_remove("ACROBOT_NETNS")
        .env_remove("ACROBOT_ALLOW_HOST_NETWORK")
        .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .env("HOME", &work)
        .env("ROS_DOMAIN_ID", "73")
        .current_dir(tests::peer::workspace_root())
        .stdin(Stdio::null())
        .output()
        .expect("unshare + setpriv acrobot demo");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "demo as uid 65534 failed ({}):\n{stderr}\n{stdout}", out.status);
    assert!(!stderr.contains("private network namespace"), "the demo re-ran itself in a namespace:\n{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("demo --json is not JSON ({e}):\n{stdout}"));
    assert_eq!(v["problems"].as_array().map(Vec::len), Some(0), "{v}");
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 3, "{v}");
    for r in runs {
        assert_eq!(r["ok"], true, "{r}");
        let run_dir = PathBuf::from(r["run_dir"].as_str().expect("run_dir"));
        assert!(run_dir.starts_with(&work), "{} is not under {}", run_dir.display(), work.display());
        let mcaps: Vec<_> = walk(&run_dir).into_iter().filter(|p| p.extension().is_some_and(|e| e == "mcap")).collect();
        assert!(!mcaps.is_empty(), "no MCAP under {}", run_dir.display());
        for m in mcaps {
            use std::os::unix::fs::MetadataExt;
            assert_eq!(std::fs::metadata(&m).unwrap().uid(), 65534, "{} not written by uid 65534", m.display());
        }
    }
    let report = v["report"].as_str().expect("report path");
    assert!(Path::new(report).exists(), "{report} missing");
    eprintln!("demo as uid 65534: {} s wall, verdicts {}", v["wall_s"], v["verdicts"]);
}

#[test]
fn wide_range_outside_a_namespace_is_refused() {
    require_netns();
    for range in ["SUBNET", "SYSTEM_DEFAULT"] {
        let out = Command::new(acrobot_exe())
            .args(["node", "constant", "--set", "period=0.02"])
            .env_remove("ACROBOT_NETNS")
            .env_remove("ACROBOT_ALLOW_HOST_NETWORK")
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", range)
            .env("ROS_DOMAIN_ID", "74")
            .stdin(Stdio::null())
            .output()
            .expect("acrobot node constant");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{range} outside the namespace was not refused");
        assert!(err.contains("refusing to open a DDS participant") && err.contains(range), "{range}: {err}");
    }
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(d) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}
