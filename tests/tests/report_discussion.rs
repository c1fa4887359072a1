//! The report's Task 6 discussion numbers against an independent reader: torque
//! smoothness (max |Δu| and where, 95th-percentile step, Σ|Δu|, first mode switch and the
//! jump there) from `peers/report_smoothness.py` (`mcap` + `mcap_ros2` + numpy) must equal
//! `bags::discussion::smoothness` on the same bags, and the generated report must state
//! those numbers and the caller's success rates / robustness verdicts.
//!
//! `report_task54_matches_the_hybrid_cli`: the report's Task 4 robustness verdicts and the
//! Task 5.4 success rates of both hybrids are those of `acrobot hybrid [--controller rl]
//! --starts N --seed S --json` (needs `cargo build --release -p acrobot_bringup`; no DDS).

use acrobot_sim::{AcrobotParams, Control, Controller, Integrator, Plant, SampledOptions, State};
use bags::discussion::{smoothness, ControllerFacts, StudyFacts};
use bags::synth::{record_trajectory, RunMeta};
use bags::{BagWriter, WriterSettings};

/// Pumps, then switches to a stiff hold at `t_switch` (a torque jump there).
struct Pump {
    t_switch: f64,
    gain: f64,
}
impl Controller for Pump {
    fn control(&mut self, t: f64, x: &State) -> Control {
        if t < self.t_switch {
            Control::new((self.gain * x[2]).clamp(-4.0, 4.0), acrobot_sim::Mode::Swingup)
        } else {
            Control::new((-5.0 * x[1] - x[3] + 1.0).clamp(-4.0, 4.0), acrobot_sim::Mode::Stabilize)
        }
    }
}

