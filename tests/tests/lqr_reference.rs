//! Course Task 2 against independent references (`peers/lqr_control.py`):
//! python-control (`nlsys` + `linearize`, `ctrb`, `lqr`), CasADi's exact automatic
//! derivatives of the notebook's `acrobot_dynamics`, scipy (`solve_continuous_are`,
//! `solve_ivp` with the course tolerances) and Gymnasium's `Acrobot-v1` `_dsdt`.

use acrobot_control::linearize::{linearize, sorted_eigenvalues, upright_equilibrium};
use acrobot_control::lqr::{lqr, LqrController};
use acrobot_sim::integrate::{Rk45, Rk45Options};
use acrobot_sim::model::{dynamics, jacobians, upright, State};
use acrobot_sim::{simulate_continuous, AcrobotParams};
use nalgebra::{DMatrix, Matrix4, Vector4};
use serde_json::{json, Value};
use tests::peer::run_peer;

fn params_json(p: &AcrobotParams) -> Value {
    json!({"m1": p.m1, "m2": p.m2, "l1": p.l1, "l2": p.l2, "lc1": p.lc1, "lc2": p.lc2, "I1": p.i1, "I2": p.i2, "g": p.g})
}

fn mat(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).expect("matrix rows");
    let (r, c) = (rows.len(), rows[0].len());
    DMatrix::from_fn(r, c, |i, j| rows[i][j])
}

fn dm<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_fn(R, C, |i, j| m[(i, j)])
}

fn rel(ours: &DMatrix<f64>, reference: &DMatrix<f64>) -> f64 {
    assert_eq!(ours.shape(), reference.shape());
    (ours - reference).norm() / reference.norm().max(1e-300)
}

