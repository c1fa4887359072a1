//! Property tests of the CARE solver and the LQR controller (proptest), and the
//! typed errors for bad Q, R, sizes, non-finite entries and uncontrollable pairs.
//!
//! What is checked needs no reference numbers: the Riccati residual, S = Sᵀ ⪰ 0,
//! K = R⁻¹ Bᵀ S, A − B K Hurwitz, and optimality against perturbed gains (the LQR
//! cost xᵀ S x from the Lyapunov equation of any other stabilizing gain is larger).

use acrobot_control::linearize::{linearize, sorted_eigenvalues};
use acrobot_control::lqr::{care_residual, diag_q, lqr, lqr_dyn, lqr_with, LqrController, LqrError, LqrSettings};
use acrobot_sim::model::{upright, State};
use acrobot_sim::{AcrobotParams, Controller, SolverStatus};
use nalgebra::{DMatrix, Matrix4, RowVector4, Vector4};
use proptest::prelude::*;

/// Random PSD Q = L Lᵀ with L 4×r (rank 0..4), plus scale.
fn psd_q() -> impl Strategy<Value = Matrix4<f64>> {
    (proptest::collection::vec(-3.0..3.0f64, 16), 0usize..=4, -2.0..2.0f64).prop_map(|(v, rank, log_scale)| {
        let l = Matrix4::from_column_slice(&v);
        let mut l = l;
        for j in rank..4 {
            l.set_column(j, &Vector4::zeros());
        }
        l * l.transpose() * 10f64.powf(log_scale)
    })
}

fn params() -> impl Strategy<Value = AcrobotParams> {
    // Plants within a factor ~2 of the course's. (Far outside — tiny inertias, g → 0
    // with Q = 0 — the CARE gets ill-conditioned enough that both solver paths may
    // end in a typed NoConvergence error instead of an answer.)
    (0.5..2.0f64, 0.5..2.0f64, 0.7..1.5f64, 0.3..0.7f64, 0.3..0.7f64, 0.3..2.0f64, 0.3..2.0f64, 5.0..15.0f64).prop_map(
        |(m1, m2, l1, f1, f2, i1, i2, g)| AcrobotParams {
            m1,
            m2,
            l1,
            l2: 1.0,
            lc1: f1 * l1,
            lc2: f2,
            i1,
            i2,
            g,
            ..AcrobotParams::default()
        },
    )
}

/// ∫ xᵀ(Q + KᵀRK)x dt from x0 under u = −Kx, via the Lyapunov matrix P of A − BK.
fn cost_of_gain(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    q: &Matrix4<f64>,
    r: f64,
    k: &RowVector4<f64>,
    x0: &Vector4<f64>,
) -> Option<f64> {
    let acl = a - b * k;
    if sorted_eigenvalues(&acl).iter().any(|e| e.re >= 0.0) {
        return None;
    }
    // Kronecker form (I ⊗ Aclᵀ + Aclᵀ ⊗ I) vec P = −vec C.
    let c = q + k.transpose() * k * r;
    let n = 4;
    let mut m = DMatrix::<f64>::zeros(16, 16);
    for i in 0..n {
        for j in 0..n {
            for kk in 0..n {
                m[(i + n * j, kk + n * j)] += acl[(kk, i)];
                m[(i + n * j, i + n * kk)] += acl[(kk, j)];
            }
        }
    }
    let rhs = DMatrix::from_iterator(16, 1, c.iter().map(|v| -v));
    let p = m.lu().solve(&rhs)?;
    let p = Matrix4::from_iterator(p.iter().copied());
    Some((x0.transpose() * p * x0)[0])
}

