//! 10 s LQR closed loop on the nonlinear plant, RK45 at the course tolerances
//! (max_step 0.01, rtol 1e-6, atol 1e-8), against `solve_ivp` timed in the same run.
//!
//! `acrobot_sim` sits below `acrobot_control`, so the gain is not computed here:
//! the peer `peers/ivp_bench.py` computes K with python-control (the course's
//! `nlsys` linearization + `ctl.lqr`), prints it, and times `solve_ivp` of
//! u = −K (x − x*) (angles wrapped); this bench integrates exactly that loop with
//! [`acrobot_sim::simulate_continuous`]. Results: stdout and
//! `target/bench-results/closed_loop.json`.

use std::hint::black_box;
use std::time::Instant;

use acrobot_sim::integrate::Rk45Options;
use acrobot_sim::metrics::state_error;
use acrobot_sim::model::upright;
use acrobot_sim::{simulate_continuous, AcrobotParams, State};
use criterion::Criterion;
use nalgebra::RowVector4;
use serde_json::json;
use tests::bench::{criterion_median_s, run_peer_json};
use tests::peer::workspace_root as root;

fn main() {
    let p = AcrobotParams::default();
    let x0 = State::new(std::f64::consts::PI + 0.1, -0.1, 0.0, 0.0);
    let t_end = 10.0;
    let params = json!({"m1": p.m1, "m2": p.m2, "l1": p.l1, "l2": p.l2, "lc1": p.lc1, "lc2": p.lc2, "I1": p.i1, "I2": p.i2, "g": p.g});
    let q = [[10.0, 0.0, 0.0, 0.0], [0.0, 10.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
    let peer = run_peer_json(
        "ivp_bench.py",
        &[],
        &json!({"params": params, "q": q, "r": 1.0, "x0": x0.as_slice(), "T": t_end, "repeats": 7}),
    );
    let kv: Vec<f64> = serde_json::from_value(peer["K"].clone()).expect("K");
    let k = RowVector4::from_column_slice(&kv);
    let x_eq = upright();
    let run = || {
        simulate_continuous(&p, |_t, x| -(k * state_error(x, &x_eq))[0], black_box(&x0), t_end, Rk45Options::course())
            .expect("closed loop")
    };

    let traj = run();
    let xf = *traj.final_state().expect("final state");
    let pf: Vec<f64> = serde_json::from_value(peer["final_state"].clone()).expect("final_state");
    let agreement = (0..4).map(|i| (xf[i] - pf[i]).abs()).fold(0.0, f64::max);

    let mut c = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(4))
        .sample_size(30)
        .configure_from_args();
    c.bench_function("closed_loop/lqr_10s_rk45_course_tolerances", |b| b.iter(|| black_box(run())));
    c.final_summary();

    let mut per: Vec<f64> = (0..15)
        .map(|_| {
            let t = Instant::now();
            black_box(run());
            t.elapsed().as_secs_f64()
        })
        .collect();
    per.sort_by(f64::total_cmp);
    let ours = per[per.len() / 2];
    // The ratio uses the slower of criterion's median and our own median of runs.
    let crit = criterion_median_s("closed_loop_lqr_10s_rk45_course_tolerances");
    let self_timed = ours;
    let ours = crit.map_or(ours, |c| c.max(ours));
    let t_py = peer["solve_ivp_s"].as_f64().expect("solve_ivp_s");
    let result = json!({
        "benchmark": "10 s LQR closed loop, x0 = [π+0.1, −0.1, 0, 0], RK45 max_step 0.01 rtol 1e-6 atol 1e-8",
        "ours_s": ours,
        "ours_criterion_median_s": crit,
        "ours_self_timed_median_s": self_timed,
        "solve_ivp_s": t_py,
        "ratio_vs_solve_ivp": t_py / ours,
        "goal_ratio": 200.0,
        "steps_ours": traj.t.len(),
        "steps_solve_ivp": peer["steps"],
        "final_state_max_abs_difference": agreement,
        "peer_versions": peer["versions"],
    });
    println!(
        "closed_loop: ours {:.3} ms per 10 s run ({} steps); solve_ivp {:.1} ms ({} steps) → {:.0}× (goal ≥ 200×); final states agree to {:.1e}",
        ours * 1e3, traj.t.len(), t_py * 1e3, peer["steps"], t_py / ours, agreement
    );
    let dir = root().join("target/bench-results");
    std::fs::create_dir_all(&dir).expect("results dir");
    let path = dir.join("closed_loop.json");
    std::fs::write(&path, serde_json::to_string_pretty(&result).expect("json")).expect("write results");
    println!("closed_loop: results in {}", path.display());
}
