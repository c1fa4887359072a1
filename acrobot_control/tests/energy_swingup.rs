//! The energy-shaping + PFL swing-up (`acrobot_control::energy`) in the sampled-data
//! loop: Plant RK4 (10 substeps), period 0.02 s, |u| ≤ 5, 30 s, course model.
//! Swing-up only (no balancing controller): the run passes through the course's
//! capture region; it does not stay there.

use acrobot_control::energy::{EnergySettings, EnergySwingUp};
use acrobot_sim::metrics::{state_error, UprightRegion};
use acrobot_sim::model::{hanging_down, upright, State};
use acrobot_sim::simulate::{simulate_sampled, Integrator, Plant, SampledOptions, Trajectory};
use acrobot_sim::AcrobotParams;

struct Summary {
    /// First time in the course region |wrap(θ1 − π)| < 0.25, |θ2| < 0.5, |ω1| < 1, |ω2| < 1.
    first_in_region: Option<f64>,
    /// min_t ‖wrap(x(t) − x*)‖₂ and when.
    min_distance: (f64, f64),
    /// |Ẽ| at the start, and its mean over the last 10 s.
    e_start: f64,
    e_mean_late: f64,
}

fn run(settings: EnergySettings, x0: &State) -> (Trajectory, Summary) {
    let p = AcrobotParams::default();
    let mut c = EnergySwingUp::new(p, settings).unwrap();
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 }).unwrap();
    let opts = SampledOptions::new(0.02, 30.0).with_u_max(5.0);
    let run = simulate_sampled(&plant, &mut c, x0, &opts).expect("closed loop runs");
    assert!(run.u.iter().all(|u| u.is_finite() && u.abs() <= 5.0));
    assert!(run.controls.iter().all(|c| c.status.is_ok()));
    let region = UprightRegion::default();
    let first_in_region = run.x.iter().position(|x| region.contains(x)).map(|k| run.t[k]);
    let min_distance = run
        .x
        .iter()
        .zip(&run.t)
        .map(|(x, t)| (state_error(x, &upright()).norm(), *t))
        .fold((f64::INFINITY, 0.0), |m, d| if d.0 < m.0 { d } else { m });
    let e: Vec<f64> = run.x.iter().map(|x| c.energy_error(x).abs()).collect();
    let late = &e[e.len() - 500..];
    let e_mean_late = late.iter().sum::<f64>() / late.len() as f64;
    let summary = Summary { first_in_region, min_distance, e_start: e[0], e_mean_late };
    eprintln!(
        "x0 = {:?}, k_e {} k_p {} k_d {}: first in region {:?} s, min ‖wrap(x − x*)‖ {:.3} at t = {:.2} s, \
         |E − E*| {:.2} J at start, mean over the last 10 s {:.3} J",
        x0.as_slice(),
        settings.k_e,
        settings.k_p,
        settings.k_d,
        summary.first_in_region,
        summary.min_distance.0,
        summary.min_distance.1,
        summary.e_start,
        summary.e_mean_late
    );
    (run, summary)
}

#[test]
fn swings_from_hanging_down_into_the_capture_region() {
    // Exactly hanging at rest: the kick of the default settings leaves the equilibrium.
    // Also a small perturbation of θ1 (no kick needed there).
    for x0 in [hanging_down(), State::new(0.05, 0.0, 0.0, 0.0)] {
        let (_, s) = run(EnergySettings::default(), &x0);
        assert!(s.first_in_region.is_some(), "never entered the capture region from {x0:?}");
        assert!(s.e_mean_late < 0.05 * s.e_start, "energy error did not shrink: {} -> {}", s.e_start, s.e_mean_late);
    }
}

/// Without the kick the law returns exactly u = 0 at hanging rest (unit test in the
/// module), but the plant is not exactly at rest there: the notebook dynamics evaluate
/// cos(θ1 − π/2) = cos(−π/2) ≈ 6.1e-17, not 0, and the law's negative damping near
/// rest (u_e ≈ 2 k_e E* ω2) amplifies that rounding. Recorded, not asserted.
#[test]
fn without_the_kick_rounding_alone_leaves_rest() {
    let (run, s) = run(EnergySettings { kick_torque: 0.0, ..EnergySettings::default() }, &hanging_down());
    let left = run.x.iter().position(|x| x.amax() > 1e-3).map(|k| run.t[k]);
    eprintln!("no kick: |x| first exceeds 1e-3 at {left:?} s; enters the region: {}", s.first_in_region.is_some());
    assert_eq!(run.u[0], 0.0);
}

/// Drake's gains (k_e = 5, k_p = 50, k_d = 5, tuned there for |u| ≤ 20 and Drake's
/// Acrobot) with |u| ≤ 5 on the course model: recorded, not asserted.
#[test]
fn drake_gains_at_five_newton_metres_are_recorded() {
    let (_, s) = run(EnergySettings::drake(5.0), &State::new(0.05, 0.0, 0.0, 0.0));
    eprintln!("Drake gains, |u| <= 5: enters the region: {}", s.first_in_region.is_some());
}