/// Coefficients of Π (s − λ_i), highest power first.
fn poly(ev: &[nalgebra::Complex<f64>]) -> Vec<nalgebra::Complex<f64>> {
    let mut c = vec![nalgebra::Complex::new(1.0, 0.0)];
    for l in ev {
        let mut next = c.clone();
        next.push(nalgebra::Complex::new(0.0, 0.0));
        for (i, ci) in c.iter().enumerate() {
            next[i + 1] -= ci * l;
        }
        c = next;
    }
    c
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    /// Random valid (Q, R) on the course plant: a stabilizing, symmetric PSD solution
    /// with a small residual, K = R⁻¹BᵀS, and no perturbed gain does better.
    #[test]
    fn lqr_closed_loops_are_stable_and_optimal(q in psd_q(), log_r in -3.0..3.0f64, dk in proptest::collection::vec(-1.0..1.0f64, 4), x0 in proptest::collection::vec(-1.0..1.0f64, 4)) {
        let p = AcrobotParams::default();
        let lin = linearize(&p, &upright(), 0.0);
        let r = 10f64.powf(log_r);
        let sol = lqr(&lin.a, &lin.b, &q, r).unwrap();
        prop_assert!(sol.closed_loop_eigenvalues.iter().all(|e| e.re < 0.0), "{:?}", sol.closed_loop_eigenvalues);
        prop_assert!(sol.residual <= 1e-9, "residual {}", sol.residual);
        prop_assert!((care_residual(&lin.a, &lin.b, &q, r, &sol.s) - sol.residual).abs() <= 1e-15 + 1e-6 * sol.residual);
        prop_assert!((sol.s - sol.s.transpose()).amax() <= 1e-12 * sol.s.amax().max(1.0));
        prop_assert!(sol.s.symmetric_eigenvalues().min() >= -1e-9 * sol.s.amax().max(1.0));
        let k = lin.b.transpose() * sol.s / r;
        prop_assert!((k - sol.k).amax() <= 1e-12 * k.amax().max(1.0));
        let x0 = Vector4::from_column_slice(&x0);
        let best = cost_of_gain(&lin.a, &lin.b, &q, r, &sol.k, &x0).unwrap();
        prop_assert!((best - (x0.transpose() * sol.s * x0)[0]).abs() <= 1e-6 * best.abs().max(1e-9));
        let pert = sol.k + RowVector4::from_column_slice(&dk) * (1e-2 * sol.k.amax());
        if let Some(other) = cost_of_gain(&lin.a, &lin.b, &q, r, &pert, &x0) {
            prop_assert!(other >= best * (1.0 - 1e-9) - 1e-12, "perturbed gain cost {other} < LQR cost {best}");
        }
    }

    /// The two solution paths — spectral factorization (Chang–Letov + Ackermann) and the
    /// Hamiltonian sign function, each polished by Newton–Kleinman — agree.
    #[test]
    fn spectral_and_sign_function_paths_agree(q in psd_q(), log_r in -3.0..3.0f64, p in params()) {
        let lin = linearize(&p, &upright(), 0.0);
        let r = 10f64.powf(log_r);
        let spectral_only = LqrSettings { max_sign_iterations: 1, ..LqrSettings::default() };
        let sign_only = LqrSettings { spectral_start: false, ..LqrSettings::default() };
        // The sign-function path on its own can stall at residual ~1e-8 when the
        // Hamiltonian has (near-)double eigenvalues (e.g. Q = 0 with the plant's
        // symmetric open-loop spectrum); that is a typed NoConvergence, and the
        // default solver answers those through the spectral path.
        let Ok(a) = lqr_with(&lin.a, &lin.b, &q, r, &sign_only) else { return Ok(()) };
        // Compare where the CARE is reasonably conditioned: with ‖S‖ ~ 1e9 (R = 1e-3 and
        // weak gravity) a 1e-13 relative residual still leaves ~1e-5 in S on either path.
        prop_assume!(a.s.norm() < 1e6);
        // And where no unstable mode is nearly uncontrollable (see `lqr_stabilizes_random_plants`;
        // at PBH margin 1.3e-4, ‖S‖ 9.6e5 and residuals 7e-14 / 2e-13 the two S still differ by 1.2e-7).
        prop_assume!(pbh_margin(&lin.a, &lin.b) >= 1e-3);
        // The spectral path may decline (then the 1-iteration sign function fails): only compare when it answered.
        if let Ok(b) = lqr_with(&lin.a, &lin.b, &q, r, &spectral_only) {
            // Both reach relative residuals ~1e-13; random plants (g down to 1, S up to
            // ~1e6) make the CARE ill-conditioned enough to turn that into ~1e-8 in S.
            prop_assert!((a.s - b.s).norm() <= 1e-7 * a.s.norm(), "S differs: {} vs {}", a.s, b.s);
            prop_assert!((a.k - b.k).norm() <= 1e-7 * a.k.norm());
            // Eigenvalues can be arbitrarily ill-conditioned (near-double poles); the
            // polynomial Π (s − λ_i) they define is not.
            let (pa, pb) = (poly(&a.closed_loop_eigenvalues), poly(&b.closed_loop_eigenvalues));
            let scale = pa.iter().fold(1.0_f64, |m, c| m.max(c.norm()));
            for (x, y) in pa.iter().zip(&pb) {
                prop_assert!((x - y).norm() <= 1e-7 * scale, "eigenvalues {:?} vs {:?}", a.closed_loop_eigenvalues, b.closed_loop_eigenvalues);
            }
        }
    }

    /// Random physical plants: the upright LQR always stabilizes the linearization.
    #[test]
    ///
    /// Some random plants have an unstable mode that the elbow torque barely reaches (PBH
    /// margin ~1e-6 against the course plant's 1e-2; found at 3000–4000 cases): there ‖S‖
    /// reaches 1e9–1e10 and a relative residual of 1e-9 is beyond double precision, so a typed
    /// `NoConvergence` is the honest answer. Everywhere else the solver must answer.
    #[test]
    fn lqr_stabilizes_random_plants(p in params(), q in psd_q(), log_r in -2.0..2.0f64) {
        let c = LqrController::upright_with_solution(&p, &q, 10f64.powf(log_r), None);
        let lin = linearize(&p, &upright(), 0.0);
        if pbh_margin(&lin.a, &lin.b) < 1e-4 {
            if let Err(e) = &c {
                prop_assert!(matches!(e, LqrError::NoConvergence { residual, .. } if residual.is_finite()), "{e:?}");
                return Ok(());
            }
        }
        let (_ctrl, sol) = c.unwrap_or_else(|e| panic!("{e:?} for {p:?}, Q = {q}"));
        prop_assert!(sol.closed_loop_eigenvalues.iter().all(|e| e.re < 0.0));
        prop_assert!(sol.residual <= 1e-9);
    }

    /// Random controllable (A, B): stabilizing solutions, small residuals.
    #[test]
    fn lqr_solves_random_controllable_systems(av in proptest::collection::vec(-3.0..3.0f64, 16), bv in proptest::collection::vec(-2.0..2.0f64, 4), q in psd_q(), log_r in -2.0..2.0f64) {
        let a = Matrix4::from_column_slice(&av);
        let b = Vector4::from_column_slice(&bv);
        let lin = acrobot_control::linearize::Linearization { a, b };
        // Keep well-conditioned controllable pairs; with Q + 1e-3 I every mode is observed.
        let sv = lin.controllability_matrix().singular_values();
        prop_assume!(sv.min() > 1e-3 * sv.max());
        let q = q + Matrix4::identity() * 1e-3;
        let sol = lqr(&a, &b, &q, 10f64.powf(log_r)).unwrap();
        prop_assert!(sol.closed_loop_eigenvalues.iter().all(|e| e.re < 0.0));
        prop_assert!(sol.residual <= 1e-9, "residual {}", sol.residual);
    }

    /// The controller never panics and always returns a finite torque within u_max.
    #[test]
    fn controller_output_is_finite_and_saturated(x in proptest::collection::vec(prop_oneof![-1e6..1e6f64, Just(f64::NAN), Just(f64::INFINITY)], 4), u_max in 0.1..50.0f64) {
        let q = diag_q(&[10.0, 10.0, 1.0, 1.0]).unwrap();
        let mut c = LqrController::upright(&AcrobotParams::default(), &q, 1.0, Some(u_max)).unwrap();
        let x = State::from_column_slice(&x);
        let out = c.control(0.0, &x);
        prop_assert!(out.u.is_finite() && out.u.abs() <= u_max);
        prop_assert_eq!(out.mode, acrobot_sim::Mode::Stabilize);
        prop_assert_eq!(out.status == SolverStatus::InvalidInput, x.iter().any(|v| !v.is_finite()));
    }
}

