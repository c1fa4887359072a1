//! Swing-up OCP (issue 3) against CasADi + IPOPT on the same transcription
//! (peers/ocp_casadi.py), plus failure statuses and typed errors.

use std::time::{Duration, Instant};

use acrobot_control::ocp::{self, InitialGuess, OcpError, OcpStatus, QpSolver, SqpSettings, SwingUpProblem};
use tests::peer::run_peer;

fn check_against_casadi(horizon: f64) {
    let problem = SwingUpProblem { horizon, intervals: 100, ..SwingUpProblem::default() };
    let settings = SqpSettings::default();
    let sol = ocp::solve(&problem, &settings, &InitialGuess::LinearInterpolation).expect("valid problem");
    let peer = run_peer(
        "ocp_casadi.py",
        &[
            "--horizon".into(),
            horizon.to_string(),
            "--intervals".into(),
            "100".into(),
            "--substeps".into(),
            settings.substeps.to_string(),
        ],
        None,
    );
    let casadi_cost = peer["cost"].as_f64().expect("peer cost");
    assert!(peer["success"].as_bool().unwrap_or(false), "IPOPT did not solve T = {horizon}: {}", peer["status"]);
    assert_eq!(sol.status, OcpStatus::Solved, "T = {horizon}: {}", sol.message);
    assert!(sol.max_abs_u <= problem.u_max + 1e-6, "max |u| = {}", sol.max_abs_u);
    let term = sol.terminal_error();
    assert!(term <= 1e-3, "re-simulated terminal error {term} (RK45 rtol 1e-10)");
    assert!(sol.cost <= casadi_cost * 1.005, "cost {} vs casadi {}", sol.cost, casadi_cost);
    // The file format round-trips.
    let tr = &sol.trajectory;
    tr.validate().expect("valid trajectory");
    assert_eq!(tr.t.len(), 101);
    assert_eq!(tr.u.len(), 100);
    eprintln!(
        "T = {horizon}: cost {} (casadi {casadi_cost}), terminal error {term:.2e} (casadi {}), {} iterations, {:.3} s",
        sol.cost, peer["terminal_error"], sol.iterations, sol.solve_time_s
    );
}

#[test]
fn t5_matches_or_beats_casadi_ipopt() {
    check_against_casadi(5.0);
}

#[test]
fn t6_matches_or_beats_casadi_ipopt() {
    check_against_casadi(6.0);
}

#[test]
fn t3_is_reported_infeasible_in_bounded_time() {
    let problem = SwingUpProblem { horizon: 3.0, ..SwingUpProblem::default() };
    let settings = SqpSettings { max_duration: Duration::from_secs(10), ..SqpSettings::default() };
    let start = Instant::now();
    let sol = ocp::solve(&problem, &settings, &InitialGuess::LinearInterpolation).expect("valid problem");
    let wall = start.elapsed();
    let infeasible_type = sol.status == OcpStatus::Infeasible
        || (sol.status == OcpStatus::MaxIterations && sol.constraint_violation > 1e-3)
        || (sol.status == OcpStatus::MaxTime && sol.constraint_violation > 1e-3);
    assert!(infeasible_type, "T = 3 gave {:?}: {}", sol.status, sol.message);
    assert!(sol.constraint_violation > 1e-3, "violation {}", sol.constraint_violation);
    assert!(sol.message.contains("infeasible") || sol.message.contains("violation"), "message: {}", sol.message);
    // The cap plus the RK45 validation replay; generous bound (not a speed assertion).
    assert!(wall < settings.max_duration + Duration::from_secs(5), "took {wall:?}");
}

#[test]
fn bad_inputs_give_typed_errors() {
    let s = SqpSettings::default();
    let g = InitialGuess::LinearInterpolation;
    let nan_x0 = SwingUpProblem { x0: [f64::NAN, 0.0, 0.0, 0.0], ..SwingUpProblem::default() };
    assert!(matches!(ocp::solve(&nan_x0, &s, &g), Err(OcpError::NonFinite { .. })));
    let bad_t = SwingUpProblem { horizon: -1.0, ..SwingUpProblem::default() };
    assert!(matches!(ocp::solve(&bad_t, &s, &g), Err(OcpError::InvalidProblem(_))));
    let bad_u = SwingUpProblem { u_max: f64::INFINITY, ..SwingUpProblem::default() };
    assert!(matches!(ocp::solve(&bad_u, &s, &g), Err(OcpError::InvalidProblem(_))));
    let one_interval = SwingUpProblem { intervals: 1, ..SwingUpProblem::default() };
    assert!(matches!(ocp::solve(&one_interval, &s, &g), Err(OcpError::InvalidProblem(_))));
    assert!(matches!(
        ocp::state_from_slice("x0", &[0.0, 1.0, 2.0]),
        Err(OcpError::SizeMismatch { expected: 4, found: 3, .. })
    ));
    let pb = SwingUpProblem::default();
    let inconsistent = SqpSettings { penalty_max: 1.0, penalty_init: 10.0, ..SqpSettings::default() };
    assert!(matches!(ocp::solve(&pb, &inconsistent, &g), Err(OcpError::InvalidSettings(_))));
    let no_time = SqpSettings { max_duration: Duration::ZERO, ..SqpSettings::default() };
    assert!(matches!(ocp::solve(&pb, &no_time, &g), Err(OcpError::InvalidSettings(_))));
    let xs = vec![[0.0; 4]; 50];
    let us = vec![0.0; 100];
    let short = InitialGuess::Explicit { x: &xs, u: &us };
    assert!(matches!(ocp::solve(&pb, &s, &short), Err(OcpError::SizeMismatch { .. })));
    let xs = vec![[0.0; 4]; 101];
    let mut us = vec![0.0; 100];
    us[7] = f64::NAN;
    let nan_guess = InitialGuess::Explicit { x: &xs, u: &us };
    assert!(matches!(ocp::solve(&pb, &s, &nan_guess), Err(OcpError::InvalidGuess(_))));
}

