//! The project's Riccati interior-point QP solver (`acrobot_control::ocp::riccati_qp`) against
//! Clarabel (tolerance 1e-12) on the same QPs: random OCP-structured QPs (plain and elastic)
//! and the QPs of the actual T = 5 swing-up SQP iterations. On the plain QPs primal steps and
//! equality multipliers must agree to 1e-8 (relative to 1 + their ∞-norm). On the elastic ones
//! (solved by the interior point, then polished to the exact solution of the identified active
//! set) the multipliers, the optimal value and the row values p − n of the rows without x_N
//! must agree to 1e-8, and the stage steps w_0..w_{N−1} to 1e-8 — except where Clarabel's own
//! solution at tolerance 1e-8 is more than 1e-6 from its 1e-12 one (a near-flat direction: the
//! minimizer is numerically not unique; captured QP 1, where Clarabel moves 1.7e-4), where
//! the steps are held to 1e-6. x_N is not compared in elastic QPs (no curvature, it can sit
//! anywhere between the last dynamics row and the terminal row). Bad data and settings give
//! errors naming the field.

use acrobot_control::ocp::riccati_qp::{OcpQp, RiccatiQp, RiccatiQpError, RiccatiQpSettings, RiccatiQpStatus};
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{Matrix4, SMatrix};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// (d, y, p, n).
type QpSolution = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

/// Clarabel's solution (d, y, p, n) of the same QP, solved tightly.
/// (Tolerance 1e-12; 1e-10 where Clarabel does not reach 1e-12, as on one captured QP of the
/// polished SQP's sequence.)
fn clarabel_solution(qp: &OcpQp) -> Option<QpSolution> {
    clarabel_at(qp, 1e-12).or_else(|| {
        eprintln!("  (Clarabel did not reach 1e-12: reference at 1e-10)");
        clarabel_at(qp, 1e-10)
    })
}

/// Clarabel's solution at gap and feasibility tolerance `tol`.
fn clarabel_at(qp: &OcpQp, tol: f64) -> Option<QpSolution> {
    let f = qp.to_clarabel();
    let settings = DefaultSettings::<f64> {
        verbose: false,
        presolve_enable: false,
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol,
        max_iter: 400,
        ..DefaultSettings::default()
    };
    let cones = vec![SupportedConeT::ZeroConeT(f.equalities), SupportedConeT::NonnegativeConeT(f.inequalities)];
    let mut s = DefaultSolver::new(&f.p, &f.q, &f.a, &f.b, &cones, settings).ok()?;
    s.solve();
    if !matches!(s.solution.status, SolverStatus::Solved) {
        return None;
    }
    let (nv, m) = (5 * qp.intervals + 4, 4 * qp.intervals + 8);
    let x = &s.solution.x;
    let (p, n) = if qp.penalty.is_some() { (x[nv..nv + m].to_vec(), x[nv + m..].to_vec()) } else { (vec![], vec![]) };
    Some((x[..nv].to_vec(), s.solution.z[..m].to_vec(), p, n))
}

fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = 1.0 + b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// Solve with ours and Clarabel (tolerance 1e-12); returns (‖Δd‖, ‖Δy‖) relative (elastic QPs checked here), our
/// iterations and the tightest of our tolerances 1e-11, 1e-10, 1e-9, 1e-8 that our solver
/// reached (the elastic QPs with many active elastic pairs stall below ≈ 1e-8 in double
/// precision), or None if Clarabel did not solve it.
fn compare(qp: &OcpQp) -> Option<(f64, f64, u32, f64)> {
    let (d, y, p, n) = clarabel_solution(qp)?;
    let mut ours = RiccatiQp::new(qp.intervals);
    for tolerance in [1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6] {
        let settings = RiccatiQpSettings { tolerance, max_iterations: 300, ..RiccatiQpSettings::default() };
        if ours.solve(qp, &settings) == RiccatiQpStatus::Solved {
            if std::env::var_os("RQP_WHERE").is_some() {
                let i = (0..d.len()).max_by(|&a, &b| (ours.d[a] - d[a]).abs().total_cmp(&(ours.d[b] - d[b]).abs()));
                let i = i.unwrap_or(0);
                eprintln!("  largest d difference at {i} of {}: {} vs {}", d.len(), ours.d[i], d[i]);
            }
            // x_N carries no curvature in the SQP's QPs: in an elastic QP it can sit anywhere on
            // a flat segment between the last dynamics row and the terminal row, so there the
            // stage part w_0..w_{N−1} and the optimal value are compared, not x_N.
            let nw = if qp.penalty.is_some() { 5 * qp.intervals } else { d.len() };
            let (ov, cv) = (qp.objective(&ours.d, &ours.p, &ours.nn), qp.objective(&d, &p, &n));
            let dobj = (ov - cv).abs() / (1.0 + cv.abs());
            let (dd, dy) = (rel_diff(&ours.d[..nw], &d[..nw]), rel_diff(&ours.y, &y));
            if qp.penalty.is_some() {
                // How far Clarabel's own solution at tolerance 1e-8 is from the reference: where
                // it moves by more than 1e-6 the QP has a near-flat direction (its minimizer is
                // numerically not unique) and d is held only to 1e-6 there; what is unique —
                // the multipliers, the optimal value and the row values C d − b = p − n of the rows without x_N — to
                // 1e-8 on every elastic QP.
                let (d8, y8) = clarabel_at(qp, 1e-8)
                    .map_or((f64::NAN, f64::NAN), |(d8, y8, _, _)| (rel_diff(&d8[..nw], &d[..nw]), rel_diff(&y8, &y)));
                let ours_r: Vec<f64> = ours.p.iter().zip(&ours.nn).map(|(a, b)| a - b).collect();
                let theirs_r: Vec<f64> = p.iter().zip(&n).map(|(a, b)| a - b).collect();
                // (Rows without x_N: the last dynamics and the terminal rows move with x_N.)
                let nr = 4 * qp.intervals;
                let dr = rel_diff(&ours_r[..nr], &theirs_r[..nr]);
                eprintln!(
                    "  elastic QP: objective {dobj:.2e}, d {dd:.2e}, y {dy:.2e}, p − n {dr:.2e} at tolerance \
                     {tolerance:.0e}, polished {} (Clarabel 1e-8 vs reference: d {d8:.2e}, y {y8:.2e})",
                    ours.polished
                );
                let d_bound = if d8 > 1e-6 { 1e-6 } else { 1e-8 };
                assert!(
                    dobj <= 1e-8 && dy <= 1e-8 && dr <= 1e-8 && dd <= d_bound,
                    "elastic QP: objective {dobj:.2e}, d {dd:.2e} (bound {d_bound:.0e}), y {dy:.2e}, p − n {dr:.2e}"
                );
                return Some((dd, dy, ours.iterations, tolerance));
            }
            return Some((dd, dy, ours.iterations, tolerance));
        }
    }
    panic!(
        "ours did not reach tolerance 1e-6 ({:?}, N = {}, elastic {}) where Clarabel solved it",
        ours.status,
        qp.intervals,
        qp.penalty.is_some()
    );
}

/// A random OCP-structured QP with a known feasible point strictly inside the box (so the
/// plain QP is feasible too): convex stage Hessians, A near the identity.
fn random_qp(rng: &mut Pcg64, n: usize, elastic: bool) -> OcpQp {
    let mut qp = OcpQp::zeros(n);
    let (nv, _m) = (5 * n + 4, 4 * n + 8);
    for k in 0..n {
        let l = SMatrix::<f64, 5, 5>::from_fn(|_, _| rng.gen_range(-1.0..1.0));
        let mut h = l * l.transpose() * rng.gen_range(0.0..1.0);
        h[(4, 4)] += 0.05;
        qp.hess[k] = h;
        qp.jac[k] = SMatrix::<f64, 4, 5>::from_fn(|i, j| {
            let e = if i == j { 1.0 } else { 0.0 };
            e + 0.1 * rng.gen_range(-1.0..1.0)
        });
    }
    qp.hess_terminal = Matrix4::from_diagonal_element(rng.gen_range(0.0..0.1));
    for i in 0..nv {
        qp.grad[i] = rng.gen_range(-1.0..1.0);
        let w = rng.gen_range(0.2..2.0);
        let c = rng.gen_range(-0.5..0.5) * w;
        qp.lower[i] = c - w;
        qp.upper[i] = c + w;
    }
    // A feasible point inside the box defines the right-hand side.
    let dstar: Vec<f64> =
        (0..nv).map(|i| qp.lower[i] + rng.gen_range(0.2..0.8) * (qp.upper[i] - qp.lower[i])).collect();
    for i in 0..4 {
        qp.rhs[i] = dstar[i];
        qp.rhs[4 + 4 * n + i] = dstar[5 * n + i];
    }
    for k in 0..n {
        let w = SMatrix::<f64, 5, 1>::from_column_slice(&dstar[5 * k..5 * k + 5]);
        let gw = qp.jac[k] * w;
        for i in 0..4 {
            qp.rhs[4 + 4 * k + i] = gw[i] - dstar[5 * (k + 1) + i];
        }
    }
    if elastic {
        // Perturb the rows so the elastic variables are needed, with a moderate penalty.
        for v in qp.rhs.iter_mut() {
            *v += rng.gen_range(-1.0..1.0);
        }
        qp.penalty = Some(rng.gen_range(0.5..5.0));
    }
    qp
}

