//! RTI NMPC step speed (issue 13 goal: horizon ≥ 1 s, median ≤ 1 ms, thread-CPU p99 ≤ 3 ms)
//! against the CasADi + IPOPT NMPC peer (`peers/mpc_casadi.py track`: the same NLP — horizon,
//! period, RK4 substeps, weights, terminal weight — solved to convergence every period, warm
//! started from its shifted solution) timed in the same run.
//!
//! The step is timed on the states of a real closed-loop swing-up (T = 5 s reference, so the QP
//! sees the active torque bounds), replayed in order with consecutive times so that every step
//! carries the shifted plan as in closed loop. Criterion gives the median of `nmpc/rti_step_N50`
//! (own active-set QP) and `nmpc/rti_step_N50_clarabel`; a self-timed pass over every step gives
//! wall and thread-CPU median / p99 / max and the preparation / feedback split. Results: stdout
//! and `target/criterion/nmpc_rti.json`.

use std::hint::black_box;
use std::time::Instant;

use acrobot_control::lqr::LqrController;
use acrobot_control::mpc::QpBackend;
use acrobot_control::nmpc::{NmpcController, NmpcSettings, NmpcTerminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::{simulate_sampled, Integrator, Plant, SampledOptions, State};
use criterion::Criterion;
use serde_json::{json, Value};
use tests::bench::{criterion_median_s, pct, run_peer_json, thread_cpu_s};
use tests::peer::workspace_root as root;

fn stats(mut v: Vec<f64>) -> Value {
    v.sort_by(f64::total_cmp);
    json!({"median_s": pct(&v, 0.5), "p99_s": pct(&v, 0.99), "max_s": v[v.len() - 1]})
}

/// Every step of the run in order, 4 passes, each from a fresh controller.
fn self_timed(reference: &Reference, settings: &NmpcSettings, states: &[(f64, State)]) -> Value {
    let (mut wall, mut cpu, mut prep, mut feed) = (vec![], vec![], vec![], vec![]);
    let mut not_ok = 0usize;
    for _ in 0..4 {
        let mut c = NmpcController::new(reference.clone(), settings.clone()).expect("nmpc");
        for (t, x) in states {
            let c0 = thread_cpu_s();
            let t0 = Instant::now();
            let ctl = black_box(c.step(*t, x));
            wall.push(t0.elapsed().as_secs_f64());
            cpu.push(thread_cpu_s() - c0);
            let info = c.last_step().expect("step info");
            prep.push(info.prepare_s);
            feed.push(info.feedback_s);
            not_ok += (!ctl.status.is_ok()) as usize;
        }
    }
    let steps = wall.len();
    json!({"wall": stats(wall), "thread_cpu": stats(cpu), "prepare": stats(prep), "feedback": stats(feed),
           "steps": steps, "non_ok_steps": not_ok})
}

fn main() {
    let path = root().join("trajectories/swingup_T5_N100.json");
    let traj = ReferenceTrajectory::load(&path).expect("reference trajectory");
    let reference = Reference::new(&traj).expect("reference");
    let p = traj.params;
    let base = NmpcSettings::default();
    let (_, lqr) = LqrController::upright_with_solution(&p, &base.q, base.r, Some(base.u_max)).expect("lqr");
    // The peer has one fixed terminal weight; ours uses the same one here (TVLQR S costs the same per step).
    let settings = NmpcSettings { terminal: NmpcTerminal::Fixed { p: lqr.s }, ..base };
    let horizon_s = settings.horizon as f64 * settings.period;
    assert!(horizon_s >= 1.0 - 1e-12, "the goal is for a horizon of at least 1 s");
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 }).expect("plant");
    let mut nmpc = NmpcController::new(reference.clone(), settings.clone()).expect("nmpc");
    let duration = reference.t_end() - reference.t_start();
    let opts = SampledOptions::new(settings.period, duration).with_u_max(settings.u_max);
    let run = simulate_sampled(&plant, &mut nmpc, &reference.x(0.0), &opts).expect("run");
    let states: Vec<(f64, State)> = run.t[..run.u.len()].iter().copied().zip(run.x.iter().copied()).collect();

    let mut c = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3))
        .sample_size(50)
        .configure_from_args();
    for (name, qp) in [("nmpc/rti_step_N50", QpBackend::Own), ("nmpc/rti_step_N50_clarabel", QpBackend::Clarabel)] {
        let mut m = NmpcController::new(reference.clone(), NmpcSettings { qp, ..settings.clone() }).expect("nmpc");
        let mut k = 0usize;
        c.bench_function(name, |b| {
            b.iter(|| {
                let (t, x) = states[k % states.len()];
                k += 1;
                black_box(m.step(black_box(t), black_box(&x)))
            })
        });
    }
    c.final_summary();
    let own_crit = criterion_median_s("nmpc_rti_step_N50");
    let clarabel_crit = criterion_median_s("nmpc_rti_step_N50_clarabel");
    let timed = self_timed(&reference, &settings, &states);
    let self_median = timed["wall"]["median_s"].as_f64().expect("median");
    let ours_median = own_crit.map_or(self_median, |c| c.max(self_median));

    // The peer: the first 1 s (50 steps) of the same closed-loop tracking problem.
    let q_rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| settings.q[(i, j)]).collect()).collect();
    let p_rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| lqr.s[(i, j)]).collect()).collect();
    let req = json!({
        "reference": serde_json::from_str::<Value>(&std::fs::read_to_string(&path).expect("read")).expect("json"),
        "horizon": settings.horizon, "period": settings.period, "substeps": settings.substeps, "q": q_rows,
        "r": settings.r, "u_max": settings.u_max, "duration": duration, "max_steps": 50, "p": p_rows,
    });
    let peer = run_peer_json("mpc_casadi.py", &["track"], &req);
    let peer_median = peer["solve_time_s"]["median"].as_f64().expect("peer median");
    let peer_cpu = peer["cpu_time_s"]["median"].as_f64().expect("peer cpu");
    let result = json!({
        "benchmark": "one RTI NMPC step (shift, RK4 sensitivities, condensed Gauss-Newton QP on the own \
                      active-set solver), N = 50, h = 0.02 s (1 s horizon), 2 RK4 substeps, on the T = 5 s \
                      swing-up closed-loop states",
        "horizon_s": horizon_s,
        "criterion_median_s": {"own": own_crit, "clarabel": clarabel_crit},
        "ratio_clarabel_over_own": own_crit.zip(clarabel_crit).map(|(a, b)| b / a),
        "ours_median_s": ours_median,
        "ours_self_timed": timed,
        "goal": {"median_s": 1e-3, "cpu_p99_s": 3e-3},
        "casadi_ipopt_nmpc_step": {"median_wall_s": peer_median, "median_cpu_s": peer_cpu, "steps": peer["steps"],
                                   "statuses": peer["statuses"]},
        "ratio_vs_casadi_wall": peer_median / ours_median,
        "ratio_vs_casadi_cpu": peer_cpu / ours_median,
    });
    let ms = |v: &Value| v.as_f64().map_or(f64::NAN, |s| s * 1e3);
    println!(
        "nmpc RTI step N=50 (1 s): criterion median own {:?} ms, clarabel {:?} ms; self-timed wall median {:.3} ms, \
         p99 {:.3} ms; thread CPU median {:.3} ms, p99 {:.3} ms, max {:.3} ms; prepare median {:.3} ms, feedback \
         median {:.3} ms; {} steps ({} non-ok)",
        own_crit.map(|v| v * 1e3),
        clarabel_crit.map(|v| v * 1e3),
        ms(&timed["wall"]["median_s"]),
        ms(&timed["wall"]["p99_s"]),
        ms(&timed["thread_cpu"]["median_s"]),
        ms(&timed["thread_cpu"]["p99_s"]),
        ms(&timed["thread_cpu"]["max_s"]),
        ms(&timed["prepare"]["median_s"]),
        ms(&timed["feedback"]["median_s"]),
        timed["steps"],
        timed["non_ok_steps"]
    );
    println!(
        "nmpc: CasADi/IPOPT NMPC step (same NLP) median {:.2} ms wall, {:.2} ms CPU → {:.0}× / {:.0}× our median",
        peer_median * 1e3,
        peer_cpu * 1e3,
        peer_median / ours_median,
        peer_cpu / ours_median
    );
    let dir = root().join("target/criterion");
    std::fs::create_dir_all(&dir).expect("results dir");
    let out = dir.join("nmpc_rti.json");
    std::fs::write(&out, serde_json::to_string_pretty(&result).expect("json")).expect("write");
    println!("nmpc: results in {}", out.display());
}
