//! TVLQR along the shipped swing-up in the sampled-data loop: Plant RK4 (10 substeps),
//! period 0.02 s, |u| ≤ 5, 30 s from hanging down, on the nominal plant and with m2
//! off by +10 %.

use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_control::tvlqr::{TvlqrController, TvlqrSettings};
use acrobot_sim::metrics::state_error;
use acrobot_sim::model::{hanging_down, upright, State};
use acrobot_sim::simulate::{simulate_sampled, Integrator, Plant, SampledOptions, Trajectory};
use acrobot_sim::AcrobotParams;
use tests::peer::swingup_reference_file;

/// |wrap(x − x*)| within (0.1, 0.1, 0.5, 0.5).
fn near_upright(x: &State) -> bool {
    let e = state_error(x, &upright());
    e[0].abs() < 0.1 && e[1].abs() < 0.1 && e[2].abs() < 0.5 && e[3].abs() < 0.5
}

fn run(params: AcrobotParams, settings: TvlqrSettings) -> (Trajectory, TvlqrController) {
    let traj = ReferenceTrajectory::load(&swingup_reference_file()).expect("swing-up reference loads");
    let mut ctrl = TvlqrController::new(Reference::new(&traj).unwrap(), settings).expect("TVLQR solves");
    let plant = Plant::new(params, Integrator::Rk4 { substeps: 10 }).unwrap();
    let opts = SampledOptions::new(0.02, 30.0).with_u_max(5.0);
    let run = simulate_sampled(&plant, &mut ctrl, &hanging_down(), &opts).expect("closed loop runs");
    (run, ctrl)
}

fn report(label: &str, run: &Trajectory, ctrl: &TvlqrController) -> bool {
    let xf = *run.final_state().unwrap();
    let ef = state_error(&xf, &upright());
    let reference = ctrl.reference();
    let t_end = reference.t_end();
    let k_end = (t_end / 0.02).round() as usize;
    let track = (0..=k_end).map(|k| state_error(&run.x[k], &reference.x(run.t[k])).norm()).fold(0.0, f64::max);
    let e_end = state_error(&run.x[k_end], &upright());
    eprintln!(
        "{label}: max ‖x − x_ref‖ on [0, T] {track:.3e}; \
         at T = {t_end}: wrap(x − x*) = [{:.2e}, {:.2e}, {:.2e}, {:.2e}]; \
         after 30 s: [{:.2e}, {:.2e}, {:.2e}, {:.2e}] -> within (0.1, 0.1, 0.5, 0.5): {}; peak |u| {:.2}",
        e_end[0],
        e_end[1],
        e_end[2],
        e_end[3],
        ef[0],
        ef[1],
        ef[2],
        ef[3],
        near_upright(&xf),
        run.peak_abs_u()
    );
    assert!(run.u.iter().all(|u| u.is_finite() && u.abs() <= 5.0));
    assert!(run.controls.iter().all(|c| c.status.is_ok()));
    near_upright(&xf)
}

#[test]
fn nominal_plant_swings_up_and_balances() {
    let (run, ctrl) = run(AcrobotParams::default(), TvlqrSettings::default());
    assert!(report("nominal", &run, &ctrl), "nominal plant does not end near upright");
}

/// m2 ×1.1: recorded, not asserted (see the report printed by the test).
#[test]
fn m2_plus_10_percent_is_recorded() {
    let (run, ctrl) = run(AcrobotParams::default().with_m2_scaled(1.1), TvlqrSettings::default());
    let ok = report("m2 x1.1", &run, &ctrl);
    eprintln!("m2 x1.1 ends near upright: {ok}");
}