#[test]
fn just_below_the_shortest_horizon_both_solvers_report_infeasible() {
    // `acrobot swingup --min-horizon` brackets T_min in (4.5625, 4.578] s; at T = 4.5 IPOPT's own
    // infeasibility detection must agree with our Infeasible status.
    let problem = SwingUpProblem { horizon: 4.5, ..SwingUpProblem::default() };
    let settings = SqpSettings { max_duration: Duration::from_secs(10), ..SqpSettings::default() };
    let sol = ocp::solve(&problem, &settings, &InitialGuess::LinearInterpolation).expect("valid problem");
    let infeasible_type = matches!(sol.status, OcpStatus::Infeasible | OcpStatus::MaxIterations | OcpStatus::MaxTime);
    assert!(infeasible_type && sol.constraint_violation > 1e-3, "T = 4.5 gave {:?}: {}", sol.status, sol.message);
    let peer = run_peer("ocp_casadi.py", &["--horizon".into(), "4.5".into()], None);
    assert_eq!(peer["status"].as_str(), Some("Infeasible_Problem_Detected"), "IPOPT at T = 4.5: {}", peer["status"]);
    assert!(!peer["success"].as_bool().unwrap_or(true));
}

/// The coarse-grid stage (N = 20, then refined to 100) reaches the same local solution as the
/// direct solve on N = 100; where the coarse problem is infeasible (T = 4.8 with 0.24 s input
/// holds) the fine grid is solved directly and the result says so.
#[test]
fn coarse_grid_refinement_matches_the_direct_solve_and_falls_back() {
    let direct = SqpSettings { coarse_intervals: 0, validate: false, ..SqpSettings::default() };
    let refined = SqpSettings { validate: false, ..SqpSettings::default() };
    for horizon in [5.0, 6.0] {
        let problem = SwingUpProblem { horizon, ..SwingUpProblem::default() };
        let a = ocp::solve(&problem, &direct, &InitialGuess::LinearInterpolation).expect("valid");
        let b = ocp::solve(&problem, &refined, &InitialGuess::LinearInterpolation).expect("valid");
        assert_eq!((a.status, b.status), (OcpStatus::Solved, OcpStatus::Solved), "{} / {}", a.message, b.message);
        assert!(
            b.trajectory.solver["stats"]["coarse"]["intervals"] == 20,
            "T = {horizon}: no refinement: {}",
            b.trajectory.solver["stats"]
        );
        assert!((a.cost - b.cost).abs() <= 1e-8 * a.cost, "T = {horizon}: direct {} vs refined {}", a.cost, b.cost);
    }
    let problem = SwingUpProblem { horizon: 4.8, ..SwingUpProblem::default() };
    let b = ocp::solve(&problem, &refined, &InitialGuess::LinearInterpolation).expect("valid");
    assert_eq!(b.status, OcpStatus::Solved, "{}", b.message);
    assert!(b.message.contains("on the fine grid directly"), "{}", b.message);
    assert!(b.trajectory.solver["stats"]["coarse"].is_string(), "{}", b.trajectory.solver["stats"]);
}

