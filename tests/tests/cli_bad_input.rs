//! Bad input to the study's commands: a clear error naming the field, exit code 2, and
//! nothing written (the `--out` folder is not created). No DDS: the scenario is refused
//! while it is parsed, before any node starts.

use std::path::PathBuf;
use std::process::Command;

fn acrobot_exe() -> PathBuf {
    let target = std::env::var("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| tests::peer::workspace_root().join("target"));
    target.join("release").join("acrobot")
}

/// Run `acrobot --out <fresh dir> <args>`; expect exit 2, `needle` in stderr, no output folder.
fn refused(args: &[&str], needle: &str) {
    let out_dir = std::env::temp_dir().join(format!(
        "acrobot_bad_input_{}_{}",
        std::process::id(),
        args.join("_").replace(['/', ' ', '='], "")
    ));
    let _ = std::fs::remove_dir_all(&out_dir);
    let out = Command::new(acrobot_exe())
        .current_dir(tests::peer::workspace_root())
        .arg("--out")
        .arg(&out_dir)
        .args(args)
        .output()
        .expect("run acrobot");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "acrobot {args:?}: exit {:?}, stderr: {err}", out.status.code());
    assert!(err.contains(needle), "acrobot {args:?}: stderr does not name `{needle}`: {err}");
    assert!(!out_dir.exists(), "acrobot {args:?} wrote {}", out_dir.display());
}

#[test]
fn bad_input_is_named_exits_2_and_writes_nothing() {
    refused(&["hybrid", "--controller", "pid"], "controller");
    refused(&["hybrid", "--duration", "5"], "duration");
    refused(&["hybrid", "--starts", "0"], "starts");
    refused(&["hybrid", "--task-base", "acrobot_rl/tasks/balance_handover_base.json"], "task-base");
    refused(&["hybrid", "--controller", "rl-dr", "--write-retry-task", "retry.json"], "write-retry-task");
    refused(
        &["hybrid", "--controller", "rl-dr", "--write-balance-task", "b.json", "--task-base", "missing.json"],
        "missing.json",
    );
    refused(&["robustness", "--controller", "mpc-lqr,pid"], "controller");
    refused(&["robustness", "--controller", "lqr", "--criteria", "model,speed"], "criterion");
    refused(&["robustness", "--controller", "lqr", "--range", "delay=0.04:0"], "delay");
    refused(&["robustness", "--controller", "lqr", "--range", "torque_noise=0:inf"], "torque_noise");
    refused(&["robustness", "--controller", "lqr", "--levels", "0"], "levels");
    // A policy evaluated in a task whose observation or action space it does not take.
    refused(&["rl", "eval", "--policy", "policies/balance", "--task", "acrobot-v1", "--no-plots"], "task");
    refused(
        &["rl", "eval", "--policy", "policies/balance", "--task", "acrobot_rl/tasks/balance_dr.json", "--no-plots"],
        "task",
    );
    let dir = std::env::temp_dir().join(format!("acrobot_bad_scenario_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        "name = \"x\"\ndescription = \"d\"\nduration = 30.0\nperiod = 0.02\ntiming = \"lockstep\"\ndurration = 5\n",
    )
    .unwrap();
    refused(&["run", file.to_str().unwrap()], "durration");
    // Real time: a rate of 0, a negative or non-finite staleness, before any process starts.
    refused(&["run", "hybrid_rl", "--realtime", "--rate", "0"], "rate");
    refused(&["run", "hybrid_rl", "--realtime", "--stale-periods", "-1"], "stale_periods");
    refused(&["run", "hybrid_rl", "--realtime", "--stale-periods", "nan"], "stale_periods");
    refused(&["run", "hybrid_rl", "--realtime", "--runs", "0"], "--runs");
    // The live view has no authentication: refused for a secured run, before any keystore check.
    refused(&["run", "lqr_balance", "--foxglove", "--secure", "/nonexistent_keystore"], "--foxglove");
}