#[test]
fn smoothness_matches_numpy_and_report_states_it() {
    let dir = tests::peer::workspace_root().join("target").join("bags-tests").join(format!("discussion-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let plant = Plant::new(AcrobotParams::default(), Integrator::default()).unwrap();
    let mut paths = Vec::new();
    for (i, (ts, g, x0)) in [(6.0, 2.0, State::new(0.3, 0.4, 0.0, 0.0)), (9.0, 3.0, State::new(0.1, -0.2, 0.5, 0.0))].into_iter().enumerate() {
        let traj = acrobot_sim::simulate_sampled(&plant, &mut Pump { t_switch: ts, gain: g }, &x0, &SampledOptions::new(0.02, 12.0)).unwrap();
        let p = dir.join(format!("run{i}.mcap"));
        let w = BagWriter::create(&p, WriterSettings::default()).unwrap();
        record_trajectory(w, &traj, "pump", &RunMeta { scenario: format!("run{i}"), ..Default::default() }, 5_000_000_000).unwrap();
        paths.push(p);
    }
    let mut ours = Vec::new();
    for p in &paths {
        let py = tests::peer::run_peer("report_smoothness.py", &[p.display().to_string()], None);
        let s = smoothness(&bags::reader::RunSeries::read(p).unwrap());
        let close = |a: f64, b: &serde_json::Value, what: &str| {
            let b = b.as_f64().unwrap_or_else(|| panic!("{what}: numpy gave {b}"));
            assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{what}: ours {a} vs numpy {b}");
        };
        close(s.max_du, &py["max_du"], "max |du|");
        close(s.max_du_t, &py["max_du_t"], "t of max |du|");
        close(s.p95_du, &py["p95_du"], "p95 |du|");
        close(s.total_variation, &py["total_variation"], "total variation");
        close(s.switch_t.expect("the run switches"), &py["switch_t"], "switch time");
        close(s.switch_du.expect("a jump at the switch"), &py["switch_du"], "jump at the switch");
        assert!(s.switch_du.unwrap() > 0.1, "the stiff hold makes a visible jump");
        ours.push(s);
    }
    let facts = StudyFacts {
        starts: 7,
        seed: 42,
        perturbation: 0.05,
        controllers: vec![
            ControllerFacts { label: "A".into(), success_rate: Some(6.0 / 7.0), robustness: vec![("m2".into(), false), ("noise".into(), true)], build: vec!["a model".into()], ..Default::default() },
            ControllerFacts { label: "B".into(), success_rate: Some(1.0 / 7.0), robustness: vec![("m2".into(), true), ("noise".into(), true)], build: vec!["training".into()], ..Default::default() },
        ],
    };
    let opts = bags::report::ReportOptions { out_dir: dir.join("report"), bags: paths.clone(), ocp: false, facts: Some(facts), ..Default::default() };
    let rep = bags::report::generate(&opts).unwrap();
    let md = std::fs::read_to_string(&rep.markdown).unwrap();
    let d = &md[md.find("### Discussion").expect("a generated discussion")..];
    let (a, b) = (&ours[0], &ours[1]);
    let tv = format!("(Σ|Δu| {:.1} vs {:.1} N·m)", b.total_variation, a.total_variation);
    assert!(d.contains(&tv), "discussion states the total variations {tv}:\n{d}");
    let sw = format!("|Δu| at the first switch (t = {:.2} s) = {:.2} N·m", a.switch_t.unwrap(), a.switch_du.unwrap());
    assert!(d.contains(&sw), "{sw} missing:\n{d}");
    assert!(d.contains("On 7 seeded starts") && d.contains("A succeeds in 86 % of the starts, B in 14 %"), "{d}");
    assert!(d.contains("**Robustness (A):** fails m2") && d.contains("**Robustness (B):** survives every perturbation run"), "{d}");
    assert!(d.contains("- A: a model.") && d.contains("- B: training."), "{d}");
    assert_eq!(rep.numbers["task6"]["smoothness"][1]["total_variation"].as_f64().unwrap(), b.total_variation);
}

fn acrobot(args: &[&str]) -> serde_json::Value {
    let target = std::env::var("CARGO_TARGET_DIR").map(std::path::PathBuf::from).unwrap_or_else(|_| tests::peer::workspace_root().join("target"));
    let exe = target.join("release").join("acrobot");
    assert!(exe.exists(), "{} not found: run `cargo build --release -p acrobot_bringup` first", exe.display());
    let out = std::process::Command::new(&exe).current_dir(tests::peer::workspace_root()).args(args).output().expect("run acrobot");
    assert!(out.status.success(), "acrobot {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("acrobot {args:?}: stdout is not one JSON object: {e}"))
}

#[test]
fn report_task54_matches_the_hybrid_cli() {
    let dir = tests::peer::workspace_root().join("target").join("bags-tests").join(format!("report54-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = |n: &str| dir.join(n).display().to_string();
    let rep = acrobot(&["--json", "--out", &d("rep"), "report", "--no-ocp", "--starts", "5", "--seed", "3", "--rl-episodes", "2"]);
    let n = &rep["numbers"];
    let mb = acrobot(&["--json", "--out", &d("mb"), "hybrid", "--no-gif", "--starts", "5", "--seed", "3"]);
    let rl = acrobot(&["--json", "--out", &d("rl"), "hybrid", "--controller", "rl", "--no-gif", "--starts", "5", "--seed", "3"]);
    let nominal = acrobot(&["--json", "--out", &d("nom"), "hybrid", "--no-gif"]);
    assert_eq!(n["Tasks 3.2 and 4"]["seeded_starts"]["success_rate"], mb["success_rate"], "model-based success rate");
    assert_eq!(n["Task 5.4"]["model_based"]["success_rate"], mb["success_rate"]);
    assert_eq!(n["Task 5.4"]["rl_hybrid"]["success_rate"], rl["success_rate"], "RL hybrid success rate");
    assert_eq!(n["Task 5.4"]["rl_hybrid"]["basin"]["switch_level"], rl["basin"]["switch_level"]);
    let rob = nominal["robustness"].as_object().expect("robustness runs");
    assert_eq!(rob.len(), 3);
    for (case, v) in rob {
        assert_eq!(n["Tasks 3.2 and 4"]["robustness"][case]["success"], v["success"], "robustness {case}");
        assert_eq!(n["Tasks 3.2 and 4"]["robustness"][case]["region_reached_s"], v["region_reached_s"], "robustness {case}");
    }
    assert_eq!(n["Task 5.4"]["rl_hybrid"]["robustness"].as_object().map(|m| m.len()), Some(3));
    let md = std::fs::read_to_string(dir.join("rep").join("report.md")).unwrap();
    assert!(md.contains("## Task 5.4") && md.contains("**Robustness runs**"), "sections present");
    assert!(!md.contains("### Discussion"), "no Task 6 without two bags");
}
