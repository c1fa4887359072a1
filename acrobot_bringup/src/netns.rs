//! Re-executing the CLI inside a private network namespace.
//!
//! DDS discovery multicasts; on the project's machines DDS traffic may only go
//! to loopback. Subcommands that open DDS participants (`demo`, and anything
//! else that starts nodes) call [`ensure_private_netns`] first: outside a
//! namespace it re-runs the same command line under
//! `unshare -n` with only `lo` up and multicast routed to it (exactly what
//! `scripts/netns-run` does), sets `ACROBOT_NETNS=1`, and exits with the child's
//! status. Inside (or with `ACROBOT_ALLOW_HOST_NETWORK=1`, for a user who runs a
//! real ROS 2 graph and means it) it returns and the command goes on.

use std::process::Command;

use anyhow::{bail, Context};

const SETUP: &str = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo";

/// Continue only inside a private network namespace; otherwise re-exec there and exit.
pub fn ensure_private_netns() -> anyhow::Result<()> {
    if std::env::var("ACROBOT_NETNS").as_deref() == Ok("1") || std::env::var("ACROBOT_ALLOW_HOST_NETWORK").as_deref() == Ok("1") {
        return Ok(());
    }
    let exe = std::env::current_exe().context("cannot find the running executable to re-run it in a network namespace")?;
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `sh -c SCRIPT NAME ARGS...`: $0 is the executable, "$@" the original arguments.
    let script = format!("{SETUP} && ACROBOT_NETNS=1 exec \"$0\" \"$@\"");
    let mut cmd = if is_root() { Command::new("unshare") } else { let mut c = Command::new("sudo"); c.arg("unshare"); c };
    cmd.arg("-n").arg("sh").arg("-c").arg(script).arg(&exe).args(&args);
    eprintln!("(starting DDS inside a private network namespace with only loopback)");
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
