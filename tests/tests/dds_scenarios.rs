//! Every shipped scenario does what its description says, judged over DDS in lockstep with
//! the study's one success definition on its recording (`bags::metrics` →
//! `acrobot_study::success::judge`): the three hybrids and the LQR balance succeed (end near
//! upright, the last 10 s in the course region, a hybrid in `stabilize`); the MPC tracker
//! alone reaches the course region by the end of the reference (5 s). Inside `scripts/netns-run`.

mod dds_common;

use std::path::PathBuf;
use std::process::Command;

use bags::metrics::{compute, MetricsSettings};
use bags::reader::{ReadRun, RunSeries};
use dds_common::{acrobot_exe, require_netns, scratch};

fn run_shipped(name: &str, domain: u16) -> (serde_json::Value, RunSeries) {
    let dir = scratch(&format!("scenario_{name}"));
    let file = tests::peer::workspace_root().join("acrobot_bringup/scenarios").join(format!("{name}.toml"));
    let out = Command::new(acrobot_exe())
        .current_dir(tests::peer::workspace_root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(["--json", "--out"])
        .arg(dir.join("runs"))
        .arg("run")
        .arg(&file)
        .output()
        .expect("acrobot run");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "acrobot run {name} failed: {}\n{text}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(text.lines().last().unwrap_or("null")).expect("run report");
    let bag = PathBuf::from(report["run_dir"].as_str().expect("run_dir")).join(name);
    let run = RunSeries::read(&bag).unwrap_or_else(|e| panic!("{name}: bag {}: {e}", bag.display()));
    (report, run)
}

fn description(name: &str) -> String {
    let file = tests::peer::workspace_root().join("acrobot_bringup/scenarios").join(format!("{name}.toml"));
    let t: toml::Table = toml::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
    t["description"].as_str().unwrap().to_string()
}

#[test]
fn shipped_scenarios_do_what_they_say() {
    require_netns();
    let hybrids = ["lqr_balance", "hybrid_mpc_lqr", "hybrid_rl", "hybrid_tvlqr_lqr"];
    for (name, domain) in hybrids.into_iter().zip([71, 72, 73, 76]) {
        let (report, run) = run_shipped(name, domain);
        let m = compute(&run, &MetricsSettings::default()).unwrap();
        eprintln!(
            "{name} ({}): success {} reached {:?} stayed from {:?} over {:.1} s",
            description(name),
            m.success,
            m.time_to_reach_s,
            m.stayed_from_s,
            m.duration_s
        );
        assert!(m.success, "{name}: {:?} — {}\n{report}", m.failure, description(name));
        assert!(m.duration_s >= 29.9, "{name}: runs the study's 30 s");
    }
    let (_, run) = run_shipped("mpc_track", 75);
    let m = compute(&run, &MetricsSettings::default()).unwrap();
    eprintln!("mpc_track ({}): reached {:?}", description("mpc_track"), m.time_to_reach_s);
    assert!(
        m.time_to_reach_s.is_some_and(|t| t <= 5.0 + 0.02),
        "mpc_track reaches the course region by the reference's end: {:?}",
        m.time_to_reach_s
    );
}