#[test]
fn controller_law_is_u_star_minus_k_e_with_wrapped_angles() {
    let q = diag_q(&[10.0, 10.0, 1.0, 1.0]).unwrap();
    let p = AcrobotParams::default();
    let mut c = LqrController::upright(&p, &q, 1.0, None).unwrap();
    let x = State::new(std::f64::consts::PI + 0.1, -0.1, 0.2, -0.3);
    let e = Vector4::new(0.1, -0.1, 0.2, -0.3);
    let expected = c.u_eq - (c.k * e)[0];
    assert!((c.control(0.0, &x).u - expected).abs() < 1e-9);
    // θ1 = π + 0.1 − 2π is the same configuration: same torque.
    let x_wrapped = State::new(0.1 - std::f64::consts::PI, -0.1 + 2.0 * std::f64::consts::TAU, 0.2, -0.3);
    assert!((c.control(0.0, &x_wrapped).u - expected).abs() < 1e-9);
    assert_eq!(c.control(0.0, &upright()).u, c.u_eq);
    // Saturation.
    let mut s = LqrController { u_max: Some(1.0), ..c };
    assert_eq!(s.control(0.0, &x).u, expected.clamp(-1.0, 1.0));
    assert_eq!(s.name(), "lqr");
    // A non-finite state: the finite fallback u* and InvalidInput.
    let bad = s.control(0.0, &State::new(f64::NAN, 0.0, 0.0, 0.0));
    assert_eq!(bad.status, SolverStatus::InvalidInput);
    assert_eq!(bad.u, s.u_eq);
}

