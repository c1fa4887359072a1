//! MPC step speed (issue 4 goal: N = 20, median ≤ 1 ms, p99 ≤ 3 ms) against the
//! CasADi + IPOPT nonlinear MPC peer (`peers/mpc_casadi.py track`, same reference,
//! horizon, weights and period) timed in the same run.
//!
//! The step is timed on the states of a real closed-loop tracking run (so the QP sees
//! the active bounds of the swing-up), cycling through them with consecutive times.
//! Criterion gives the median; a self-timed pass over every step gives median / p99 /
//! max per step. Results: stdout and `target/bench-results/mpc.json`.
//!
//! QP backends in the same run (criterion, same states): `mpc/step_N20` is the default (own
//! warm-started active-set QP, stage grid cache); `mpc/step_N20_clarabel` the same step with
//! Clarabel; `mpc/step_N20_clarabel_nocache` Clarabel with every stage computed on the fly (the
//! step as it was before the own solver and the cache). The ratios are printed and stored.

use std::hint::black_box;
use std::time::Instant;

use acrobot_control::mpc::{MpcSettings, MpcTracker, QpBackend};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::{simulate_sampled, Integrator, Plant, SampledOptions, State};
use criterion::Criterion;
use serde_json::{json, Value};
use tests::bench::{criterion_median_s, pct, run_peer_json, thread_cpu_s};
use tests::peer::workspace_root as root;

