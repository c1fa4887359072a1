//! Where a hybrid hands over: the true states at which the switcher enters its stabilizing
//! mode, on plants and disturbances drawn from a training task's domain randomization
//! (issue 14). A balancing policy fine-tuned from these states starts its episodes where the
//! deployed swing-up really delivers the arm, on the kind of plant it will meet. The states at
//! which it falls back to the swing-up after a failed catch ([`Handover::Retry`]) are where a
//! swing-up policy has to try again, quickly.
//!
//! Run i starts from the i-th hanging-down start of [`perturbed`] (seed, ±`amplitude`) and
//! runs the design on the i-th draw of the randomization ([`Randomization::draw`] at full range
//! scale, one PCG64 stream of the seed): its plant parameters become the scenario's plant, its
//! velocity noise, torque noise, torque response and delay the scenario's disturbances. Every
//! entry into [`Mode::Stabilize`] of the run contributes the state of that sample, so a run
//! whose first handover fails and that swings up again gives its later handovers too (and every
//! entry into [`Mode::Swingup`] after the first sample, for [`Handover::Retry`]). Runs are
//! independent (their noise streams are (seed, i)) and run in parallel.

use acrobot_rl::randomize::Randomization;
use acrobot_sim::Mode;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::design::Design;
use crate::error::{non_negative, Result, StudyError};
use crate::runner::run_one;
use crate::scenario::{perturbed, Disturbances, Scenario};

/// Which switches [`handover_states`] records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handover {
    /// Swing-up → stabilize: where the balancer takes over.
    Catch,
    /// Stabilize → swing-up: where a failed catch gives the arm back to the swing-up.
    Retry,
}

/// The handover states of `n` runs of `design` (see the module docs); `randomization` None:
/// every run on the design's own model without disturbances.
pub fn handover_states(
    design: &Design,
    randomization: Option<&Randomization>,
    n: usize,
    seed: u64,
    amplitude: f64,
) -> Result<Vec<[f64; 4]>> {
    switch_states(design, randomization, n, seed, amplitude, Handover::Catch)
}

/// The states of `n` runs of `design` at its switches of kind `which` (see the module docs).
pub fn switch_states(
    design: &Design,
    randomization: Option<&Randomization>,
    n: usize,
    seed: u64,
    amplitude: f64,
    which: Handover,
) -> Result<Vec<[f64; 4]>> {
    non_negative("amplitude", amplitude)?;
    if !design.is_hybrid() {
        return Err(StudyError::bad("controller", "handover states need a hybrid (a swing-up and a balancer)"));
    }
    let starts = perturbed(&design.nominal_start(), n, seed, amplitude);
    let scenarios = scenarios(design, randomization, n, seed)?;
    let per_run: Vec<Vec<[f64; 4]>> = starts
        .par_iter()
        .zip(&scenarios)
        .enumerate()
        .map(|(i, (x0, s))| Ok(entries(&run_one(design, s, x0, seed, i)?.traj, which)))
        .collect::<Result<_>>()?;
    Ok(per_run.into_iter().flatten().collect())
}

/// The i-th scenario: the i-th draw of the randomization (the nominal scenario without one).
fn scenarios(design: &Design, randomization: Option<&Randomization>, n: usize, seed: u64) -> Result<Vec<Scenario>> {
    let Some(r) = randomization else { return Ok(vec![Scenario::default(); n]) };
    r.validate().map_err(|e| StudyError::bad("randomization", e.to_string()))?;
    let mut rng = Pcg64::seed_from_u64(seed);
    let model = design.model();
    Ok((0..n)
        .map(|_| {
            let d = r.draw(&model, 1.0, &mut rng);
            Scenario {
                plant: Some(d.params),
                disturbances: Disturbances {
                    velocity_noise: d.velocity_noise,
                    torque_noise: d.torque_noise,
                    torque_response: d.torque_response,
                    delay_s: d.delay_s,
                },
                ..Scenario::default()
            }
        })
        .collect())
}

/// The states of the samples at which the run enters the mode `which` switches to (the first
/// sample is no switch).
fn entries(traj: &acrobot_sim::Trajectory, which: Handover) -> Vec<[f64; 4]> {
    let target = match which {
        Handover::Catch => Mode::Stabilize,
        Handover::Retry => Mode::Swingup,
    };
    let mut previous = None;
    let mut out = vec![];
    for (c, x) in traj.controls.iter().zip(&traj.x) {
        if c.mode == target && previous.is_some_and(|p| p != target) {
            out.push((*x).into());
        }
        previous = Some(c.mode);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{LqrOptions, RlDesign, RlOptions};
    use crate::ControllerKind;
    use acrobot_sim::State;

    #[test]
    fn handovers_are_where_the_switcher_enters_stabilize_and_move_with_the_plant() {
        let d = Design::Rl(Box::new(RlDesign::of_kind(ControllerKind::RlDr, RlOptions::domain_randomized()).unwrap()));
        let nominal = handover_states(&d, None, 4, 3, 0.05).unwrap();
        assert!(nominal.len() >= 4, "every nominal run hands over at least once: {nominal:?}");
        let region = acrobot_sim::metrics::UprightRegion::default();
        assert!(nominal.iter().all(|x| region.contains(&State::from(*x))), "the switch is inside the region");
        // The same seed on randomized draws gives other handovers (other plants), and the same again.
        let r = Randomization { p_active: 1.0, ..Randomization::default() };
        let a = handover_states(&d, Some(&r), 4, 3, 0.05).unwrap();
        assert_eq!(a, handover_states(&d, Some(&r), 4, 3, 0.05).unwrap());
        assert_ne!(a, nominal);
        // Retries: where a failed catch falls back, outside the region; as many as the catches
        // that were not the last switch of their run.
        let retries = switch_states(&d, Some(&r), 4, 3, 0.05, Handover::Retry).unwrap();
        assert!(retries.len() < a.len() + 1 && retries.iter().all(|x| !region.contains(&State::from(*x))));
    }

    #[test]
    fn bad_input_names_the_field() {
        let d = Design::Rl(Box::new(RlDesign::of_kind(ControllerKind::RlDr, RlOptions::domain_randomized()).unwrap()));
        let e = handover_states(&d, None, 1, 0, -1.0).unwrap_err().to_string();
        assert!(e.contains("amplitude"), "{e}");
        let bad = Randomization { m2: vec![1.2, 0.8], ..Randomization::default() };
        let e = handover_states(&d, Some(&bad), 1, 0, 0.05).unwrap_err().to_string();
        assert!(e.contains("m2"), "{e}");
        let lqr = Design::lqr(LqrOptions::default(), acrobot_sim::AcrobotParams::course()).unwrap();
        let e = handover_states(&lqr, None, 1, 0, 0.05).unwrap_err().to_string();
        assert!(e.contains("controller"), "{e}");
    }
}