fn q_rows(q: &Matrix4<f64>) -> Value {
    json!((0..4).map(|i| (0..4).map(|j| q[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>())
}

/// A small deterministic generator (SplitMix64) so the cases are fixed and reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// The weight choices compared: the three of the issue, a dense SPD Q, and a
/// singular PSD Q (only θ1 penalized).
fn cases() -> Vec<(Matrix4<f64>, f64)> {
    let d = |v: [f64; 4]| Matrix4::from_diagonal(&Vector4::from(v));
    let mut rng = Rng(7);
    let l = Matrix4::from_fn(|_, _| rng.range(-1.0, 1.0));
    let dense = l * l.transpose() + Matrix4::identity() * 0.1;
    vec![
        (Matrix4::identity(), 1.0),
        (d([10.0, 10.0, 1.0, 1.0]), 1.0),
        (d([100.0, 100.0, 10.0, 10.0]), 0.1),
        (dense, 0.37),
        (d([1.0, 0.0, 0.0, 0.0]), 2.0),
    ]
}

#[test]
fn linearization_equilibrium_and_lqr_match_python_control_and_scipy() {
    let p = AcrobotParams::default();
    let mut rng = Rng(11);
    let jac_points: Vec<[f64; 5]> = (0..20)
        .map(|_| {
            [
                rng.range(-4.0, 4.0),
                rng.range(-4.0, 4.0),
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
                rng.range(-10.0, 10.0),
            ]
        })
        .collect();
    let cs = cases();
    let req = json!({
        "params": params_json(&p),
        "cases": cs.iter().map(|(q, r)| json!({"q": q_rows(q), "r": r})).collect::<Vec<_>>(),
        "jac_points": jac_points,
    });
    let peer = run_peer("lqr_control.py", &[], Some(&req.to_string()));

    // Equilibrium: u* and ‖f(x*, u*)‖ are at rounding level on both sides.
    let eq = upright_equilibrium(&p);
    assert!((eq.u - peer["u_eq"].as_f64().unwrap()).abs() < 1e-12, "u* {} vs {}", eq.u, peer["u_eq"]);
    assert!(eq.residual_norm < 1e-12 && peer["residual_norm"].as_f64().unwrap() < 1e-12);

    // A, B: exact (CasADi AD of the notebook's function) to rounding; python-control's
    // forward-difference linearization (eps = 1e-6) to its truncation error.
    let lin = linearize(&p, &upright(), eq.u);
    let (a, b) = (dm(&lin.a), dm(&lin.b));
    let (a_ad, b_ad) = (mat(&peer["A_ad"]), mat(&peer["B_ad"]));
    assert!((&a - &a_ad).amax() < 1e-13, "A vs AD:\n{a}{a_ad}");
    assert!((&b - &b_ad).amax() < 1e-13, "B vs AD:\n{b}{b_ad}");
    let (a_ctl, b_ctl) = (mat(&peer["A_ctl"]), mat(&peer["B_ctl"]));
    assert!((&a - &a_ctl).amax() < 1e-6, "A vs python-control linearize:\n{a}{a_ctl}");
    assert!((&b - &b_ctl).amax() < 1e-6, "B vs python-control linearize:\n{b}{b_ctl}");
    // And the closed form at upright: [ω̇] = −M⁻¹ ∂G/∂q δq + M⁻¹ [0, 1]ᵀ u.
    {
        let (g, m2lc2, m1lc1_m2l1) = (p.g, p.m2 * p.lc2, p.m1 * p.lc1 + p.m2 * p.l1);
        let d1 = p.m1 * p.lc1 * p.lc1 + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2 + 2.0 * p.l1 * p.lc2) + p.i1 + p.i2;
        let d2 = p.m2 * (p.lc2 * p.lc2 + p.l1 * p.lc2) + p.i2;
        let d22 = p.m2 * p.lc2 * p.lc2 + p.i2;
        let det = d1 * d22 - d2 * d2;
        // ∂G/∂q at θ1 = π, θ2 = 0 (cos π = −1).
        let (g11, g12, g22) = (-(m1lc1_m2l1 + m2lc2) * g, -m2lc2 * g, -m2lc2 * g);
        let minv = [[d22 / det, -d2 / det], [-d2 / det, d1 / det]];
        for (i, row) in minv.iter().enumerate() {
            let e1 = -(row[0] * g11 + row[1] * g12);
            let e2 = -(row[0] * g12 + row[1] * g22);
            assert!((lin.a[(2 + i, 0)] - e1).abs() < 1e-13 && (lin.a[(2 + i, 1)] - e2).abs() < 1e-13);
            assert!((lin.b[2 + i] - row[1]).abs() < 1e-15);
        }
    }
    assert_eq!(lin.controllability_rank() as u64, peer["ctrb_rank"].as_u64().unwrap());
    let ol: Vec<[f64; 2]> = serde_json::from_value(peer["open_loop_eigenvalues"].clone()).unwrap();
    let mut ol_ref: Vec<[f64; 2]> = ol;
    ol_ref.sort_by(|x, y| x[0].total_cmp(&y[0]).then(x[1].total_cmp(&y[1])));
    for (e, r) in lin.open_loop_eigenvalues().iter().zip(&ol_ref) {
        assert!((e.re - r[0]).abs() < 1e-9 && (e.im - r[1]).abs() < 1e-9, "{e} vs {r:?}");
    }

    // Jacobians at arbitrary (x, u) against exact AD.
    for (pt, r) in jac_points.iter().zip(peer["jac_points"].as_array().unwrap()) {
        let (ja, jb) = jacobians(&p, &State::new(pt[0], pt[1], pt[2], pt[3]), pt[4]);
        let (ra, rb) = (mat(&r["A"]), mat(&r["B"]));
        let scale = ra.amax().max(1.0);
        assert!((dm(&ja) - &ra).amax() < 1e-12 * scale, "A at {pt:?}:\n{ja}{ra}");
        assert!((dm(&jb) - &rb).amax() < 1e-13, "B at {pt:?}");
    }

    // K, S, eigenvalues for every (Q, R): ctl.lqr and scipy's solve_continuous_are on the
    // exact linearization to 1e-8 relative; ctl.lqr on the course's FD linearization looser.
    for ((q, r), c) in cs.iter().zip(peer["cases"].as_array().unwrap()) {
        let sol = lqr(&lin.a, &lin.b, q, *r).unwrap_or_else(|e| panic!("lqr failed for Q = {q}: {e}"));
        let (k, s) = (dm(&sol.k), dm(&sol.s));
        let ek = rel(&k, &mat(&c["K"]));
        let es = rel(&s, &mat(&c["S"]));
        let es_sp = rel(&s, &mat(&c["S_scipy"]));
        assert!(ek < 1e-8, "K rel err {ek:e} (Q = {q}, R = {r}):\n{k}{}", mat(&c["K"]));
        assert!(es < 1e-8, "S rel err {es:e} vs control.lqr (Q = {q})");
        assert!(es_sp < 1e-8, "S rel err {es_sp:e} vs scipy solve_continuous_are (Q = {q})");
        assert!(rel(&k, &mat(&c["K_course"])) < 1e-6, "K vs the course's FD linearization");
        assert!(sol.residual < 1e-12, "residual {}", sol.residual);
        let mut e_ref: Vec<[f64; 2]> = serde_json::from_value(c["E"].clone()).unwrap();
        e_ref.sort_by(|x, y| x[0].total_cmp(&y[0]).then(x[1].total_cmp(&y[1])));
        let scale = e_ref.iter().map(|e| e[0].hypot(e[1])).fold(0.0, f64::max);
        for (e, er) in sol.closed_loop_eigenvalues.iter().zip(&e_ref) {
            assert!((e.re - er[0]).hypot(e.im - er[1]) < 1e-8 * scale, "eig {e} vs {er:?}");
        }
    }
}

/// Our RK45 vs `solve_ivp(RK45)` at the course tolerances on the same ODE: states at
/// solve_ivp's own output times (ours through dense output), and the step counts.
fn compare_with_solve_ivp(name: &str, f: impl FnMut(f64, &State) -> State, x0: State, t_end: f64, reference: &Value) {
    let sol = Rk45::new(Rk45Options::course()).unwrap().solve(f, 0.0, &x0, t_end).unwrap();
    let t_ref: Vec<f64> = serde_json::from_value(reference["t"].clone()).unwrap();
    let y_ref: Vec<[f64; 4]> = serde_json::from_value(reference["y"].clone()).unwrap();
    let mut worst = 0.0_f64;
    for (t, y) in t_ref.iter().zip(&y_ref) {
        let ours = sol.sol(*t);
        for i in 0..4 {
            worst = worst.max((ours[i] - y[i]).abs());
        }
    }
    let (n_ours, n_ref) = (sol.t.len(), t_ref.len());
    let (nfev_ours, nfev_ref) = (sol.nfev as i64, reference["nfev"].as_i64().unwrap());
    eprintln!("{name}: max |x - x_solve_ivp| = {worst:.3e}; steps {n_ours} vs {n_ref}; nfev {nfev_ours} vs {nfev_ref}");
    assert!(worst < 1e-5, "{name}: trajectory differs from solve_ivp by {worst:e}");
    // Same method, same step-size control: the accepted-step counts agree (allow a
    // couple of steps for decisions at the tolerance boundary flipped by rounding).
    assert!((n_ours as i64 - n_ref as i64).abs() <= 2, "{name}: {n_ours} steps vs solve_ivp's {n_ref}");
    assert!((nfev_ours - nfev_ref).abs() <= 12, "{name}: nfev {nfev_ours} vs {nfev_ref}");
    // And the reported points themselves (not only the interpolant).
    let y_end = sol.final_state();
    let r_end = y_ref.last().unwrap();
    assert!((0..4).all(|i| (y_end[i] - r_end[i]).abs() < 1e-5), "{name}: final state {y_end} vs {r_end:?}");
}

#[test]
fn closed_loop_and_passive_rk45_match_solve_ivp() {
    let p = AcrobotParams::default();
    let q = Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 1.0, 1.0));
    let pi = std::f64::consts::PI;
    let runs = [
        (State::new(pi + 0.1, -0.1, 0.0, 0.0), None, 10.0),
        (State::new(pi - 0.2, 0.2, 0.1, -0.1), None, 10.0),
        // Saturated at 5 N·m this start is lost (|K| ~ 200): a chaotic fall, still a
        // fair integrator comparison.
        (State::new(pi - 0.2, 0.2, 0.1, -0.1), Some(5.0), 10.0),
    ];
    for (x0, u_max, t_end) in runs {
        let req = json!({
            "params": params_json(&p),
            "closed_loop": {"x0": x0.as_slice(), "T": t_end, "q": q_rows(&q), "r": 1.0, "u_max": u_max},
        });
        let peer = run_peer("lqr_control.py", &[], Some(&req.to_string()));
        let ctrl = LqrController::upright(&p, &q, 1.0, u_max).unwrap();
        let k_ref = mat(&json!([peer["closed_loop"]["K"].clone()]));
        assert!(rel(&dm(&ctrl.k), &k_ref) < 1e-8);
        let f = move |_t: f64, x: &State| dynamics(&p, x, ctrl.law(x));
        compare_with_solve_ivp(
            &format!("closed loop x0 = {x0:?}, u_max = {u_max:?}"),
            f,
            x0,
            t_end,
            &peer["closed_loop"],
        );

        // simulate_continuous is the same integration (every accepted step reported).
        let traj = simulate_continuous(&p, |_t, x| ctrl.law(x), &x0, t_end, Rk45Options::course()).unwrap();
        let t_ref: Vec<f64> = serde_json::from_value(peer["closed_loop"]["t"].clone()).unwrap();
        assert!((traj.t.len() as i64 - t_ref.len() as i64).abs() <= 2);
        let err = acrobot_sim::metrics::state_error(traj.final_state().unwrap(), &upright());
        if u_max.is_none() {
            assert!(err.norm() < 1e-4, "LQR did not settle: {err}");
        }
    }

    let x0 = State::new(0.3, 0.4, 0.0, 0.0);
    let req = json!({"params": params_json(&p), "passive": {"x0": x0.as_slice(), "T": 5.0}});
    let peer = run_peer("lqr_control.py", &[], Some(&req.to_string()));
    compare_with_solve_ivp(
        "passive x0 = [0.3, 0.4, 0, 0]",
        move |_t, x: &State| dynamics(&p, x, 0.0),
        x0,
        5.0,
        &peer["passive"],
    );
}

