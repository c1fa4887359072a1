//! The report's Task 6 discussion numbers against an independent reader: torque
//! smoothness (max |Δu| and where, 95th-percentile step, Σ|Δu|, first mode switch and the
//! jump there) from `peers/report_smoothness.py` (`mcap` + `mcap_ros2` + numpy) must equal
//! `acrobot_study::report::discussion::smoothness` on the same bags, and the generated report must state
//! those numbers and the caller's success rates / robustness verdicts.
//! (The CLI / report / demo / bag agreement is `study_agreement.rs`.)

use acrobot_sim::{AcrobotParams, Control, Controller, Integrator, Plant, SampledOptions, State};
use acrobot_study::report::discussion::{smoothness, ControllerFacts, StudyFacts};
use bags::reader::ReadRun;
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
    let dir = tests::peer::workspace_root()
        .join("target")
        .join("bags-tests")
        .join(format!("discussion-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let plant = Plant::new(AcrobotParams::default(), Integrator::default()).unwrap();
    let mut paths = Vec::new();
    for (i, (ts, g, x0)) in [(6.0, 2.0, State::new(0.3, 0.4, 0.0, 0.0)), (9.0, 3.0, State::new(0.1, -0.2, 0.5, 0.0))]
        .into_iter()
        .enumerate()
    {
        let traj = acrobot_sim::simulate_sampled(
            &plant,
            &mut Pump { t_switch: ts, gain: g },
            &x0,
            &SampledOptions::new(0.02, 12.0),
        )
        .unwrap();
        let p = dir.join(format!("run{i}.mcap"));
        let w = BagWriter::create(&p, WriterSettings::default()).unwrap();
        record_trajectory(
            w,
            &traj,
            "pump",
            &RunMeta { scenario: format!("run{i}"), ..Default::default() },
            5_000_000_000,
        )
        .unwrap();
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
            ControllerFacts {
                label: "A".into(),
                success_rate: Some(6.0 / 7.0),
                robustness: vec![("m2".into(), false), ("noise".into(), true)],
                build: vec!["a model".into()],
                ..Default::default()
            },
            ControllerFacts {
                label: "B".into(),
                success_rate: Some(1.0 / 7.0),
                robustness: vec![("m2".into(), true), ("noise".into(), true)],
                build: vec!["training".into()],
                ..Default::default()
            },
        ],
    };
    let runs = paths.iter().map(|p| bags::reader::RunSeries::read(p).unwrap()).collect();
    let opts = acrobot_study::report::ReportOptions {
        out_dir: dir.join("report"),
        runs,
        ocp: false,
        facts: Some(facts),
        ..Default::default()
    };
    let rep = acrobot_study::report::generate(&opts).unwrap();
    let md = std::fs::read_to_string(&rep.markdown).unwrap();
    let d = &md[md.find("### Discussion").expect("a generated discussion")..];
    let (a, b) = (&ours[0], &ours[1]);
    let tv = format!("(Σ|Δu| {:.1} vs {:.1} N·m)", b.total_variation, a.total_variation);
    assert!(d.contains(&tv), "discussion states the total variations {tv}:\n{d}");
    let sw = format!("|Δu| at the first switch (t = {:.2} s) = {:.2} N·m", a.switch_t.unwrap(), a.switch_du.unwrap());
    assert!(d.contains(&sw), "{sw} missing:\n{d}");
    assert!(d.contains("On 7 seeded starts") && d.contains("A succeeds in 86 % of the starts, B in 14 %"), "{d}");
    assert!(
        d.contains("**Robustness (A):** fails m2") && d.contains("**Robustness (B):** survives every perturbation run"),
        "{d}"
    );
    assert!(d.contains("- A: a model.") && d.contains("- B: training."), "{d}");
    assert_eq!(rep.numbers["task6"]["smoothness"][1]["total_variation"].as_f64().unwrap(), b.total_variation);
}
