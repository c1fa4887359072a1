//! The TVLQR gains (`acrobot_control::tvlqr`) against an independent reference
//! (`peers/tvlqr_scipy.py`): the same trajectory file, the same interpolation of the
//! reference (u_ref by the file's hold, x_ref the model's flow from the left knot),
//! A(t), B(t) by CasADi's exact derivatives of the notebook dynamics, the Riccati ODE
//! integrated backward by scipy `solve_ivp` (DOP853, rtol 1e-12) from the scipy CARE
//! solution at upright.

use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_control::tvlqr::{TvlqrController, TvlqrSettings};
use nalgebra::{Matrix4, RowVector4};
use serde_json::json;
use tests::peer::{run_peer, swingup_reference_file};

fn rows(m: &Matrix4<f64>) -> Vec<Vec<f64>> {
    (0..4).map(|i| (0..4).map(|j| m[(i, j)]).collect()).collect()
}

fn row4(v: &serde_json::Value) -> RowVector4<f64> {
    let r: Vec<f64> = serde_json::from_value(v.clone()).expect("a row of 4");
    RowVector4::new(r[0], r[1], r[2], r[3])
}

fn rel(ours: &RowVector4<f64>, reference: &RowVector4<f64>) -> f64 {
    (ours - reference).norm() / reference.norm()
}

#[test]
fn tvlqr_gains_match_scipy_riccati_integration() {
    let path = swingup_reference_file();
    let traj = ReferenceTrajectory::load(&path).expect("swing-up reference loads");
    let reference = Reference::new(&traj).expect("reference interpolants");
    let d = TvlqrSettings::default();
    // The default (R = 1, 20 RK4 steps per knot interval), R = 0.1, and 80 steps (RK4 convergence).
    for settings in
        [d.clone(), TvlqrSettings { r: 0.1, ..d.clone() }, TvlqrSettings { steps_per_interval: 80, ..d.clone() }]
    {
        let ctrl = TvlqrController::new(reference.clone(), settings.clone()).expect("TVLQR solves");
        let gains = ctrl.gains();
        // Grid points: every 5th knot, and interior grid points (7 of 20 steps into an interval).
        let m = settings.steps_per_interval;
        let picked = |j: &usize| j.is_multiple_of(5 * m) || j % (5 * m) == 3 * m + 7;
        let on_grid: Vec<f64> = (0..gains.t.len()).filter(picked).map(|j| gains.t[j]).collect();
        // Off the grid (linear interpolation of K between grid points): mid-step times.
        let mid = |j: usize| 0.5 * (gains.t[j] + gains.t[j + 1]);
        let off_grid: Vec<f64> = (0..gains.t.len() - 1).step_by(97).map(mid).collect();
        let times: Vec<f64> = on_grid.iter().chain(&off_grid).copied().collect();
        let req = json!({"trajectory": path, "q": rows(&settings.q), "r": settings.r, "times": times});
        let peer = run_peer("tvlqr_scipy.py", &[], Some(&req.to_string()));

        // Terminal cost: our CARE solution against scipy's.
        let s_f: Vec<Vec<f64>> = serde_json::from_value(peer["S_f"].clone()).unwrap();
        let s_f = Matrix4::from_fn(|i, j| s_f[i][j]);
        let s_rel = (ctrl.upright_lqr().s - s_f).norm() / s_f.norm();
        assert!(s_rel < 1e-9, "S_f relative difference {s_rel:e}");
        let k_f = row4(&peer["K_f"]);
        assert!(rel(&ctrl.gain(traj.t[traj.t.len() - 1] + 1.0), &k_f) < 1e-9);

        let k_peer = peer["K"].as_array().expect("K list");
        let (mut worst_on, mut worst_off) = ((0.0_f64, 0.0), (0.0_f64, 0.0));
        for (i, &t) in times.iter().enumerate() {
            let ours = gains.gain(t);
            let e = rel(&ours, &row4(&k_peer[i]));
            let slot = if i < on_grid.len() { &mut worst_on } else { &mut worst_off };
            if e > slot.0 {
                *slot = (e, t);
            }
        }
        eprintln!(
            "R = {}, M = {m}: worst relative |K - K_scipy| on the grid {:.2e} (t = {:.4}), \
             between grid points {:.2e} (t = {:.4}); \
             ‖K(0)‖ = {:.3}, max ‖K‖ = {:.1}",
            settings.r,
            worst_on.0,
            worst_on.1,
            worst_off.0,
            worst_off.1,
            gains.k[0].norm(),
            gains.k.iter().map(|k| k.norm()).fold(0.0, f64::max)
        );
        assert!(worst_on.0 < 1e-6, "on-grid K differs from scipy by {:e} at t = {}", worst_on.0, worst_on.1);
        assert!(worst_off.0 < 1e-3, "interpolated K differs from scipy by {:e} at t = {}", worst_off.0, worst_off.1);
    }
}