/// Issue 13: the full T = 5 solve with each QP solver choice (Riccati for the plain QPs, the
/// default; Riccati for all QPs; Clarabel) reaches IPOPT's cost to 1e-6 relative, the two agree with each
/// other and with the shipped `trajectories/swingup_T5_N100.json` to 1e-6, and neither needed
/// the Clarabel fallback of the Riccati path.
#[test]
fn t5_cost_with_either_qp_solver_matches_casadi_and_the_shipped_file() {
    let problem = SwingUpProblem::default();
    let peer = run_peer("ocp_casadi.py", &["--horizon".into(), "5".into(), "--intervals".into(), "100".into()], None);
    assert!(peer["success"].as_bool().unwrap_or(false), "IPOPT: {}", peer["status"]);
    let casadi = peer["cost"].as_f64().expect("peer cost");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("root").to_path_buf();
    let shipped =
        acrobot_control::trajectory::ReferenceTrajectory::load(&root.join("trajectories/swingup_T5_N100.json"))
            .expect("shipped trajectory");
    let shipped_cost = shipped.solver["stats"]["cost"].as_f64().expect("shipped cost");
    let mut costs = Vec::new();
    for qp_solver in [QpSolver::RiccatiPlain, QpSolver::Riccati, QpSolver::Clarabel] {
        let settings = SqpSettings { qp_solver, ..SqpSettings::default() };
        let sol = ocp::solve(&problem, &settings, &InitialGuess::LinearInterpolation).expect("valid");
        assert_eq!(sol.status, OcpStatus::Solved, "{qp_solver:?}: {}", sol.message);
        assert_eq!(sol.trajectory.solver["stats"]["qp_fallbacks"], 0, "{qp_solver:?}");
        for (what, reference) in [("casadi", casadi), ("shipped file", shipped_cost)] {
            let rel = (sol.cost - reference).abs() / reference;
            assert!(rel <= 1e-6, "{qp_solver:?}: cost {} vs {what} {reference} (rel {rel:.2e})", sol.cost);
        }
        assert!(sol.terminal_error() <= 1e-3, "{qp_solver:?}: terminal error {}", sol.terminal_error());
        eprintln!(
            "{qp_solver:?}: cost {} (casadi {casadi}, shipped {shipped_cost}), {} SQP / {} QP iterations",
            sol.cost, sol.iterations, sol.qp_iterations
        );
        costs.push(sol.cost);
    }
    for c in &costs[..2] {
        assert!((c - costs[2]).abs() <= 1e-6 * costs[2], "riccati {c} vs clarabel {}", costs[2]);
    }
}

/// QP solves that cannot succeed (one interior-point iteration allowed) end the SQP with a
/// typed status and finite numbers: the Riccati path hands each failed elastic QP to Clarabel
/// (counted), which fails too, so the run reports NumericalError instead of panicking.
#[test]
fn failing_qp_solves_give_a_typed_status_not_a_panic() {
    let problem = SwingUpProblem { intervals: 40, ..SwingUpProblem::default() };
    let settings =
        SqpSettings { qp_max_iterations: 1, validate: false, qp_solver: QpSolver::Riccati, ..SqpSettings::default() };
    let sol = ocp::solve(&problem, &settings, &InitialGuess::LinearInterpolation).expect("valid");
    assert_eq!(sol.status, OcpStatus::NumericalError, "{}", sol.message);
    assert!(sol.message.contains("QP subproblem"), "{}", sol.message);
    assert!(
        sol.trajectory.solver["stats"]["qp_fallbacks"].as_u64().unwrap_or(0) >= 1,
        "{}",
        sol.trajectory.solver["stats"]
    );
    assert!(sol.cost.is_finite() && sol.constraint_violation.is_finite());
    assert!(sol.trajectory.u.iter().all(|u| u.is_finite()));
    let bad = SqpSettings { qp_tolerance: 0.5, ..SqpSettings::default() };
    let e = ocp::solve(&problem, &bad, &InitialGuess::LinearInterpolation).unwrap_err();
    assert!(matches!(&e, OcpError::InvalidSettings(m) if m.contains("qp_tolerance")), "{e}");
}

/// A cold solve reuses the memory of earlier solves on the same thread (the SQP's workspace
/// pool, `acrobot_control::ocp::sqp`), never their data: the T = 5 solve run first in a fresh
/// thread (fresh buffers), then again after solves of other sizes (recycled buffers, the pool
/// holding several sizes), gives bit-identical iterates, cost and trajectory.
#[test]
fn repeated_cold_solves_are_bit_identical() {
    /// Cost, iteration counts and every state and input, as bits.
    fn fingerprint(sol: &ocp::OcpSolution) -> (u64, usize, usize, Vec<u64>) {
        let tr = &sol.trajectory;
        let bits = tr.x.iter().flatten().chain(tr.u.iter()).map(|v| v.to_bits()).collect();
        (sol.cost.to_bits(), sol.iterations, sol.qp_iterations, bits)
    }
    let settings = SqpSettings { validate: false, ..SqpSettings::default() };
    let t5 = SwingUpProblem::default();
    let fresh = std::thread::spawn({
        let (t5, settings) = (t5.clone(), settings.clone());
        move || fingerprint(&ocp::solve(&t5, &settings, &InitialGuess::LinearInterpolation).expect("valid"))
    })
    .join()
    .expect("fresh-thread solve");
    for (horizon, intervals) in [(5.0, 100), (6.0, 60), (5.5, 80), (6.0, 100)] {
        let other = SwingUpProblem { horizon, intervals, ..SwingUpProblem::default() };
        let sol = ocp::solve(&other, &settings, &InitialGuess::LinearInterpolation).expect("valid");
        assert_eq!(sol.status, OcpStatus::Solved, "T = {horizon}, N = {intervals}: {}", sol.message);
        let again = ocp::solve(&t5, &settings, &InitialGuess::LinearInterpolation).expect("valid");
        assert_eq!(again.status, OcpStatus::Solved);
        assert!(
            fingerprint(&again) == fresh,
            "T = 5 after T = {horizon}, N = {intervals} differs from the fresh solve"
        );
    }
}
