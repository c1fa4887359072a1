//! `acrobot demo --secure DIR` (its own test binary, so it runs alone: three secured 30 s graphs
//! are the heaviest DDS run of the suite). Inside `scripts/netns-run`.

mod dds_common;

use std::process::Command;

use dds_common::*;

fn acrobot_ok(args: &[&str]) -> serde_json::Value {
    let out = Command::new(acrobot_exe()).arg("--json").args(args).output().expect("run acrobot");
    assert!(out.status.success(), "acrobot {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null)
}

/// `acrobot demo --secure DIR`: every demo graph secured, each with its own keystore
/// `DIR/<scenario>` (the graphs share node names with different permissions); every hybrid
/// still succeeds by the one success definition, and every run says it was secured.
#[test]
fn secured_demo_runs_both_graphs() {
    require_netns();
    let dir = scratch("sec_demo");
    let root = tests::peer::workspace_root().join("acrobot_bringup/scenarios");
    let ks = dir.join("keystores");
    for s in ["hybrid_mpc_lqr", "hybrid_rl", "hybrid_tvlqr_lqr"] {
        let k = ks.join(s);
        acrobot_ok(&["keystore", "init", k.to_str().unwrap()]);
        let file = root.join(format!("{s}.toml"));
        acrobot_ok(&["keystore", "enclave", k.to_str().unwrap(), "--scenario", file.to_str().unwrap()]);
    }
    let out = Command::new(acrobot_exe())
        .current_dir(tests::peer::workspace_root())
        .env("ROS_DOMAIN_ID", "57")
        .args(["--json", "demo", "--no-report", "--secure", ks.to_str().unwrap(), "--report"])
        .arg(dir.join("report"))
        .arg("--bags")
        .arg(dir.join("bags"))
        .output()
        .expect("acrobot demo --secure");
    assert!(out.status.success(), "secured demo failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("demo JSON");
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 3);
    for (r, m) in runs.iter().zip(v["metrics"].as_array().expect("metrics")) {
        assert!(r["secured"].as_str().is_some_and(|k| k.ends_with(r["scenario"].as_str().unwrap())), "{r}");
        assert_eq!(m["success"], true, "{}: {m}", r["scenario"]);
    }
}