#[test]
fn random_ocp_qps_match_clarabel() {
    let mut rng = Pcg64::seed_from_u64(13);
    let mut worst = (0.0f64, 0.0f64);
    let mut compared = 0;
    // (worst.0: elastic, worst.1: plain)
    for case in 0..40 {
        // (N ≥ 4: with fewer inputs than terminal rows the plain QP's rows are dependent.)
        let n = [4, 5, 20, 100][case % 4];
        let elastic = case % 3 != 0;
        let qp = random_qp(&mut rng, n, elastic);
        qp.validate().expect("valid data");
        let Some((dd, dy, its, tol)) = compare(&qp) else { continue };
        compared += 1;
        let bound = 1e-8;
        // (Elastic QPs are checked inside `compare`.)
        assert!(
            elastic || (dd <= bound && dy <= bound),
            "case {case} (N = {n}, elastic {elastic}): d {dd:.2e}, y {dy:.2e}, {its} its, tolerance {tol:.0e}"
        );
        if elastic {
            worst.0 = worst.0.max(dd.max(dy));
        } else {
            worst.1 = worst.1.max(dd.max(dy));
        }
    }
    assert!(compared >= 36, "Clarabel solved only {compared} of 40");
    eprintln!("{compared} random QPs: worst elastic difference {:.2e}, worst plain {:.2e}", worst.0, worst.1);
}

#[test]
fn bad_data_and_settings_name_the_field() {
    let mut qp = OcpQp::zeros(3);
    qp.grad[2] = f64::NAN;
    assert!(matches!(qp.validate(), Err(RiccatiQpError::InvalidData { field: "grad", .. })));
    let mut qp = OcpQp::zeros(3);
    qp.lower[4] = 2.0;
    assert!(matches!(qp.validate(), Err(RiccatiQpError::InvalidData { field: "lower", .. })));
    let mut qp = OcpQp::zeros(3);
    qp.rhs.pop();
    assert!(matches!(qp.validate(), Err(RiccatiQpError::InvalidData { field: "rhs", .. })));
    let qp = OcpQp { penalty: Some(-1.0), ..OcpQp::zeros(3) };
    assert!(matches!(qp.validate(), Err(RiccatiQpError::InvalidData { field: "penalty", .. })));
    let s = RiccatiQpSettings { tolerance: 0.0, ..RiccatiQpSettings::default() };
    assert!(matches!(s.validate(), Err(RiccatiQpError::InvalidSettings { field: "tolerance", .. })));
    let s = RiccatiQpSettings { max_iterations: 0, ..RiccatiQpSettings::default() };
    assert!(matches!(s.validate(), Err(RiccatiQpError::InvalidSettings { field: "max_iterations", .. })));
}

#[test]
fn infeasible_plain_qp_ends_with_a_typed_status_and_finite_values() {
    // x_0 = 5 is outside the box |x_0| ≤ 1: no feasible point.
    let mut qp = OcpQp::zeros(4);
    for k in 0..4 {
        qp.hess[k] = SMatrix::<f64, 5, 5>::identity();
        qp.jac[k] = SMatrix::<f64, 4, 5>::from_fn(|i, j| if i == j { 1.0 } else { 0.0 });
    }
    qp.rhs[0] = 5.0;
    let mut s = RiccatiQp::new(4);
    let settings = RiccatiQpSettings { max_iterations: 60, ..RiccatiQpSettings::default() };
    let status = s.solve(&qp, &settings);
    assert_ne!(status, RiccatiQpStatus::Solved);
    assert!(s.d.iter().chain(s.y.iter()).all(|v| v.is_finite()) || status == RiccatiQpStatus::NumericalError);
    // The elastic version of the same QP is feasible and solves, with p − n absorbing the gap.
    let el = OcpQp { penalty: Some(10.0), ..qp };
    assert_eq!(s.solve(&el, &settings), RiccatiQpStatus::Solved);
    // (B = 0 here: the elastic solution is not unique, its optimal value is.)
    let (d, _, p, n) = clarabel_solution(&el).expect("Clarabel solves the elastic QP");
    let (ours, theirs) = (el.objective(&s.d, &s.p, &s.nn), el.objective(&d, &p, &n));
    assert!((ours - theirs).abs() < 1e-7 * (1.0 + theirs.abs()), "objective {ours} vs Clarabel {theirs}");
}

