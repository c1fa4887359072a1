//! Solve the course swing-up (T = 5 s, N = 100, |u| ≤ 5) from the default guess a few times
//! and print the solver statistics: `cargo run --release -p acrobot_control --example swingup_solve [repeats]`.
//!
//! Knobs for experiments (environment variables): `HORIZON`, `INTERVALS`, `UMAX`, `WARM` (a saved
//! trajectory as the initial guess), `HESS=block|bfgs` (Hessian variant), `RED_BELOW`, `RHO`,
//! `TIGHT`, `PRS`, `QP=clarabel` (the QP solver), `MU0`, `TR0`, `QPTOL`, `CHEAP_BELOW` (the [`SqpSettings`] fields of those names), `NOSOC=1` and
//! `NOCHEAP=1` (no cost-only globalization phase).
//!
//! Built with `--features phase-timing` it also prints where the time of the solves went
//! (per SQP stage and phase, [`acrobot_control::ocp::timing`]), averaged over the repeats
//! after the first.
use acrobot_control::ocp::{solve, timing, HessianApprox, InitialGuess, QpSolver, SqpSettings, SwingUpProblem};

fn main() {
    let repeats: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(5);
    let mut problem = SwingUpProblem::default();
    let mut settings = SqpSettings { validate: false, ..SqpSettings::default() };
    match std::env::var("HESS").as_deref() {
        Ok("block") => settings.hessian = HessianApprox::ExactConvexified,
        Ok("bfgs") => settings.hessian = HessianApprox::BlockBfgs,
        _ => {}
    }
    if let Ok(v) = std::env::var("RED_BELOW") {
        settings.reduced_below_violation = v.parse().expect("RED_BELOW");
    }
    if let Ok(t) = std::env::var("HORIZON") {
        problem.horizon = t.parse().expect("HORIZON");
    }
    if let Ok(v) = std::env::var("RHO") {
        settings.terminal_weight = v.parse().expect("RHO");
    }
    if let Ok(v) = std::env::var("PRS") {
        settings.penalty_raise_step = v.parse().expect("PRS");
    }
    if let Ok(v) = std::env::var("UMAX") {
        problem.u_max = v.parse().expect("UMAX");
    }
    if let Ok(v) = std::env::var("INTERVALS") {
        problem.intervals = v.parse().expect("INTERVALS");
    }
    if let Ok(v) = std::env::var("TIGHT") {
        settings.tight_qp_below = v.parse().expect("TIGHT");
    }
    if std::env::var_os("NOSOC").is_some() {
        settings.second_order_correction = false;
    }
    if let Ok(v) = std::env::var("QPTOL") {
        settings.qp_tolerance = v.parse().expect("QPTOL");
    }
    if let Ok(v) = std::env::var("CHEAP_BELOW") {
        settings.cost_only_above_violation = v.parse().expect("CHEAP_BELOW");
    }
    if let Ok(v) = std::env::var("COARSE") {
        settings.coarse_intervals = v.parse().expect("COARSE");
    }
    if let Ok(v) = std::env::var("RTR") {
        settings.refine_trust_radius = v.parse().expect("RTR");
    }
    if std::env::var_os("NOCHEAP").is_some() {
        settings.cost_only_phase = false;
    }
    if std::env::var("QP").as_deref() == Ok("clarabel") {
        settings.qp_solver = QpSolver::Clarabel;
    }
    if let Ok(v) = std::env::var("MU0") {
        settings.penalty_init = v.parse().expect("MU0");
    }
    if let Ok(v) = std::env::var("TR0") {
        settings.initial_trust_radius = v.parse().expect("TR0");
    }
    let warm = std::env::var("WARM").ok().map(|path| {
        acrobot_control::trajectory::ReferenceTrajectory::load(std::path::Path::new(&path)).expect("WARM trajectory")
    });
    let guess = match &warm {
        Some(t) => InitialGuess::Trajectory(t),
        None => InitialGuess::LinearInterpolation,
    };
    let mut table = timing::PhaseTimes::default();
    let mut total = 0.0;
    let (mut walls, mut cpus) = (Vec::new(), Vec::new());
    for rep in 0..repeats {
        timing::take();
        let cpu0 = tests::bench::thread_cpu_s();
        let result = solve(&problem, &settings, &guess);
        cpus.push(tests::bench::thread_cpu_s() - cpu0);
        walls.push(result.as_ref().map_or(f64::NAN, |s| s.solve_time_s));
        let t = timing::take();
        if rep > 0 || repeats == 1 {
            for s in 0..timing::STAGES {
                for p in 0..timing::PHASES {
                    table.seconds[s][p] += t.seconds[s][p];
                    table.calls[s][p] += t.calls[s][p];
                }
            }
            total += result.as_ref().map_or(0.0, |s| s.solve_time_s);
        }
        match result {
            Ok(s) => println!(
                "{:?} cost {:.9} iterations {} qp_iterations {} (fallbacks {}) time {:.1} ms: {}",
                s.status,
                s.cost,
                s.iterations,
                s.qp_iterations,
                s.trajectory.solver["stats"]["qp_fallbacks"],
                s.solve_time_s * 1e3,
                s.message
            ),
            Err(e) => println!("error: {e}"),
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2] * 1e3, v[0] * 1e3)
    };
    let ((wm, wmin), (cm, cmin)) = (med(&mut walls), med(&mut cpus));
    println!("{repeats} solves: wall median {wm:.2} ms (min {wmin:.2}), thread CPU median {cm:.2} ms (min {cmin:.2})");
    if timing::ENABLED {
        print_table(&table, total, repeats.saturating_sub(1).max(1));
    }
}

/// Milliseconds per solve by stage and phase, and what no timer covered.
fn print_table(table: &timing::PhaseTimes, total: f64, solves: usize) {
    let per = 1e3 / solves as f64;
    println!("ms per solve (mean of {solves}; calls per solve in parentheses); whole solve {:.2} ms", total * per);
    println!(
        "{:>8} {:>14} {:>14} {:>14} {:>14} {:>14} {:>14} {:>8}",
        "stage", "setup", "jacobian", "hessian", "qp", "trial", "refine", "sum"
    );
    let mut timed = 0.0;
    for (s, name) in ["coarse", "fine", "direct"].iter().enumerate() {
        let row: f64 = table.seconds[s].iter().sum();
        timed += row;
        let cells: Vec<String> = (0..timing::PHASES)
            .map(|p| format!("{:.2} ({:.0})", table.seconds[s][p] * per, table.calls[s][p] as f64 / solves as f64))
            .collect();
        println!(
            "{name:>8} {:>14} {:>14} {:>14} {:>14} {:>14} {:>14} {:>8.2}",
            cells[0],
            cells[1],
            cells[2],
            cells[3],
            cells[4],
            cells[5],
            row * per
        );
    }
    println!("untimed (assembly, termination tests, multiplier maps, stats): {:.2} ms", (total - timed) * per);
}
