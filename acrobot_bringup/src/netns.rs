//! Re-executing the CLI inside a private network namespace when the discovery range is wider
//! than LOCALHOST.
//!
//! With `ROS_AUTOMATIC_DISCOVERY_RANGE` unset or `LOCALHOST` (the default) DDS stays on
//! 127.0.0.1 by itself (see `acrobot_ros::env`; proven by `tests/tests/dds_loopback.rs`), so
//! [`ensure_private_netns`] returns at once: `acrobot demo` runs as a plain user on the host
//! network, no root, no namespace. With `SUBNET` / `SYSTEM_DEFAULT` outside a namespace it
//! re-runs the same command line under `unshare -n` with only `lo` up and multicast routed to it
//! (exactly what `scripts/netns-run` does), sets `ACROBOT_NETNS=1`, and exits with the child's
//! status; with `ACROBOT_ALLOW_HOST_NETWORK=1` (a user who runs a real ROS 2 graph across hosts
//! and means it) it returns and the command goes on. [`ensure_private_netns_always`] (for
//! `acrobot run --two-hosts`) re-runs unless already inside one, whatever the range.

use std::process::Command;

use anyhow::{bail, Context};

const SETUP: &str = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo";

/// Continue only inside a private network namespace; otherwise re-exec there and exit.
pub fn ensure_private_netns() -> anyhow::Result<()> {
    let env = acrobot_ros::env::DdsEnv::from_env()?;
    if env.discovery_range == acrobot_ros::env::DiscoveryRange::Localhost
        || acrobot_ros::env::host_network_allowed(|k| std::env::var(k).ok())
    {
        return Ok(());
    }
    reexec_in_private_netns(&format!("ROS_AUTOMATIC_DISCOVERY_RANGE={}", env.discovery_range))
}

/// Continue only inside a private network namespace (`ACROBOT_NETNS=1`), whatever the discovery
/// range: `acrobot run --two-hosts` makes its host namespaces there (never beside the host network;
/// `ACROBOT_ALLOW_HOST_NETWORK` does not apply).
pub fn ensure_private_netns_always() -> anyhow::Result<()> {
    if std::env::var("ACROBOT_NETNS").as_deref() == Ok("1") {
        return Ok(());
    }
    reexec_in_private_netns("two hosts")
}

/// Re-run this command line under `unshare -n` (loopback up, multicast routed to it,
/// `ACROBOT_NETNS=1`) and exit with its status.
fn reexec_in_private_netns(why: &str) -> anyhow::Result<()> {
    let exe =
        std::env::current_exe().context("cannot find the running executable to re-run it in a network namespace")?;
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `sh -c SCRIPT NAME ARGS...`: $0 is the executable, "$@" the original arguments.
    let script = format!("{SETUP} && ACROBOT_NETNS=1 exec \"$0\" \"$@\"");
    let mut cmd = if is_root() {
        Command::new("unshare")
    } else {
        let mut c = Command::new("sudo");
        c.arg("unshare");
        c
    };
    cmd.arg("-n").arg("sh").arg("-c").arg(script).arg(&exe).args(&args);
    eprintln!("({why}: starting DDS inside a private network namespace with only loopback)");
    let status = match cmd.status() {
        Ok(s) => s,
        Err(e) => bail!(
            "cannot create a private network namespace ({e}); DDS discovery must stay on loopback here. \
             Run as root (or with sudo) with util-linux `unshare` and iproute2 `ip` installed, or use scripts/netns-run"
        ),
    };
    std::process::exit(status.code().unwrap_or(1));
}

fn is_root() -> bool {
    // SAFETY-free check: /proc/self/status Uid line (avoids a libc dependency).
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("Uid:")).map(|l| l.split_whitespace().nth(1) == Some("0")))
        .unwrap_or(false)
}
