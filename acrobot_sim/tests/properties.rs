//! Property tests of the plant and the integrators (proptest):
//! passive energy conservation under tight RK45 tolerances, analytic Jacobians
//! against central finite differences, RK45 dense output / endpoint consistency,
//! RK4's fourth order, and typed errors (never panics) for bad input.

use acrobot_sim::integrate::{rk4_integrate, Rk45, Rk45Options};
use acrobot_sim::model::{dynamics, energy, jacobians, State};
use acrobot_sim::{
    simulate_continuous, simulate_sampled, AcrobotParams, Integrator, Plant, SampledOptions, SimError, ZeroTorque,
};
use proptest::prelude::*;

fn state() -> impl Strategy<Value = State> {
    (-3.2..3.2f64, -3.2..3.2f64, -3.0..3.0f64, -3.0..3.0f64).prop_map(|(a, b, c, d)| State::new(a, b, c, d))
}

/// Physically valid parameter sets around the course values.
fn params() -> impl Strategy<Value = AcrobotParams> {
    (0.3..3.0f64, 0.3..3.0f64, 0.5..2.0f64, 0.5..2.0f64, 0.1..0.9f64, 0.1..0.9f64, 0.05..2.0f64, 0.05..2.0f64).prop_map(
        |(m1, m2, l1, l2, f1, f2, i1, i2)| AcrobotParams {
            m1,
            m2,
            l1,
            l2,
            lc1: f1 * l1,
            lc2: f2 * l2,
            i1,
            i2,
            g: 9.81,
            ..AcrobotParams::default()
        },
    )
}

/// Energy scale used to make the drift relative even when E(0) ≈ 0:
/// max(|E(0)|, (m1 lc1 + m2 l1 + m2 lc2) g), the potential-energy swing.
fn energy_scale(p: &AcrobotParams, e0: f64) -> f64 {
    e0.abs().max((p.m1 * p.lc1 + p.m2 * p.l1 + p.m2 * p.lc2) * p.g)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// u = 0 conserves E = ½ q̇ᵀ M q̇ + V: over 10 s with rtol 1e-12 the relative
    /// drift stays ≤ 1e-8 at every accepted step.
    #[test]
    fn passive_motion_conserves_energy(x0 in state(), p in params()) {
        let opts = Rk45Options { rtol: 1e-12, atol: 1e-12, ..Rk45Options::default() };
        let traj = simulate_continuous(&p, |_, _| 0.0, &x0, 10.0, opts).unwrap();
        let e0 = energy(&p, &x0);
        let scale = energy_scale(&p, e0);
        let drift = traj.x.iter().map(|x| (energy(&p, x) - e0).abs()).fold(0.0, f64::max) / scale;
        prop_assert!(drift <= 1e-8, "relative energy drift {drift:e} over 10 s from {x0:?}");
        prop_assert!((traj.t.last().unwrap() - 10.0).abs() < 1e-12);
    }

    /// ∂f/∂x and ∂f/∂u against central differences (h = 1e-6 · max(1, |z|)).
    #[test]
    fn jacobians_match_central_differences(x in state(), u in -20.0..20.0f64, p in params()) {
        let (a, b) = jacobians(&p, &x, u);
        for j in 0..4 {
            let h = 1e-6 * x[j].abs().max(1.0);
            let mut xp = x; xp[j] += h;
            let mut xm = x; xm[j] -= h;
            let fd = (dynamics(&p, &xp, u) - dynamics(&p, &xm, u)) / (2.0 * h);
            for i in 0..4 {
                let tol = 1e-6 * fd[i].abs().max(1.0);
                prop_assert!((a[(i, j)] - fd[i]).abs() <= tol, "A[{i},{j}] = {} vs FD {} at {x:?}, u = {u}", a[(i, j)], fd[i]);
            }
        }
        let h = 1e-6 * u.abs().max(1.0);
        let fd = (dynamics(&p, &x, u + h) - dynamics(&p, &x, u - h)) / (2.0 * h);
        for i in 0..4 {
            prop_assert!((b[i] - fd[i]).abs() <= 1e-7 * fd[i].abs().max(1.0), "B[{i}] = {} vs FD {}", b[i], fd[i]);
        }
    }

    /// The dense output reproduces every accepted step's endpoints, and the
    /// allocation-free `solve_final` lands on the same final state.
    #[test]
    fn rk45_dense_output_and_final_state_are_consistent(x0 in state(), t_end in 0.1..3.0f64) {
        let p = AcrobotParams::default();
        let solver = Rk45::new(Rk45Options::course()).unwrap();
        let f = |_t: f64, x: &State| dynamics(&p, x, 0.5 * x[0].sin());
        let sol = solver.solve(f, 0.0, &x0, t_end).unwrap();
        prop_assert_eq!(*sol.t.last().unwrap(), t_end);
        for (k, seg) in sol.segments.iter().enumerate() {
            prop_assert!((seg.eval(sol.t[k]) - sol.y[k]).amax() < 1e-13);
            prop_assert!((seg.eval(sol.t[k + 1]) - sol.y[k + 1]).amax() < 1e-9);
            prop_assert!(sol.t[k + 1] - sol.t[k] <= 0.01 * (1.0 + 1e-12));
        }
        let last = solver.solve_final(f, 0.0, &x0, t_end).unwrap();
        prop_assert_eq!(last, sol.final_state());
    }
}