fn main() {
    let path = root().join("trajectories/swingup_T5_N100.json");
    let traj = ReferenceTrajectory::load(&path).expect("reference trajectory (acrobot swingup)");
    let reference = Reference::new(&traj).expect("reference");
    let settings = MpcSettings::default();
    assert_eq!(settings.horizon, 20);
    let plant = Plant::new(traj.params, Integrator::Rk4 { substeps: 10 }).expect("plant");
    // The closed-loop states the tracker really sees.
    let mut mpc = MpcTracker::new(reference.clone(), settings.clone()).expect("mpc");
    let duration = reference.t_end() - reference.t_start();
    let run = simulate_sampled(
        &plant,
        &mut mpc,
        &reference.x(0.0),
        &SampledOptions::new(settings.period, duration).with_u_max(settings.u_max),
    )
    .expect("run");
    let states: Vec<(f64, State)> = run.t[..run.u.len()].iter().copied().zip(run.x.iter().copied()).collect();

    let mut c = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3))
        .sample_size(50)
        .configure_from_args();
    let mut k = 0usize;
    c.bench_function("mpc/step_N20", |b| {
        b.iter(|| {
            let (t, x) = states[k % states.len()];
            k += 1;
            black_box(mpc.step(black_box(t), black_box(&x)))
        })
    });
    let mut variant = |name: &str, qp: QpBackend, cache: bool| {
        let mut m = MpcTracker::new(reference.clone(), MpcSettings { qp, ..settings.clone() }).expect("mpc");
        m.set_grid_cache(cache);
        let mut k = 0usize;
        c.bench_function(name, |b| {
            b.iter(|| {
                let (t, x) = states[k % states.len()];
                k += 1;
                black_box(m.step(black_box(t), black_box(&x)))
            })
        });
    };
    variant("mpc/step_N20_clarabel", QpBackend::Clarabel, true);
    variant("mpc/step_N20_clarabel_nocache", QpBackend::Clarabel, false);
    c.final_summary();
    let own_crit = criterion_median_s("mpc_step_N20");
    let clarabel_crit = criterion_median_s("mpc_step_N20_clarabel");
    let nocache_crit = criterion_median_s("mpc_step_N20_clarabel_nocache");
    let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
    println!(
        "mpc step N=20 criterion medians: own+cache {:?} ms, clarabel+cache {:?} ms, clarabel on the fly {:?} ms; \
         clarabel/own {:.1?}×, clarabel-on-the-fly/own {:.1?}×",
        own_crit.map(|v| v * 1e3),
        clarabel_crit.map(|v| v * 1e3),
        nocache_crit.map(|v| v * 1e3),
        ratio(clarabel_crit, own_crit),
        ratio(nocache_crit, own_crit)
    );

    // Self-timed: every step of the run, 4 passes.
    let mut per = Vec::with_capacity(states.len() * 4);
    let mut cpu = Vec::with_capacity(states.len() * 4);
    let mut not_ok = 0usize;
    for _ in 0..4 {
        mpc = MpcTracker::new(reference.clone(), settings.clone()).expect("mpc");
        for (t, x) in &states {
            let c0 = thread_cpu_s();
            let t0 = Instant::now();
            let ctl = black_box(mpc.step(*t, x));
            per.push(t0.elapsed().as_secs_f64());
            cpu.push(thread_cpu_s() - c0);
            not_ok += (!ctl.status.is_ok()) as usize;
        }
    }
    per.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    let (median, p99, max) = (pct(&per, 0.5), pct(&per, 0.99), per[per.len() - 1]);
    let (cpu_median, cpu_p99, cpu_max) = (pct(&cpu, 0.5), pct(&cpu, 0.99), cpu[cpu.len() - 1]);
    let crit = criterion_median_s("mpc_step_N20");

    // The peer: first 1 s (50 steps) of the same tracking problem.
    let q_rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| settings.q[(i, j)]).collect()).collect();
    let req = json!({
        "reference": serde_json::from_str::<Value>(&std::fs::read_to_string(&path).expect("read")).expect("json"),
        "horizon": settings.horizon, "period": settings.period, "q": q_rows, "r": settings.r,
        "u_max": settings.u_max, "duration": duration, "max_steps": 50,
    });
    let peer = run_peer_json("mpc_casadi.py", &["track"], &req);
    let peer_median = peer["solve_time_s"]["median"].as_f64().expect("peer median");
    let peer_cpu = peer["cpu_time_s"]["median"].as_f64().expect("peer cpu");
    let ours_median = crit.map_or(median, |c| c.max(median));
    let result = json!({
        "benchmark": "one LTV-MPC step (stage grid cache + condensed QP, own solver), N = 20, h = 0.02 s, \
                      on the swing-up closed-loop states",
        "backends_criterion_median_s": {
            "own_cache": own_crit, "clarabel_cache": clarabel_crit, "clarabel_on_the_fly": nocache_crit
        },
        "ratio_clarabel_over_own": ratio(clarabel_crit, own_crit),
        "ratio_clarabel_on_the_fly_over_own": ratio(nocache_crit, own_crit),
        "ours_median_s": ours_median,
        "ours_criterion_median_s": crit,
        "ours_self_timed": {"median_s": median, "p99_s": p99, "max_s": max, "steps": per.len(), "non_ok_steps": not_ok},
        "ours_thread_cpu": {"median_s": cpu_median, "p99_s": cpu_p99, "max_s": cpu_max},
        "goal": {"median_s": 1e-3, "p99_s": 3e-3},
        "casadi_ipopt_nmpc_step": {"median_wall_s": peer_median, "median_cpu_s": peer_cpu, "steps": peer["steps"]},
        "ratio_vs_casadi_wall": peer_median / ours_median,
        "ratio_vs_casadi_cpu": peer_cpu / ours_median,
    });
    println!(
        "mpc step N=20, thread CPU time: median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        cpu_median * 1e3,
        cpu_p99 * 1e3,
        cpu_max * 1e3
    );
    println!(
        "mpc step N=20: median {:.3} ms (criterion {:?}), p99 {:.3} ms, max {:.3} ms over {} steps ({} non-ok); CasADi/IPOPT NMPC median {:.2} ms wall, {:.2} ms CPU → {:.0}× / {:.0}×",
        median * 1e3, crit.map(|c| c * 1e3), p99 * 1e3, max * 1e3, per.len(), not_ok, peer_median * 1e3, peer_cpu * 1e3, peer_median / ours_median, peer_cpu / ours_median
    );
    let dir = root().join("target/bench-results");
    std::fs::create_dir_all(&dir).expect("results dir");
    let out = dir.join("mpc.json");
    std::fs::write(&out, serde_json::to_string_pretty(&result).expect("json")).expect("write");
    println!("mpc: results in {}", out.display());
}