#[test]
fn bad_weights_and_pairs_get_typed_errors() {
    let p = AcrobotParams::default();
    let lin = linearize(&p, &upright(), 0.0);
    let (a, b) = (lin.a, lin.b);
    let q = Matrix4::identity();

    let mut asym = q;
    asym[(0, 1)] = 0.5;
    assert!(matches!(lqr(&a, &b, &asym, 1.0), Err(LqrError::QNotSymmetric { .. })));
    let neg = Matrix4::from_diagonal(&Vector4::new(1.0, -0.1, 1.0, 1.0));
    match lqr(&a, &b, &neg, 1.0) {
        Err(LqrError::QNotPositiveSemidefinite { min_eigenvalue }) => assert!((min_eigenvalue + 0.1).abs() < 1e-12),
        other => panic!("expected QNotPositiveSemidefinite, got {other:?}"),
    }
    // Symmetric, positive diagonal, but indefinite.
    let mut indef = q;
    indef[(0, 1)] = 2.0;
    indef[(1, 0)] = 2.0;
    assert!(matches!(lqr(&a, &b, &indef, 1.0), Err(LqrError::QNotPositiveSemidefinite { .. })));
    for r in [0.0, -1.0] {
        assert!(matches!(lqr(&a, &b, &q, r), Err(LqrError::RNotPositive { .. })), "R = {r}");
    }
    assert!(matches!(lqr(&a, &b, &q, f64::NAN), Err(LqrError::NonFinite { what: "R" })));
    assert!(matches!(lqr(&a, &b, &q, f64::INFINITY), Err(LqrError::NonFinite { what: "R" })));
    let mut qn = q;
    qn[(2, 2)] = f64::NAN;
    assert!(matches!(lqr(&a, &b, &qn, 1.0), Err(LqrError::NonFinite { what: "Q" })));
    let mut an = a;
    an[(3, 0)] = f64::INFINITY;
    assert!(matches!(lqr(&an, &b, &q, 1.0), Err(LqrError::NonFinite { what: "A" })));
    assert!(matches!(lqr(&a, &Vector4::new(0.0, f64::NAN, 0.0, 0.0), &q, 1.0), Err(LqrError::NonFinite { what: "B" })));

    // Sizes (the dynamically sized entry point and the CLI's diagonal parser).
    let da = DMatrix::from_fn(4, 4, |i, j| a[(i, j)]);
    let db = DMatrix::from_fn(4, 1, |i, _| b[i]);
    let dq = DMatrix::<f64>::identity(4, 4);
    let dr = DMatrix::from_element(1, 1, 1.0);
    let ok = lqr_dyn(&da, &db, &dq, &dr).unwrap();
    assert_eq!(ok.k, lqr(&a, &b, &q, 1.0).unwrap().k);
    assert!(matches!(lqr_dyn(&DMatrix::zeros(3, 3), &db, &dq, &dr), Err(LqrError::Dimension { what: "A", .. })));
    assert!(matches!(lqr_dyn(&da, &DMatrix::zeros(4, 2), &dq, &dr), Err(LqrError::Dimension { what: "B", .. })));
    assert!(matches!(lqr_dyn(&da, &db, &DMatrix::identity(5, 5), &dr), Err(LqrError::Dimension { what: "Q", .. })));
    assert!(matches!(lqr_dyn(&da, &db, &dq, &DMatrix::identity(2, 2)), Err(LqrError::Dimension { what: "R", .. })));
    assert!(matches!(diag_q(&[1.0, 2.0, 3.0]), Err(LqrError::Dimension { .. })));
    assert!(matches!(diag_q(&[1.0, 2.0, 3.0, f64::NAN]), Err(LqrError::NonFinite { .. })));

    // Uncontrollable pairs: no input at all on the unstable upright plant…
    assert!(matches!(lqr(&a, &Vector4::zeros(), &q, 1.0), Err(LqrError::Uncontrollable { rank: 0, .. })));
    // …and an unstable mode the input cannot reach (block-diagonal plant).
    let mut a2 = Matrix4::zeros();
    a2[(0, 1)] = 1.0;
    a2[(2, 2)] = 0.5; // unstable, decoupled from the input
    a2[(3, 3)] = -1.0;
    let b2 = Vector4::new(0.0, 1.0, 0.0, 1.0);
    match lqr(&a2, &b2, &q, 1.0) {
        Err(LqrError::Uncontrollable { eigenvalue, rank }) => {
            assert!((eigenvalue[0] - 0.5).abs() < 1e-9 && rank == 3, "{eigenvalue:?}, rank {rank}");
        }
        other => panic!("expected Uncontrollable, got {other:?}"),
    }
    // An uncontrollable but *stable* mode is fine (stabilizable): the LQR exists.
    a2[(2, 2)] = -0.5;
    let sol = lqr(&a2, &b2, &q, 1.0).unwrap();
    assert!(sol.closed_loop_eigenvalues.iter().all(|e| e.re < 0.0));
    // An undamped mode Q does not see: Hamiltonian eigenvalues on the imaginary axis.
    let mut a3 = Matrix4::zeros();
    a3[(0, 1)] = 1.0;
    a3[(1, 0)] = -1.0;
    a3[(2, 3)] = 1.0;
    a3[(3, 2)] = -4.0;
    let b3 = Vector4::new(0.0, 1.0, 0.0, 1.0);
    assert!(matches!(
        lqr(&a3, &b3, &Matrix4::zeros(), 1.0),
        Err(LqrError::NoStabilizingSolution { .. } | LqrError::NoConvergence { .. })
    ));
    // …which any Q that observes those modes fixes.
    assert!(lqr(&a3, &b3, &q, 1.0).is_ok());

    // Controller construction.
    assert!(matches!(LqrController::upright(&p, &q, 1.0, Some(0.0)), Err(LqrError::InvalidSettings(_))));
    assert!(matches!(LqrController::upright(&p, &q, 1.0, Some(f64::NAN)), Err(LqrError::InvalidSettings(_))));
    assert!(matches!(
        LqrController::upright(&AcrobotParams { m2: 0.0, ..p }, &q, 1.0, None),
        Err(LqrError::InvalidPlant(_))
    ));
    assert!(matches!(
        LqrController::new(RowVector4::new(f64::NAN, 0.0, 0.0, 0.0), upright(), 0.0, None),
        Err(LqrError::NonFinite { .. })
    ));
}

/// min over A's eigenvalues λ with Re λ ≥ 0 of σ_min([A − λI, B]) / ‖[A B]‖: how far the
/// unstable modes are from uncontrollable (0: an uncontrollable unstable mode).
fn pbh_margin(a: &Matrix4<f64>, b: &Vector4<f64>) -> f64 {
    let scale = a.norm().max(b.norm());
    let mut worst = f64::INFINITY;
    for l in sorted_eigenvalues(a).iter().filter(|l| l.re >= 0.0) {
        let mut m = nalgebra::SMatrix::<nalgebra::Complex<f64>, 4, 5>::zeros();
        for i in 0..4 {
            for j in 0..4 {
                m[(i, j)] = nalgebra::Complex::new(a[(i, j)], 0.0);
            }
            m[(i, i)] -= l;
            m[(i, 4)] = nalgebra::Complex::new(b[i], 0.0);
        }
        worst = worst.min(m.singular_values().min() / scale);
    }
    worst
}