/// Plain QPs Clarabel reports primal infeasible (random QPs with perturbed rows, no elastic
/// variables) end `Stalled` after about `STALL_ITERATIONS`, well before the cap of 200.
#[test]
fn infeasible_plain_qps_end_stalled_before_the_cap() {
    use acrobot_control::ocp::riccati_qp::STALL_ITERATIONS;
    let mut rng = Pcg64::seed_from_u64(29);
    let mut infeasible = 0;
    for case in 0..12 {
        let n = [5, 20, 100][case % 3];
        let qp = OcpQp { penalty: None, ..random_qp(&mut rng, n, true) };
        let f = qp.to_clarabel();
        let cones = vec![SupportedConeT::ZeroConeT(f.equalities), SupportedConeT::NonnegativeConeT(f.inequalities)];
        let cs = DefaultSettings::<f64> { verbose: false, ..DefaultSettings::default() };
        let mut c = DefaultSolver::new(&f.p, &f.q, &f.a, &f.b, &cones, cs).expect("Clarabel setup");
        c.solve();
        if !matches!(c.solution.status, SolverStatus::PrimalInfeasible) {
            continue;
        }
        infeasible += 1;
        let mut s = RiccatiQp::new(n);
        let settings = RiccatiQpSettings { max_iterations: 200, ..RiccatiQpSettings::default() };
        let st = s.solve(&qp, &settings);
        eprintln!("case {case} (N = {n}): Clarabel primal infeasible; ours {st:?} after {} iterations", s.iterations);
        assert_eq!(st, RiccatiQpStatus::Stalled, "case {case}");
        assert!(s.iterations < 4 * STALL_ITERATIONS, "case {case}: {} iterations", s.iterations);
    }
    assert!(infeasible >= 6, "only {infeasible} of 12 random perturbed QPs infeasible");
}

/// Every QP of the actual T = 5, N = 100 swing-up SQP (coarse N = 20 stage and the N = 100
/// refinement, plain and elastic, second-order corrections included), captured from the
/// iterations and solved again by both solvers.
#[test]
fn captured_swingup_qps_match_clarabel() {
    use acrobot_control::ocp::sqp::capture_qps;
    use acrobot_control::ocp::{self, InitialGuess, OcpStatus, QpSolver, SqpSettings, SwingUpProblem};
    let problem = SwingUpProblem::default();
    // QpSolver::Riccati: the Riccati solver sees (and the capture records) the elastic QPs too.
    let settings = SqpSettings { qp_solver: QpSolver::Riccati, validate: false, ..SqpSettings::default() };
    let (sol, qps) = capture_qps(|| ocp::solve(&problem, &settings, &InitialGuess::LinearInterpolation));
    let sol = sol.expect("valid");
    assert_eq!(sol.status, OcpStatus::Solved, "{}", sol.message);
    assert!(qps.len() >= sol.iterations, "{} QPs for {} iterations", qps.len(), sol.iterations);
    let (mut elastic, mut plain, mut worst, mut unsolved) = (0, 0, (0.0f64, 0.0f64), 0);
    for (i, qp) in qps.iter().enumerate() {
        let Some((dd, dy, its, tol)) = compare(qp) else {
            // Clarabel reaches neither 1e-12 nor 1e-10 on one plain QP of the (polished) SQP's
            // sequence, and ours does not solve it either (an infeasible plain QP: the SQP then
            // solves the elastic one). At most one, plain, and ours must not claim Solved.
            unsolved += 1;
            let set = RiccatiQpSettings { tolerance: 1e-6, max_iterations: 300, ..RiccatiQpSettings::default() };
            let st = RiccatiQp::new(qp.intervals).solve(qp, &set);
            eprintln!("QP {i}: Clarabel did not solve it (plain {}); ours {st:?}", qp.penalty.is_none());
            let ok = unsolved <= 1 && qp.penalty.is_none() && st != RiccatiQpStatus::Solved;
            assert!(ok, "Clarabel did not solve captured QP {i}");
            continue;
        };
        eprintln!("QP {i}: d {dd:.2e}, y {dy:.2e}, {its} its at tolerance {tol:.0e}");
        let bound = 1e-8;
        assert!(
            qp.penalty.is_some() || (dd <= bound && dy <= bound),
            "QP {i} (N = {}, elastic {}): d {dd:.2e}, y {dy:.2e} ({its} its, tolerance {tol:.0e})",
            qp.intervals,
            qp.penalty.is_some()
        );
        if qp.penalty.is_some() {
            worst = (worst.0.max(dd.max(dy)), worst.1);
        } else {
            worst = (worst.0, worst.1.max(dd.max(dy)));
        }
        if qp.penalty.is_some() {
            elastic += 1;
        } else {
            plain += 1;
        }
    }
    assert!(elastic > 0 && plain > 0, "{elastic} elastic, {plain} plain QPs");
    eprintln!(
        "{} captured QPs ({elastic} elastic, {plain} plain, {unsolved} unsolved by Clarabel): worst elastic \
         difference {:.2e}, worst plain {:.2e}",
        qps.len(),
        worst.0,
        worst.1
    );
}

