//! Issue 6 speed, with the Python peer (`peers/mcap_bench.py`: mcap + mcap_ros2 + numpy
//! + matplotlib) timed in the same run:
//!
//! * `recorder_10k_jointstate`: 10 000 raw JointState samples through the recorder queue
//!   into a finished MCAP (the DDS-independent part of the recorder; goal ≥ 10 000 msg/s);
//! * `read_metrics_60s_bag`: read a 60 s bag (50 Hz, 5 topics) and compute its metrics
//!   (goal ≤ 100 ms);
//! * `compare_two_60s_bags`: read two 60 s bags, all three SVG figures and both tables
//!   (goal ≤ 2 s).
//!
//! Ratios are printed on stderr and written to `target/criterion/bags_peers.json`.

use bags::reader::ReadRun;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use acrobot_msgs::{JointState, RosMessage};
use acrobot_sim::{AcrobotParams, Control, Controller, Integrator, Plant, SampledOptions, State};
use bags::metrics::{compute, MetricsSettings};
use bags::reader::RunSeries;
use bags::recorder::{RawSample, Recorder};
use bags::synth::{joint_state, record_trajectory, RunMeta};
use bags::{BagWriter, TopicSpec, WriterSettings};
use criterion::{criterion_group, criterion_main, Criterion};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// A damped pumping law with two modes: a plausible 60 s run.
struct Pump;
impl Controller for Pump {
    fn control(&mut self, t: f64, x: &State) -> Control {
        if t < 30.0 {
            Control::new((2.0 * x[2]).clamp(-3.0, 3.0), acrobot_sim::Mode::Swingup)
        } else {
            Control::new((-5.0 * x[1] - 1.0 * x[3]).clamp(-3.0, 3.0), acrobot_sim::Mode::Stabilize)
        }
    }
}

fn make_bag(path: &Path, x0: State) {
    let plant = Plant::new(AcrobotParams::default(), Integrator::default()).expect("plant");
    let traj = acrobot_sim::simulate_sampled(&plant, &mut Pump, &x0, &SampledOptions::new(0.02, 60.0)).expect("sim");
    let _ = std::fs::remove_file(path);
    let w = BagWriter::create(path, WriterSettings::default()).expect("writer");
    record_trajectory(
        w,
        &traj,
        "pump",
        &RunMeta { scenario: path.file_stem().unwrap().to_string_lossy().into(), ..Default::default() },
        1_000_000_000,
    )
    .expect("record");
}

fn recorder_10k(path: &Path, samples: &[Vec<u8>]) {
    let w = BagWriter::create(path, WriterSettings::default()).expect("writer");
    let rec = Recorder::start(
        w,
        &[TopicSpec::new("/joint_states", JointState::ROS_TYPE, JointState::DEFINITION)],
        Duration::from_millis(250),
    )
    .expect("start");
    let h = rec.handle();
    for (k, d) in samples.iter().enumerate() {
        h.push(RawSample { topic: 0, log_time_ns: k as u64, publish_time_ns: k as u64, data: d.clone() })
            .expect("push");
    }
    let s = rec.finish().expect("finish");
    assert_eq!(s.message_count, samples.len() as u64);
}

fn read_metrics(path: &Path) -> bags::metrics::RunMetrics {
    let run = RunSeries::read(path).expect("read");
    compute(&run, &MetricsSettings::default()).expect("metrics")
}

fn compare_two(a: &Path, b: &Path, out: &Path) {
    let runs = vec![RunSeries::read(a).expect("a"), RunSeries::read(b).expect("b")];
    acrobot_study::report::compare::compare(&runs, out, &MetricsSettings::default(), "svg").expect("compare");
}

fn best_of<F: FnMut()>(n: usize, mut f: F) -> f64 {
    (0..n)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn bench(c: &mut Criterion) {
    let dir = root().join("target/bags-bench");
    std::fs::create_dir_all(&dir).expect("bench dir");
    let a = dir.join("run_a.mcap");
    let b = dir.join("run_b.mcap");
    make_bag(&a, State::new(0.3, 0.4, 0.0, 0.0));
    make_bag(&b, State::new(0.1, -0.2, 0.0, 0.0));
    let samples: Vec<Vec<u8>> = (0..10_000)
        .map(|k| {
            acrobot_msgs::to_cdr(&joint_state(k as f64 * 1e-4, &State::new(k as f64, 0.0, 0.0, 0.0), 0.0)).expect("cdr")
        })
        .collect();
    let rec_path = dir.join("rec.mcap");
    let out = dir.join("compare");

    let mut g = c.benchmark_group("bags");
    g.sample_size(10);
    g.bench_function("recorder_10k_jointstate", |bch| bch.iter(|| recorder_10k(&rec_path, &samples)));
    g.bench_function("read_metrics_60s_bag", |bch| bch.iter(|| read_metrics(&a)));
    g.bench_function("compare_two_60s_bags", |bch| bch.iter(|| compare_two(&a, &b, &out)));
    g.finish();

    let rec_s = best_of(5, || recorder_10k(&rec_path, &samples));
    let rm_s = best_of(5, || {
        read_metrics(&a);
    });
    let cmp_s = best_of(3, || compare_two(&a, &b, &out));
    let ours = read_metrics(&a);
    let py = root().join(".venv-peers/bin/python");
    let peer = Command::new(&py)
        .arg(root().join("peers/mcap_bench.py"))
        .arg(&a)
        .arg(&b)
        .args(["--repeat", "3"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok());
    let get = |k: &str| peer.as_ref().and_then(|v| v[k].as_f64()).unwrap_or(f64::NAN);
    let report = serde_json::json!({
        "recorder_10k": {"ours_s": rec_s, "msgs_per_s": 10_000.0 / rec_s, "python_mcap_ros2_writer_s": get("write_10k_s"), "ratio": get("write_10k_s") / rec_s},
        "read_metrics_60s": {"ours_s": rm_s, "python_s": get("read_metrics_s"), "ratio": get("read_metrics_s") / rm_s},
        "compare_two_60s": {"ours_s": cmp_s, "python_matplotlib_s": get("compare_s"), "ratio": get("compare_s") / cmp_s},
        "check": {"ours_int_u2": ours.int_u2, "python_int_u2": peer.as_ref().map(|v| v["metrics"]["int_u2"].clone()),
                   "ours_peak_abs_u": ours.peak_abs_u, "python_peak_abs_u": peer.as_ref().map(|v| v["metrics"]["peak_abs_u"].clone())},
    });
    eprintln!("{}", serde_json::to_string_pretty(&report).expect("json"));
    let _ = std::fs::write(
        root().join("target/criterion/bags_peers.json"),
        serde_json::to_string_pretty(&report).expect("json"),
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
