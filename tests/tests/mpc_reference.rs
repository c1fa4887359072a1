//! Issue 4: the LTV-MPC tracker against an independent nonlinear MPC
//! (peers/mpc_casadi.py: CasADi + IPOPT multiple shooting, scipy plant), same
//! reference, horizon, weights, terminal weight and period.
//!
//! The reference is the swing-up optimizer's committed
//! `trajectories/swingup_T5_N100.json`; when that file is absent the peer's own
//! CasADi swing-up OCP is used (generated once and cached under `target/`).

use acrobot_control::lqr::LqrController;
use acrobot_control::mpc::{MpcSettings, MpcTracker, Terminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::controller::SolverStatus;
use acrobot_sim::metrics::state_error;
use acrobot_sim::{simulate_sampled, Integrator, Plant, SampledOptions};
use serde_json::json;
use tests::peer::{run_peer, swingup_reference_file as reference_file};

#[test]
fn final_tracking_error_is_no_worse_than_the_casadi_nonlinear_mpc() {
    let path = reference_file();
    let traj = ReferenceTrajectory::load(&path).unwrap();
    let reference = Reference::new(&traj).unwrap();
    let p = traj.params;
    let q = acrobot_control::lqr::diag_q(&[10.0, 10.0, 1.0, 1.0]).expect("positive weights");
    let r = 0.1;
    let (_, lqr) = LqrController::upright_with_solution(&p, &q, r, Some(5.0)).unwrap();
    let settings = MpcSettings {
        horizon: 20,
        period: 0.02,
        q,
        r,
        terminal: Terminal::Fixed { p: lqr.s },
        u_max: 5.0,
        max_time_s: 5.0,
        ..Default::default()
    };
    // (generous time cap: this test is about accuracy; the real-time cap is exercised in mpc_realtime and the benches)
    let duration = reference.t_end() - reference.t_start();

    let mut mpc = MpcTracker::new(reference.clone(), settings.clone()).unwrap();
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 }).unwrap();
    let run = simulate_sampled(
        &plant,
        &mut mpc,
        &reference.x(reference.t_start()),
        &SampledOptions::new(0.02, duration).with_u_max(5.0),
    )
    .unwrap();
    let ours = state_error(run.final_state().unwrap(), &reference.x(*run.t.last().unwrap())).norm();
    let failed = run.controls.iter().filter(|c| !c.status.is_ok()).count();

    let q_rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| q[(i, j)]).collect()).collect();
    let req = json!({
        "reference": serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&path).unwrap()).unwrap(),
        "horizon": 20, "period": 0.02, "q": q_rows, "r": r, "u_max": 5.0, "duration": duration,
    });
    let peer = run_peer("mpc_casadi.py", &["track".into()], Some(&req.to_string()));
    let peer_final = peer["final_error"].as_f64().unwrap();
    // The peer's own CARE solution (scipy) is the terminal weight it used; ours comes from acrobot_control::lqr.
    let peer_p = &peer["p"];
    let mut p_diff: f64 = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            p_diff = p_diff.max((peer_p[i][j].as_f64().unwrap() - lqr.s[(i, j)]).abs() / (1.0 + lqr.s[(i, j)].abs()));
        }
    }
    eprintln!(
        "reference {}: ours final error {ours:.3e} ({failed} non-ok QP steps), peer final error {peer_final:.3e}, peer max tracking error {}, peer solve time {}",
        path.display(),
        peer["max_tracking_error"],
        peer["solve_time_s"]
    );
    assert!(p_diff < 1e-6, "terminal weights differ between the peer (scipy CARE) and acrobot_control::lqr: {p_diff}");
    assert!(ours <= peer_final.max(1e-3), "our final tracking error {ours:.3e} > max(1e-3, peer {peer_final:.3e})");
    assert!(run.controls.iter().all(|c| c.u.abs() <= 5.0));
    assert!(run.controls.iter().filter(|c| c.status == SolverStatus::Solved).count() > run.controls.len() * 9 / 10);
}