#[test]
fn gymnasium_preset_matches_acrobot_v1() {
    let p = AcrobotParams::gymnasium();
    let mut rng = Rng(3);
    let states: Vec<[f64; 5]> = (0..30)
        .map(|_| {
            [
                rng.range(-3.2, 3.2),
                rng.range(-3.2, 3.2),
                rng.range(-12.0, 12.0),
                rng.range(-28.0, 28.0),
                rng.range(-1.0, 1.0),
            ]
        })
        .collect();
    let q = Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 1.0, 1.0));
    let req = json!({"params": params_json(&p), "gym_states": states, "cases": [{"q": q_rows(&q), "r": 1.0}]});
    let peer = run_peer("lqr_control.py", &[], Some(&req.to_string()));
    assert_eq!(peer["gym_g"].as_f64().unwrap(), p.g);
    let gp = &peer["gym_params"];
    for (name, ours) in [
        ("m1", p.m1),
        ("m2", p.m2),
        ("l1", p.l1),
        ("l2", p.l2),
        ("lc1", p.lc1),
        ("lc2", p.lc2),
        ("I", p.i1),
        ("I", p.i2),
    ] {
        assert_eq!(gp[name].as_f64().unwrap(), ours, "Acrobot-v1 {name}");
    }
    for (s, d) in states.iter().zip(peer["gym_dsdt"].as_array().unwrap()) {
        let ours = dynamics(&p, &State::new(s[0], s[1], s[2], s[3]), s[4]);
        let d: Vec<f64> = serde_json::from_value(d.clone()).unwrap();
        for i in 0..4 {
            assert!(
                (ours[i] - d[i]).abs() <= 1e-12 * d[i].abs().max(1.0),
                "state {s:?} component {i}: {} vs {}",
                ours[i],
                d[i]
            );
        }
    }
    // The LQR of the g = 9.8 plant against python-control on that plant.
    let (ctrl, sol) = LqrController::upright_with_solution(&p, &q, 1.0, None).unwrap();
    let c = &peer["cases"][0];
    assert!(rel(&dm(&ctrl.k), &mat(&c["K"])) < 1e-8);
    assert!(rel(&dm(&sol.s), &mat(&c["S"])) < 1e-8);
    // g differs, so the course and Gymnasium gains differ visibly.
    let course = LqrController::upright(&AcrobotParams::default(), &q, 1.0, None).unwrap();
    assert!((course.k - ctrl.k).norm() > 1e-3);
    // Sanity of the closed loop on this preset.
    assert!(sorted_eigenvalues(&(linearize(&p, &upright(), 0.0).a - linearize(&p, &upright(), 0.0).b * ctrl.k))
        .iter()
        .all(|e| e.re < 0.0));
}
