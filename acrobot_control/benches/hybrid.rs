//! A whole 15 s in-process hybrid run (MPC swing-up → saturated LQR), issue 4 goal
//! ≤ 0.5 s wall: building the MPC (Riccati sweep, solver setup) + 750 sampled steps
//! (RK4 plant, 10 substeps per period). The switching level comes from the basin
//! estimate, computed once outside the timing (it is a design step).
//!
//! Python reference: the CasADi NMPC peer's per-step time measured in the same run,
//! times the number of swing-up steps of our run, plus nothing for the LQR part — a
//! lower bound for a Python hybrid with that tracker. Results: stdout and
//! `target/bench-results/hybrid.json`.

use std::hint::black_box;
use std::time::Instant;

use acrobot_control::hybrid::{estimate_basin, BasinSettings, HybridController, Switcher, SwitcherSettings};
use acrobot_control::lqr::LqrController;
use acrobot_control::mpc::{MpcSettings, MpcTracker};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::metrics::UprightRegion;
use acrobot_sim::model::upright;
use acrobot_sim::{simulate_sampled, Integrator, Plant, SampledOptions, State};
use criterion::Criterion;
use serde_json::{json, Value};
use tests::bench::{criterion_median_s, run_peer_json};
use tests::peer::workspace_root as root;

fn main() {
    let path = root().join("trajectories/swingup_T5_N100.json");
    let traj = ReferenceTrajectory::load(&path).expect("reference trajectory (acrobot swingup)");
    let reference = Reference::new(&traj).expect("reference");
    let p = traj.params;
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 }).expect("plant");
    let q = acrobot_control::lqr::diag_q(&[10.0, 10.0, 1.0, 1.0]).expect("positive weights");
    let (mut lqr, sol) = LqrController::upright_with_solution(&p, &q, 1.0, Some(5.0)).expect("lqr");
    let basin = estimate_basin(
        &plant,
        &mut lqr,
        &UprightRegion::default(),
        &upright(),
        &sol.s,
        200,
        0,
        &BasinSettings::default(),
    )
    .expect("basin");
    let settings = MpcSettings::default();
    let opts = SampledOptions::new(settings.period, 15.0).with_u_max(5.0);

    let whole_run = || {
        let mpc = MpcTracker::new(reference.clone(), settings.clone()).expect("mpc");
        let sw = Switcher::new(SwitcherSettings::new(sol.s, basin.level)).expect("switcher");
        let mut h = HybridController::new(sw, mpc, lqr, 5.0).expect("hybrid");
        let run = simulate_sampled(&plant, &mut h, &State::zeros(), &opts).expect("run");
        (run, h.events().to_vec())
    };
    let (run0, events) = whole_run();
    assert!(!events.is_empty(), "the hybrid did not switch");
    let swingup_steps = run0.controls.iter().filter(|c| c.mode == acrobot_sim::Mode::Swingup).count();

    let mut c = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(5))
        .sample_size(10)
        .configure_from_args();
    c.bench_function("hybrid/run_15s", |b| b.iter(|| black_box(whole_run())));
    c.final_summary();

    let mut walls: Vec<f64> = (0..5)
        .map(|_| {
            let t0 = Instant::now();
            black_box(whole_run());
            t0.elapsed().as_secs_f64()
        })
        .collect();
    walls.sort_by(f64::total_cmp);
    let self_median = walls[walls.len() / 2];
    let crit = criterion_median_s("hybrid_run_15s");
    let ours = crit.map_or(self_median, |c| c.max(self_median));

    let q_rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| settings.q[(i, j)]).collect()).collect();
    let req = json!({
        "reference": serde_json::from_str::<Value>(&std::fs::read_to_string(&path).expect("read")).expect("json"),
        "horizon": settings.horizon, "period": settings.period, "q": q_rows, "r": settings.r,
        "u_max": settings.u_max, "duration": 5.0, "max_steps": 50,
    });
    let peer = run_peer_json("mpc_casadi.py", &["track"], &req);
    let peer_step = peer["solve_time_s"]["median"].as_f64().expect("peer median");
    let peer_lower_bound = peer_step * swingup_steps as f64;
    let result = json!({
        "benchmark": "whole 15 s in-process hybrid run (MPC construction + 750 sampled steps, RK4 plant)",
        "ours_s": ours,
        "ours_criterion_median_s": crit,
        "ours_self_timed_median_s": self_median,
        "goal_s": 0.5,
        "swingup_steps": swingup_steps,
        "switch_time_s": events[0].t,
        "casadi_nmpc_step_median_s": peer_step,
        "python_hybrid_lower_bound_s": peer_lower_bound,
        "ratio_vs_python_lower_bound": peer_lower_bound / ours,
    });
    println!(
        "hybrid 15 s run: {:.1} ms (criterion {:?} ms, self-timed {:.1} ms), goal ≤ 500 ms; CasADi NMPC × {} swing-up steps ≥ {:.2} s → ≥ {:.0}×",
        ours * 1e3, crit.map(|c| c * 1e3), self_median * 1e3, swingup_steps, peer_lower_bound, peer_lower_bound / ours
    );
    let dir = root().join("target/bench-results");
    std::fs::create_dir_all(&dir).expect("results dir");
    let out = dir.join("hybrid.json");
    std::fs::write(&out, serde_json::to_string_pretty(&result).expect("json")).expect("write");
    println!("hybrid: results in {}", out.display());
}
