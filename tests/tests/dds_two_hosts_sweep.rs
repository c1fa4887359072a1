//! `acrobot sweep`: a reduced grid of the two-host real-time sweep (issue 16) — the RL hybrid at
//! (0 ms, 0 %) and (0 ms, 5 %), one 20 s run per cell, both runs at once (`--jobs 2`), each on its
//! own two hosts and wire. Robust to a loaded machine: the test does not require the runs to
//! succeed; it requires every field of `sweep.json`, the table and the plot, and that each run's
//! `success` is the evaluation core's verdict on that run's bag (read back here with
//! `bags::reader` and judged by `bags::metrics::compute`, i.e. `acrobot_study::success::judge`).
//! Bad input (a negative or non-finite delay or loss, an empty list, runs 0, jobs 0) exits 2
//! naming the field before any process starts (no output folder is made). Inside
//! `scripts/netns-run`.

mod dds_common;

use std::path::Path;
use std::process::{Command, Output};

use bags::reader::ReadRun;
use dds_common::{acrobot_exe, require_netns, scratch};

fn sweep(out: &Path, args: &[&str]) -> Output {
    Command::new(acrobot_exe())
        .current_dir(tests::peer::workspace_root())
        .args(["--json", "--out"])
        .arg(out)
        .arg("sweep")
        .args(args)
        .output()
        .expect("acrobot sweep")
}

#[test]
fn reduced_grid_reports_the_bags_verdicts_with_table_and_plot() {
    require_netns();
    let dir = scratch("two_host_sweep");
    let args = ["--scenarios", "hybrid_rl", "--delays", "0", "--losses", "0,5", "--runs", "1", "--jobs", "2"];
    let o = sweep(&dir, &args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "acrobot sweep failed: {stderr}");
    let printed: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).expect("one JSON object on stdout");
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).expect("sweep.json")).unwrap();
    assert_eq!(printed, file, "the printed result is the file's");
    assert_eq!(file["jobs"], 2);
    assert!(file["wall_s"].as_f64().unwrap() > 0.0);
    let cells = file["cells"].as_array().expect("cells");
    assert_eq!(cells.len(), 2, "{file}");
    for (c, loss) in cells.iter().zip([0.0, 5.0]) {
        assert_eq!(c["scenario"], "hybrid_rl");
        assert_eq!(c["delay_ms"].as_f64(), Some(0.0));
        assert_eq!(c["loss_pct"].as_f64(), Some(loss));
        assert_eq!(c["runs"], 1);
        for k in ["successes", "success_rate", "int_u2_mean", "latency_median_ms", "latency_p99_ms"] {
            assert!(c.get(k).is_some(), "cell has no {k}: {c}");
        }
        let r = &c["results"][0];
        eprintln!("cell {} ms {} %: {}", c["delay_ms"], c["loss_pct"], r);
        let run_dir = r["run_dir"].as_str().unwrap_or_else(|| panic!("no run folder: {r}"));
        let series = bags::reader::RunSeries::read(&Path::new(run_dir).join("hybrid_rl")).expect("the run's bag");
        let m = bags::metrics::compute(&series, &Default::default()).expect("metrics of the bag");
        assert_eq!(r["success"].as_bool(), Some(m.success), "sweep verdict vs the bag's: {r}");
        assert_eq!(c["successes"].as_u64(), Some(m.success as u64));
        assert_eq!(r["int_u2"].as_f64(), Some(m.int_u2));
        // The cell's pooled latency is the run's (one run): the bag's simulator status.
        let timing = m.timing.expect("a real-time run has timing");
        assert!(timing.answered > 0, "no state was answered: {r}");
        assert!(c["latency_median_ms"].as_f64().unwrap() > 0.0);
        assert!(c["latency_p99_ms"].as_f64().unwrap() >= c["latency_median_ms"].as_f64().unwrap());
        if loss > 0.0 {
            assert!(r["frames_dropped"].as_u64().unwrap() > 0, "5 % loss dropped nothing: {r}");
        }
    }
    let md = std::fs::read_to_string(dir.join("sweep.md")).expect("sweep.md");
    assert_eq!(md.lines().filter(|l| l.starts_with("| hybrid_rl |")).count(), 2, "{md}");
    let svg = std::fs::read_to_string(dir.join("sweep.svg")).expect("sweep.svg");
    assert!(svg.contains("<svg") && svg.contains("success rate"), "not the plot");
}

#[test]
fn bad_input_exits_2_naming_the_field_before_any_process_starts() {
    let dir = scratch("two_host_sweep_bad");
    for (args, field) in [
        (vec!["--delays", "0,-2"], "delays"),
        (vec!["--delays", "nan"], "delays"),
        (vec!["--delays", "0,inf"], "delays"),
        (vec!["--losses", "-1"], "losses"),
        (vec!["--losses", "101"], "losses[0]"),
        (vec!["--losses", ""], "losses"),
        (vec!["--scenarios", ""], "scenarios"),
        (vec!["--runs", "0"], "runs"),
        (vec!["--jobs", "0"], "jobs"),
        (vec!["--duration", "-5"], "duration"),
        (vec!["--grid", "diagonal"], "grid"),
        (vec!["--scenarios", "no_such_scenario"], "scenarios[0]"),
    ] {
        let out = dir.join("out");
        let o = sweep(&out, &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&format!("error: {field}")), "{args:?} should name {field}: {err}");
        assert!(!out.exists(), "{args:?}: the sweep made its output folder before refusing");
    }
}
