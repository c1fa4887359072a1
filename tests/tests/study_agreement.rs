//! One truth: `acrobot demo --json` (the three hybrids over DDS in lockstep, recorded), the bag
//! metrics of its recordings, `acrobot report` on those bags, and `acrobot hybrid
//! [--controller rl|tvlqr-lqr] --json` in process all give the same verdicts and times for the
//! same runs — every one through `acrobot_study::success::judge`.
//!
//! The demo's runs start hanging down, like `acrobot hybrid --starts 1`; the seeded batch of
//! `acrobot hybrid --starts N --seed S` must give the success rate of the report's tables.
//! Runs are long enough (the study's 30 s) to succeed, and times are compared, not only
//! flags, so a wrong verdict or a shifted switch shows. Inside `scripts/netns-run` (DDS).

mod dds_common;

use std::process::Command;

use dds_common::{acrobot_exe, require_netns, scratch};
use serde_json::Value;

fn acrobot(args: &[&str], domain: u16) -> Value {
    let out = Command::new(acrobot_exe())
        .current_dir(tests::peer::workspace_root())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args(args)
        .output()
        .expect("run acrobot");
    assert!(out.status.success(), "acrobot {args:?} failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("acrobot {args:?}: stdout is not one JSON object: {e}\n{text}"))
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

/// Two times agree to within one control period (a bag's sample vs the simulation's).
fn same_time(a: &Value, b: &Value, period: f64, what: &str) {
    let (a, b) = (num(a, what), num(b, what));
    assert!((a - b).abs() <= period + 1e-9, "{what}: {a} vs {b}");
}

#[test]
fn cli_report_demo_and_bags_agree() {
    require_netns();
    let dir = scratch("agreement");
    let d = |n: &str| dir.join(n).display().to_string();
    let demo = acrobot(&["--json", "demo", "--report", &d("report"), "--bags", &d("bags")], 61);
    assert!(demo["problems"].as_array().is_some_and(|p| p.is_empty()), "demo problems: {}", demo["problems"]);
    let bag_metrics = demo["metrics"].as_array().expect("demo metrics");
    assert_eq!(bag_metrics.len(), 3, "three recorded runs");
    let verdicts: Vec<&str> =
        demo["verdicts"].as_array().expect("verdicts").iter().map(|v| v.as_str().unwrap()).collect();

    for (i, (controller, period)) in [("mpc-lqr", 0.02), ("rl", 0.05), ("tvlqr-lqr", 0.02)].into_iter().enumerate() {
        let cli = acrobot(&["--json", "--out", &d(controller), "hybrid", "--controller", controller, "--no-gif"], 62);
        let bag = &bag_metrics[i];
        // The one definition, three ways: in process, from the DDS bag, and the demo's line.
        assert_eq!(cli["success"], bag["success"], "{controller}: CLI vs bag verdict");
        assert_eq!(cli["success"], Value::Bool(true), "{controller} succeeds from hanging down in the default 30 s");
        assert!(verdicts[i].contains("SUCCESS"), "{controller}: demo line {}", verdicts[i]);
        same_time(&cli["verdict"]["reached_s"], &bag["time_to_reach_s"], period, &format!("{controller} first reach"));
        same_time(
            &cli["verdict"]["stayed_from_s"],
            &bag["stayed_from_s"],
            period,
            &format!("{controller} stayed from"),
        );
        let t_switch = num(&cli["switch_time_s"], "switch time");
        assert!(
            verdicts[i].contains(&format!("reached at {:.2} s", num(&bag["time_to_reach_s"], "reach"))),
            "{}",
            verdicts[i]
        );
        assert!(
            t_switch >= num(&cli["verdict"]["reached_s"], "reach") - 1e-9,
            "{controller}: the switch comes after the region is reached"
        );
    }

    // The report on the demo's bags: its nominal run, its seeded batches and its Task 6 table.
    let bags: Vec<String> = demo["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let run_dir = std::path::PathBuf::from(r["run_dir"].as_str().unwrap());
            run_dir.join(r["scenario"].as_str().unwrap()).display().to_string()
        })
        .collect();
    let rep_dir = d("rep");
    let mut args = vec![
        "--json",
        "--out",
        rep_dir.as_str(),
        "report",
        "--no-ocp",
        "--no-robustness",
        "--starts",
        "6",
        "--seed",
        "3",
        "--rl-episodes",
        "2",
        "--bags",
    ];
    args.extend(bags.iter().map(|s| s.as_str()));
    let rep = acrobot(&args, 63);
    let n = &rep["numbers"];
    let mb_batch = acrobot(&["--json", "--out", &d("mb5"), "hybrid", "--no-gif", "--starts", "6", "--seed", "3"], 64);
    let rl_batch = acrobot(
        &["--json", "--out", &d("rl5"), "hybrid", "--controller", "rl", "--no-gif", "--starts", "6", "--seed", "3"],
        64,
    );
    assert_eq!(
        n["Tasks 3.2 and 4"]["seeded_starts"]["summary"]["success_rate"], mb_batch["success_rate"],
        "model-based batch"
    );
    assert_eq!(n["Task 5.4"]["model_based_success_rate"], mb_batch["success_rate"]);
    assert_eq!(n["Task 5.4"]["rl_hybrid"]["success_rate"], rl_batch["success_rate"], "RL batch");
    assert_eq!(
        n["Tasks 3.2 and 4"]["seeded_starts"]["summary"]["median_time_to_upright_s"],
        mb_batch["summary"]["median_time_to_upright_s"]
    );
    let nominal = acrobot(&["--json", "--out", &d("nom"), "hybrid", "--no-gif"], 65);
    assert_eq!(n["Tasks 3.2 and 4"]["nominal"]["verdict"], nominal["verdict"], "report's nominal run = acrobot hybrid");
    let task6 = n["task6"]["runs"].as_array().expect("Task 6 rows");
    for (row, bag) in task6.iter().zip(bag_metrics) {
        assert_eq!(row["success"], bag["success"], "report Task 6 vs demo");
        assert_eq!(row["stayed_from_s"], bag["stayed_from_s"]);
    }
}
