//! The robust TVLQR hybrid (`tvlqr-lqr`): perturbed nominal starts, and the disturbances it
//! was built for (measured before these assertions were written; see the report of the
//! `robust-hybrid` branch for the protocol scores).

use acrobot_study::robustness::ModelParam;
use acrobot_study::{run_batch, run_one, ControllerKind, Design, Disturbances, Scenario};

#[test]
fn tvlqr_hybrid_succeeds_from_20_perturbed_starts() {
    let d = Design::default_for(ControllerKind::TvlqrLqr).unwrap();
    let b = run_batch(&d, &Scenario::default(), 20, 1).unwrap();
    let failed: Vec<usize> = b.runs.iter().filter(|r| !r.metrics.success).map(|r| r.run).collect();
    assert_eq!(b.summary.successes, 20, "failed runs {failed:?}");
}

#[test]
fn tvlqr_hybrid_rides_out_velocity_noise_and_model_error() {
    let d = Design::default_for(ControllerKind::TvlqrLqr).unwrap();
    // The protocol's largest velocity noise (σ = 0.5 rad/s): the estimator ignores it.
    let disturbances = Disturbances { velocity_noise: 0.5, ..Default::default() };
    let noisy = Scenario { disturbances, ..Default::default() };
    let r = run_one(&d, &noisy, &d.nominal_start(), 0, 0).unwrap();
    assert!(r.metrics.success, "{:?}", r.metrics.verdict);
    // 5 % heavier second link: tracked (0.75 N·m of torque margin).
    let heavy = Scenario { plant: Some(ModelParam::M2.apply(&d.model(), 1.05)), ..Default::default() };
    assert!(run_one(&d, &heavy, &d.nominal_start(), 0, 0).unwrap().metrics.success);
    // 25 % heavier: the tracker loses the reference and the energy fallback does not capture
    // within 30 s (the energy law regulates the model's energy, not the plant's).
    let heavier = Scenario { plant: Some(ModelParam::M2.apply(&d.model(), 1.25)), ..Default::default() };
    assert!(!run_one(&d, &heavier, &d.nominal_start(), 0, 0).unwrap().metrics.success);
}
