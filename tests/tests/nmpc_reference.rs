//! Issue 13: the RTI NMPC (`acrobot_control::nmpc`) against CasADi + IPOPT
//! (`peers/mpc_casadi.py`: the same NLP written again in CasADi — dynamics from the course
//! notebook, x_ref by solve_ivp from the left knot, RK4 shooting — solved by IPOPT).
//!
//! * Converged: the RTI iterated at a fixed (t, x̂) (`solve_to_convergence`, a Gauss–Newton SQP)
//!   must reach IPOPT's optimal input sequence (`mpc_casadi.py solve`, tol 1e-12), mid-swing with
//!   the torque bound active (terminal weight: our TVLQR S(τ_N), passed to the peer — the TVLQR S
//!   itself is checked against scipy in `tvlqr_reference.rs`) and past the reference's end (the
//!   peer computes its own terminal weight, scipy's CARE).
//! * Closed loop: one RTI per period on the T = 5 s swing-up against the peer's fully converged
//!   NMPC per period (`mpc_casadi.py track`, same horizon, weights, fixed terminal weight).

use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_control::nmpc::{NmpcController, NmpcSettings, NmpcTerminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::metrics::state_error;
use acrobot_sim::{simulate_sampled, Integrator, Plant, SampledOptions, State};
use nalgebra::Matrix4;
use serde_json::{json, Value};
use tests::peer::{run_peer, swingup_reference_file, workspace_root};

fn rows(m: &Matrix4<f64>) -> Vec<Vec<f64>> {
    (0..4).map(|i| (0..4).map(|j| m[(i, j)]).collect()).collect()
}

fn load(path: &std::path::Path) -> (Value, Reference) {
    let text = std::fs::read_to_string(path).unwrap();
    let traj = ReferenceTrajectory::from_json_str(&text, &path.display().to_string()).unwrap();
    (serde_json::from_str(&text).unwrap(), Reference::new(&traj).unwrap())
}

/// Converge the RTI at (t0, x0), solve the same problem with the peer, compare the inputs.
/// `pass_p`: give the peer our terminal weight (else it computes the upright CARE solution).
fn converged_case(t0: f64, dx: [f64; 4], pass_p: bool) -> (f64, f64, usize) {
    let path = workspace_root().join("trajectories/swingup_T7_N140_u4.25.json");
    let (json_ref, reference) = load(&path);
    let settings = NmpcSettings { max_qp_iter: 200, ..NmpcSettings::default() };
    let mut nmpc = NmpcController::new(reference.clone(), settings.clone()).unwrap();
    let x0 = reference.x(t0) + State::from(dx);
    let conv = nmpc.solve_to_convergence(t0, &x0, 100, 1e-11);
    assert!(conv.converged, "RTI did not converge at t0 = {t0}: {conv:?}");
    let p = *nmpc.terminal_weight();
    let req = json!({
        "reference": json_ref, "horizon": settings.horizon, "period": settings.period,
        "substeps": settings.substeps, "q": rows(&settings.q), "r": settings.r, "u_max": settings.u_max,
        "t0": t0, "x0": x0.as_slice(), "p": if pass_p { json!(rows(&p)) } else { Value::Null },
    });
    let peer = run_peer("mpc_casadi.py", &["solve".into()], Some(&req.to_string()));
    assert_eq!(peer["status"], "Solve_Succeeded", "peer: {peer}");
    let peer_u: Vec<f64> = peer["u"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let (ours, _) = nmpc.plan();
    let du = ours.iter().zip(&peer_u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let at_bound = ours.iter().filter(|u| (u.abs() - settings.u_max).abs() < 1e-9).count();
    let mut p_diff: f64 = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            let theirs = peer["p"][i][j].as_f64().unwrap();
            p_diff = p_diff.max((theirs - p[(i, j)]).abs() / (1.0 + p[(i, j)].abs()));
        }
    }
    eprintln!(
        "t0 = {t0}: RTI converged in {} iterations (last step {:.1e}); max |u − u_ipopt| = {du:.2e}, \
         {at_bound} inputs at the bound, terminal weight rel. diff {p_diff:.1e}, IPOPT {} iterations",
        conv.iterations, conv.last_step, peer["iterations"]
    );
    (du, p_diff, at_bound)
}

#[test]
fn converged_rti_matches_ipopt_mid_swing_with_the_bound_active() {
    let (du, _, at_bound) = converged_case(3.0, [0.3, -0.3, 1.0, -1.0], true);
    assert!(at_bound >= 1, "the case should have an active torque bound");
    assert!(du < 1e-6, "converged RTI inputs differ from IPOPT's by {du:e}");
}

#[test]
fn converged_rti_matches_ipopt_past_the_reference_end_with_the_peers_own_terminal_weight() {
    let (du, p_diff, _) = converged_case(7.5, [0.05, -0.05, 0.1, -0.1], false);
    assert!(p_diff < 1e-6, "our terminal weight (upright LQR S) differs from scipy's CARE: {p_diff:e}");
    assert!(du < 1e-6, "converged RTI inputs differ from IPOPT's by {du:e}");
}

#[test]
fn closed_loop_rti_tracks_like_the_converged_casadi_nmpc() {
    let path = swingup_reference_file();
    let (json_ref, reference) = load(&path);
    let p = *reference.params();
    let q = diag_q(&[10.0, 10.0, 1.0, 1.0]).unwrap();
    let r = 0.1;
    let (_, lqr) = LqrController::upright_with_solution(&p, &q, r, Some(5.0)).unwrap();
    let settings = NmpcSettings { q, r, terminal: NmpcTerminal::Fixed { p: lqr.s }, ..NmpcSettings::default() };
    let duration = reference.t_end() - reference.t_start();
    let mut nmpc = NmpcController::new(reference.clone(), settings.clone()).unwrap();
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 }).unwrap();
    let opts = SampledOptions::new(settings.period, duration).with_u_max(5.0);
    let run = simulate_sampled(&plant, &mut nmpc, &reference.x(reference.t_start()), &opts).unwrap();
    let ours = state_error(run.final_state().unwrap(), &reference.x(*run.t.last().unwrap())).norm();
    let req = json!({
        "reference": json_ref, "horizon": settings.horizon, "period": settings.period, "substeps": settings.substeps,
        "q": rows(&q), "r": r, "u_max": 5.0, "duration": duration, "p": rows(&lqr.s),
    });
    let peer = run_peer("mpc_casadi.py", &["track".into()], Some(&req.to_string()));
    let peer_final = peer["final_error"].as_f64().unwrap();
    let peer_energy = peer["energy"].as_f64().unwrap();
    let energy: f64 = run.controls.iter().map(|c| c.u * c.u * settings.period).sum();
    let stats = *nmpc.stats();
    eprintln!(
        "closed loop: RTI final error {ours:.3e}, energy {energy:.4}, {} fallbacks; CasADi NMPC final error \
         {peer_final:.3e}, energy {peer_energy:.4}, statuses {}, solve time {}",
        stats.fallbacks, peer["statuses"], peer["solve_time_s"]
    );
    assert_eq!(stats.fallbacks, 0);
    assert!(run.controls.iter().all(|c| c.u.is_finite() && c.u.abs() <= 5.0));
    assert!(ours <= (2.0 * peer_final).max(1e-3), "RTI final error {ours:.3e} vs converged NMPC {peer_final:.3e}");
    assert!((energy - peer_energy).abs() <= 0.01 * peer_energy, "energy {energy} vs peer {peer_energy}");
}