/// Halving the RK4 step cuts the error ~16× (fourth order), against a tight RK45 reference.
#[test]
fn rk4_is_fourth_order() {
    let p = AcrobotParams::default();
    let x0 = State::new(0.3, 0.4, 0.0, 0.0);
    let mut f = |_t: f64, x: &State| dynamics(&p, x, 0.0);
    let reference = Rk45::new(Rk45Options { rtol: 1e-13, atol: 1e-13, ..Default::default() })
        .unwrap()
        .solve_final(f, 0.0, &x0, 1.0)
        .unwrap();
    let e1 = (rk4_integrate(&mut f, 0.0, &x0, 1.0 / 50.0, 50) - reference).norm();
    let e2 = (rk4_integrate(&mut f, 0.0, &x0, 1.0 / 100.0, 100) - reference).norm();
    let ratio = e1 / e2;
    assert!((12.0..20.0).contains(&ratio), "RK4 error ratio {ratio} (errors {e1:e}, {e2:e})");
}

#[test]
fn bad_input_gets_typed_errors_not_panics() {
    let p = AcrobotParams::default();
    let nan = State::new(f64::NAN, 0.0, 0.0, 0.0);
    // Integrator settings.
    for o in [
        Rk45Options { rtol: f64::NAN, ..Default::default() },
        Rk45Options { rtol: 1e-20, ..Default::default() },
        Rk45Options { atol: -1.0, ..Default::default() },
        Rk45Options { max_step: 0.0, ..Default::default() },
        Rk45Options { first_step: Some(-1.0), ..Default::default() },
    ] {
        assert!(matches!(Rk45::new(o), Err(SimError::InvalidSettings(_))), "{o:?}");
    }
    let solver = Rk45::new(Rk45Options::course()).unwrap();
    assert!(matches!(
        solver.solve(|_t, x: &State| dynamics(&p, x, 0.0), 0.0, &nan, 1.0),
        Err(SimError::NonFinite { .. })
    ));
    assert!(matches!(
        solver.solve(|_t, x: &State| dynamics(&p, x, 0.0), 0.0, &State::zeros(), f64::INFINITY),
        Err(SimError::InvalidSettings(_))
    ));
    // A right-hand side that blows up ends in an error, not an endless loop or a panic.
    let blow = Rk45::new(Rk45Options { max_steps: 10_000, ..Rk45Options::course() }).unwrap();
    assert!(blow
        .solve(|_t, x: &State| x.map(|v| v * v * 1e3 + 1.0), 0.0, &State::new(1.0, 1.0, 1.0, 1.0), 10.0)
        .is_err());
    // The plant stepper.
    let plant = Plant::new(p, Integrator::default()).unwrap();
    assert!(matches!(plant.step(0.0, &nan, 0.0, 0.01), Err(SimError::NonFinite { .. })));
    assert!(matches!(plant.step(0.0, &State::zeros(), f64::NAN, 0.01), Err(SimError::NonFinite { .. })));
    assert!(matches!(plant.step(0.0, &State::zeros(), 0.0, -0.01), Err(SimError::InvalidSettings(_))));
    assert!(Plant::new(p, Integrator::Rk4 { substeps: 0 }).is_err());
    assert!(Plant::new(AcrobotParams { m1: -1.0, ..p }, Integrator::default()).is_err());
    assert!(Plant::new(AcrobotParams { g: f64::NAN, ..p }, Integrator::default()).is_err());
    // The loops.
    assert!(simulate_sampled(&plant, &mut ZeroTorque, &nan, &SampledOptions::new(0.01, 1.0)).is_err());
    assert!(simulate_sampled(&plant, &mut ZeroTorque, &State::zeros(), &SampledOptions::new(0.0, 1.0)).is_err());
    assert!(simulate_sampled(
        &plant,
        &mut ZeroTorque,
        &State::zeros(),
        &SampledOptions::new(0.01, 1.0).with_u_max(f64::NAN)
    )
    .is_err());
    assert!(simulate_continuous(
        &AcrobotParams { i1: 0.0, ..p },
        |_, _| 0.0,
        &State::zeros(),
        1.0,
        Rk45Options::course()
    )
    .is_err());
    assert!(AcrobotParams::preset("moon").is_err());
}
