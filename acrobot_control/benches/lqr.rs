//! CARE/LQR solve speed against the Python references timed in the same run.
//!
//! The peer `peers/lqr_bench.py` times `control.lqr` and
//! `scipy.linalg.solve_continuous_are` on the course linearization; this bench times
//! [`acrobot_control::lqr::lqr`] on our linearization of the same plant (criterion,
//! plus a median-of-batches timing used for the ratio). The ratios and both timings
//! are printed and written to `target/bench-results/lqr.json`.

use std::hint::black_box;
use std::time::Instant;

use acrobot_control::linearize::{linearize, upright_equilibrium};
use acrobot_control::lqr::{diag_q, lqr};
use acrobot_sim::model::upright;
use acrobot_sim::AcrobotParams;
use criterion::Criterion;
use serde_json::json;
use tests::bench::{criterion_median_s, run_peer_json};
use tests::peer::workspace_root as root;

/// Median seconds per call over `batches` batches of ~50 ms each.
fn median_per_call(mut f: impl FnMut(), batches: usize) -> f64 {
    let t0 = Instant::now();
    let mut n = 0u64;
    while t0.elapsed().as_secs_f64() < 0.05 {
        f();
        n += 1;
    }
    let mut per: Vec<f64> = (0..batches)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..n {
                f();
            }
            t.elapsed().as_secs_f64() / n as f64
        })
        .collect();
    per.sort_by(f64::total_cmp);
    per[per.len() / 2]
}

fn main() {
    let p = AcrobotParams::default();
    let q = diag_q(&[10.0, 10.0, 1.0, 1.0]).expect("Q");
    let r = 1.0;
    let lin = linearize(&p, &upright(), upright_equilibrium(&p).u);
    let (a, b) = (lin.a, lin.b);

    let mut c = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3))
        .sample_size(50)
        .configure_from_args();
    c.bench_function("lqr/care_default_path", |bch| {
        bch.iter(|| lqr(black_box(&a), black_box(&b), black_box(&q), black_box(r)).expect("lqr"))
    });
    c.final_summary();

    let ours = median_per_call(
        || {
            black_box(lqr(black_box(&a), black_box(&b), black_box(&q), black_box(r)).expect("lqr"));
        },
        15,
    );
    // The ratio uses the slower of criterion's median and our own median-of-batches.
    let crit = criterion_median_s("lqr_care_default_path");
    let self_timed = ours;
    let ours = crit.map_or(ours, |c| c.max(ours));
    let qrows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| q[(i, j)]).collect()).collect();
    let params = json!({"m1": p.m1, "m2": p.m2, "l1": p.l1, "l2": p.l2, "lc1": p.lc1, "lc2": p.lc2, "I1": p.i1, "I2": p.i2, "g": p.g});
    let peer = run_peer_json("lqr_bench.py", &[], &json!({"params": params, "q": qrows, "r": r}));
    let t_ctl = peer["control_lqr_s"].as_f64().expect("control_lqr_s");
    let t_sp = peer["scipy_care_s"].as_f64().expect("scipy_care_s");
    let result = json!({
        "benchmark": "CARE solve, course plant at upright, Q = diag(10,10,1,1), R = 1",
        "ours_s": ours,
        "ours_criterion_median_s": crit,
        "ours_self_timed_median_s": self_timed,
        "control_lqr_s": t_ctl,
        "scipy_solve_continuous_are_s": t_sp,
        "ratio_vs_control_lqr": t_ctl / ours,
        "ratio_vs_scipy_care": t_sp / ours,
        "goal_ratio": 100.0,
        "peer_versions": peer["versions"],
    });
    println!("lqr: ours {:.2} µs/solve; control.lqr {:.1} µs ({:.0}×); scipy solve_continuous_are {:.1} µs ({:.0}×); goal ≥ 100×",
        ours * 1e6, t_ctl * 1e6, t_ctl / ours, t_sp * 1e6, t_sp / ours);
    let dir = root().join("target/bench-results");
    std::fs::create_dir_all(&dir).expect("results dir");
    let path = dir.join("lqr.json");
    std::fs::write(&path, serde_json::to_string_pretty(&result).expect("json")).expect("write results");
    println!("lqr: results in {}", path.display());
}
