//! Issue 4: the hybrid MPC swing-up → saturated LQR from the hanging-down state.
//!
//! The switching level comes from the library's simulation estimate of the saturated
//! LQR's basin (not a typed-in number); the run must swing up, switch into
//! `stabilize` and stay in the course's upright region for ≥ 10 s after the switch.
//! The LQR's gain is checked against python-control elsewhere (tests/tests/lqr_*);
//! here the reference is the physical outcome on the nonlinear plant.

use acrobot_control::hybrid::{estimate_basin, BasinSettings, HybridController, Mode, Switcher, SwitcherSettings};
use acrobot_control::lqr::LqrController;
use acrobot_control::mpc::{MpcSettings, MpcTracker};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::metrics::{state_error, UprightRegion};
use acrobot_sim::model::upright;
use acrobot_sim::{simulate_sampled, Controller, Integrator, Plant, SampledOptions, State};
use tests::peer::swingup_reference_file as reference_file;

#[test]
fn swings_up_switches_where_the_basin_estimate_says_and_stays_upright() {
    let traj = ReferenceTrajectory::load(&reference_file()).unwrap();
    let reference = Reference::new(&traj).unwrap();
    let p = traj.params;
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 }).unwrap();
    let q = acrobot_control::lqr::diag_q(&[10.0, 10.0, 1.0, 1.0]).expect("positive weights");
    let (mut lqr, sol) = LqrController::upright_with_solution(&p, &q, 1.0, Some(5.0)).unwrap();

    // Basin of the saturated LQR: the course region is mostly NOT safe.
    let basin = estimate_basin(
        &plant,
        &mut lqr,
        &UprightRegion::default(),
        &upright(),
        &sol.s,
        150,
        7,
        &BasinSettings::default(),
    )
    .unwrap();
    eprintln!(
        "basin: region {:.3}, quarter {:.3}, level {:.3}",
        basin.fraction_region, basin.fraction_quarter, basin.level
    );
    assert!(basin.fraction_region < 0.5, "the saturated LQR should not capture most of the course region");
    assert!(basin.fraction_quarter > basin.fraction_region);
    assert!(basin.min_failed_v.is_finite() && basin.level < basin.min_failed_v);
    // Every sample below the level was captured (that is what the level means).
    assert!(basin
        .samples_region
        .iter()
        .chain(&basin.samples_quarter)
        .filter(|s| s.v <= basin.level)
        .all(|s| s.captured));

    // Generous time cap: behaviour, not speed, is tested (a loaded machine must not turn slow solves into fallbacks).
    let mpc = MpcTracker::new(reference.clone(), MpcSettings { max_time_s: 5.0, ..Default::default() }).unwrap();
    let switcher = Switcher::new(SwitcherSettings::new(sol.s, basin.level)).unwrap();
    let mut hybrid = HybridController::new(switcher, mpc, lqr, 5.0).unwrap();
    let run = simulate_sampled(&plant, &mut hybrid, &State::zeros(), &SampledOptions::new(0.02, 16.0).with_u_max(5.0))
        .unwrap();

    let events = hybrid.events().to_vec();
    eprintln!("events {events:?}");
    assert_eq!(events.first().map(|e| e.mode), Some(Mode::Stabilize), "never switched to the LQR");
    let ts = events[0].t;
    assert_eq!(events.len(), 1, "chattered: {events:?}");
    assert!(ts < 6.0, "switch at {ts} s");
    let region = UprightRegion::default();
    let k0 = run.t.iter().position(|t| *t >= ts).unwrap();
    assert!(run.x[k0..].iter().all(|x| region.contains(x)), "left the upright region after the switch");
    assert!(run.t.last().unwrap() - ts >= 10.0);
    assert!(state_error(run.final_state().unwrap(), &upright()).norm() < 1e-3);
    // Modes reported per step match the events; torque saturated at ±5.
    assert!(run.controls[..k0].iter().all(|c| c.mode == acrobot_sim::Mode::Swingup));
    assert!(run.controls[k0..].iter().all(|c| c.mode == acrobot_sim::Mode::Stabilize));
    assert!(run.u.iter().all(|u| u.abs() <= 5.0));
    // At the switch the state satisfied both the gate and the inner level.
    assert!(region.contains(&run.x[k0]));

    // reset() forgets modes and events: a second run reproduces the first (bit for bit
    // when no QP hit the wall-clock time cap in either run; the cap makes it timing-dependent).
    hybrid.reset();
    assert!(hybrid.events().is_empty());
    let again =
        simulate_sampled(&plant, &mut hybrid, &State::zeros(), &SampledOptions::new(0.02, 16.0).with_u_max(5.0))
            .unwrap();
    assert_eq!(hybrid.events(), &events[..]);
    let all_ok = |r: &acrobot_sim::Trajectory| r.controls.iter().all(|c| c.status.is_ok());
    if all_ok(&run) && all_ok(&again) {
        assert_eq!(again.u, run.u);
    }
}

#[test]
fn a_hybrid_fed_garbage_stays_finite_and_the_switcher_ignores_it() {
    let traj = ReferenceTrajectory::load(&reference_file()).unwrap();
    let reference = Reference::new(&traj).unwrap();
    let p = traj.params;
    let q = acrobot_control::lqr::diag_q(&[10.0, 10.0, 1.0, 1.0]).expect("positive weights");
    let (lqr, sol) = LqrController::upright_with_solution(&p, &q, 1.0, Some(5.0)).unwrap();
    let mpc = MpcTracker::new(reference, MpcSettings::default()).unwrap();
    let mut h =
        HybridController::new(Switcher::new(SwitcherSettings::new(sol.s, 1.0)).unwrap(), mpc, lqr, 5.0).unwrap();
    let c = h.control(0.0, &State::new(f64::NAN, 0.0, f64::INFINITY, 0.0));
    assert!(c.u.is_finite() && c.u.abs() <= 5.0);
    assert!(!c.status.is_ok());
    assert!(h.events().is_empty());
    assert!(HybridController::new(
        Switcher::new(SwitcherSettings::new(sol.s, 1.0)).unwrap(),
        acrobot_sim::ZeroTorque,
        lqr,
        f64::NAN
    )
    .is_err());
}