/// The SQP solves its elastic QPs to its `qp_tolerance` (1e-6) **without** the polish
/// (`RiccatiQpSettings::polish = false`), as the Clarabel path solves them to 1e-6: on every
/// elastic QP of the T = 5 swing-up, our unpolished point at 1e-6 must be as close to the exact
/// solution (Clarabel at 1e-12) as Clarabel's own 1e-6 solution is — within 10× in the stage
/// steps (the near-flat directions of these QPs, see the module docs, make both move), multipliers
/// and optimal value, or within 1e-6 outright. The same QPs polished are held to 1e-8 by
/// `captured_swingup_qps_match_clarabel`.
#[test]
fn captured_elastic_qps_at_the_sqp_tolerance_match_clarabel_at_it() {
    use acrobot_control::ocp::sqp::capture_qps;
    use acrobot_control::ocp::{self, InitialGuess, OcpStatus, QpSolver, SqpSettings, SwingUpProblem};
    let problem = SwingUpProblem::default();
    let settings = SqpSettings { qp_solver: QpSolver::Riccati, validate: false, ..SqpSettings::default() };
    let (sol, qps) = capture_qps(|| ocp::solve(&problem, &settings, &InitialGuess::LinearInterpolation));
    assert_eq!(sol.expect("valid").status, OcpStatus::Solved);
    let sqp_qp = RiccatiQpSettings { tolerance: settings.qp_tolerance, polish: false, ..RiccatiQpSettings::default() };
    let mut checked = 0;
    for (i, qp) in qps.iter().enumerate().filter(|(_, qp)| qp.penalty.is_some()) {
        let (Some((d, y, p, n)), Some((d6, y6, p6, n6))) =
            (clarabel_solution(qp), clarabel_at(qp, settings.qp_tolerance))
        else {
            panic!("Clarabel did not solve elastic QP {i}");
        };
        let mut ours = RiccatiQp::new(qp.intervals);
        assert_eq!(ours.solve(qp, &sqp_qp), RiccatiQpStatus::Solved, "elastic QP {i}");
        assert!(!ours.polished);
        let nw = 5 * qp.intervals;
        let obj = |dd: &[f64], pp: &[f64], nn: &[f64]| qp.objective(dd, pp, nn);
        let ref_obj = obj(&d, &p, &n);
        let gap = |o: f64| (o - ref_obj).abs() / (1.0 + ref_obj.abs());
        let ours_err = [rel_diff(&ours.d[..nw], &d[..nw]), rel_diff(&ours.y, &y), gap(obj(&ours.d, &ours.p, &ours.nn))];
        let theirs_err = [rel_diff(&d6[..nw], &d[..nw]), rel_diff(&y6, &y), gap(obj(&d6, &p6, &n6))];
        eprintln!(
            "elastic QP {i} at 1e-6: ours (d, y, objective) {:.2e} {:.2e} {:.2e}, Clarabel {:.2e} {:.2e} {:.2e}",
            ours_err[0], ours_err[1], ours_err[2], theirs_err[0], theirs_err[1], theirs_err[2]
        );
        for (what, (o, t)) in ["d", "y", "objective"].iter().zip(ours_err.iter().zip(&theirs_err)) {
            assert!(*o <= (10.0 * t).max(1e-6), "elastic QP {i}: {what} {o:.2e} from the reference, Clarabel {t:.2e}");
        }
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} elastic QPs");
}
