//! Solve the course swing-up (T = 5 s, N = 100, |u| ≤ 5) from the default guess a few times
//! and print the solver statistics: `cargo run --release -p acrobot_control --example swingup_solve [repeats]`.
//!
//! Knobs for experiments (environment variables): `HORIZON`, `INTERVALS`, `WARM` (a saved
//! trajectory as the initial guess), `HESS=block|bfgs` (Hessian variant), `RED_BELOW`, `RHO`,
//! `TIGHT`, `PRS`, `QP=clarabel` (the QP solver), `MU0`, `TR0`, `QPTOL`, `CHEAP_BELOW` (the [`SqpSettings`] fields of those names), `NOSOC=1` and
//! `NOCHEAP=1` (no cost-only globalization phase).
use acrobot_control::ocp::{solve, HessianApprox, InitialGuess, QpSolver, SqpSettings, SwingUpProblem};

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
    for _ in 0..repeats {
        match solve(&problem, &settings, &guess) {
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
}
