//! Metrics from a bag against an independent reader and implementation:
//! `peers/mcap_bench.py` reads the bag with `mcap` + `mcap_ros2` and computes
//! ∫u² dt (torque held over each step), peak |u|, tip-height min/mean/max and
//! the first time in the upright region with numpy. The same bag through
//! `bags::reader` + `bags::metrics` must agree; `compare` writes the three
//! figures and tables whose CSV carries the same numbers.

use acrobot_sim::{AcrobotParams, Control, Controller, Integrator, Plant, SampledOptions, State};
use bags::reader::ReadRun;
use bags::synth::{record_trajectory, RunMeta};
use bags::{BagWriter, WriterSettings};

/// Swings up by pumping, then an energy-free hold: enters the upright region for some starts.
struct Pump;
impl Controller for Pump {
    fn control(&mut self, t: f64, x: &State) -> Control {
        if t < 8.0 {
            Control::new((2.0 * x[2]).clamp(-4.0, 4.0), acrobot_sim::Mode::Swingup)
        } else {
            Control::new((-5.0 * x[1] - x[3]).clamp(-4.0, 4.0), acrobot_sim::Mode::Stabilize)
        }
    }
}

#[test]
fn metrics_agree_with_numpy_on_mcap_ros2_data() {
    let dir =
        tests::peer::workspace_root().join("target").join("bags-tests").join(format!("metrics-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let plant = Plant::new(AcrobotParams::default(), Integrator::default()).unwrap();
    let mut paths = Vec::new();
    for (i, x0) in
        [State::new(0.3, 0.4, 0.0, 0.0), State::new(std::f64::consts::PI - 0.05, 0.05, 0.0, 0.0)].iter().enumerate()
    {
        let traj = acrobot_sim::simulate_sampled(&plant, &mut Pump, x0, &SampledOptions::new(0.02, 20.0)).unwrap();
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
    for p in &paths {
        let py = tests::peer::run_peer(
            "mcap_bench.py",
            &[p.display().to_string(), p.display().to_string(), "--repeat".into(), "1".into()],
            None,
        );
        let m = &py["metrics"];
        let run = bags::reader::RunSeries::read(p).unwrap();
        let ours = bags::metrics::compute(&run, &Default::default()).unwrap();
        let close = |a: f64, b: f64, what: &str| {
            assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{what}: ours {a} vs numpy {b}")
        };
        close(ours.int_u2, m["int_u2"].as_f64().unwrap(), "int_u2");
        close(ours.peak_abs_u, m["peak_abs_u"].as_f64().unwrap(), "peak_abs_u");
        close(ours.tip_height.min, m["tip_min"].as_f64().unwrap(), "tip min");
        close(ours.tip_height.mean, m["tip_mean"].as_f64().unwrap(), "tip mean");
        close(ours.tip_height.max, m["tip_max"].as_f64().unwrap(), "tip max");
        match (ours.time_to_reach_s, m["time_to_reach_s"].as_f64()) {
            (Some(a), Some(b)) => close(a, b, "time to reach"),
            (None, None) => {}
            other => panic!("time to reach disagrees: {other:?}"),
        }
        assert_eq!(ours.mode_switches, 1);
    }
    // The near-upright start is in the region from t = 0; the success flag follows the stay.
    let runs: Vec<_> = paths.iter().map(|p| bags::reader::RunSeries::read(p).unwrap()).collect();
    let out = acrobot_study::report::compare::compare(&runs, &dir.join("cmp"), &Default::default(), "svg").unwrap();
    assert_eq!(out.figures.len(), 3);
    for f in &out.figures {
        let svg = std::fs::read_to_string(f).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("run0") && svg.contains("run1"),
            "legend names both runs in {}",
            f.display()
        );
    }
    let csv = std::fs::read_to_string(&out.table_csv).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3);
    for (line, m) in lines[1..].iter().zip(&out.runs) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells[0], m.label);
        assert_eq!(cells[6].parse::<f64>().unwrap(), m.int_u2);
        assert_eq!(cells[2] == "true", m.success);
        assert_eq!(m.success, m.longest_upright_s >= 10.0);
    }
    let md = std::fs::read_to_string(&out.table_md).unwrap();
    assert!(md.contains("| run0 |") && md.contains("| run1 |"));
}
