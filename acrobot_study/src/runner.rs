//! The runner: a designed controller on a scenario, one run or a seeded batch (in parallel
//! over the runs), with typed metrics under the one success definition.
//!
//! Run i of a batch with seed s starts from the i-th state of [`Scenario::start_states`]
//! (seed s) and draws its noise from streams of (s, i), so a batch is reproducible and a
//! run does not depend on which thread ran it or on the other runs.

use acrobot_sim::model::State;
use acrobot_sim::{simulate_sampled, simulate_sampled_until, Trajectory};
use rayon::prelude::*;
use serde::Serialize;

use crate::design::Design;
use crate::error::{Result, StudyError};
use crate::metrics::{BatchSummary, RunMetrics, RunRecord};
use crate::scenario::Scenario;

/// One run: where it started, what happened, how it is judged.
pub struct RunResult {
    pub x0: State,
    pub traj: Trajectory,
    pub record: RunRecord,
    pub metrics: RunMetrics,
}

/// One row of a batch (the trajectory is not kept).
#[derive(Clone, Debug, Serialize)]
pub struct BatchRow {
    pub run: usize,
    pub x0: [f64; 4],
    #[serde(flatten)]
    pub metrics: RunMetrics,
}

/// A batch of runs.
#[derive(Clone, Debug, Serialize)]
pub struct Batch {
    pub controller: &'static str,
    pub seed: u64,
    pub summary: BatchSummary,
    pub runs: Vec<BatchRow>,
}

fn period_of(design: &Design, scenario: &Scenario) -> Result<f64> {
    let own = design.period();
    match scenario.period {
        Some(p) if design.kind().is_rl() && (p - own).abs() > 1e-12 => {
            Err(StudyError::bad("period", format!("{p} s: the RL policies only run at their training period {own} s")))
        }
        Some(p) => Ok(p),
        None => Ok(own),
    }
}

/// Run `design` once on `scenario` from `x0`; `seed` and `run` select the noise streams.
pub fn run_one(design: &Design, scenario: &Scenario, x0: &State, seed: u64, run: usize) -> Result<RunResult> {
    run_with(design, scenario, x0, seed, run, false)
}

/// [`run_one`] that stops as soon as success has become impossible (outside the capture
/// region with less than the hold left): the verdict is the same, the failed run shorter.
/// The robustness protocol uses it; the figures and tables of single runs do not.
pub fn run_verdict(design: &Design, scenario: &Scenario, x0: &State, seed: u64, run: usize) -> Result<RunResult> {
    run_with(design, scenario, x0, seed, run, true)
}

fn run_with(
    design: &Design,
    scenario: &Scenario,
    x0: &State,
    seed: u64,
    run: usize,
    early_stop: bool,
) -> Result<RunResult> {
    scenario.validate()?;
    let period = period_of(design, scenario)?;
    let model = design.model();
    let plant = scenario.plant(&model)?;
    let opts = scenario.sampled_options(period, design.u_max(), seed, run);
    let mut controller = design.build()?;
    let traj = if early_stop {
        let (c, last) = (scenario.criterion, opts.steps() as f64 * period);
        simulate_sampled_until(&plant, controller.as_mut(), x0, &opts, &mut |t, x| {
            t > last - c.hold_s + 1e-9 && !c.region.contains(x)
        })?
    } else {
        simulate_sampled(&plant, controller.as_mut(), x0, &opts)?
    };
    let record = RunRecord::from_trajectory(design.kind().label(), plant.params, &traj, design.is_hybrid());
    let metrics = RunMetrics::of(&record, &scenario.criterion);
    Ok(RunResult { x0: *x0, traj, record, metrics })
}

/// The nominal run: the controller's nominal start, no perturbation.
pub fn run_nominal(design: &Design, scenario: &Scenario) -> Result<RunResult> {
    run_one(design, scenario, &design.nominal_start(), 0, 0)
}

/// `n` runs of `design` on `scenario` from the scenario's starts of `seed`, in parallel.
pub fn run_batch(design: &Design, scenario: &Scenario, n: usize, seed: u64) -> Result<Batch> {
    if n == 0 {
        return Err(StudyError::bad("starts", "must be >= 1"));
    }
    scenario.validate()?;
    let starts = scenario.start_states(&design.nominal_start(), n, seed);
    let runs: Vec<BatchRow> = starts
        .par_iter()
        .enumerate()
        .map(|(i, x0)| {
            run_one(design, scenario, x0, seed, i).map(|r| BatchRow {
                run: i,
                x0: [x0[0], x0[1], x0[2], x0[3]],
                metrics: r.metrics,
            })
        })
        .collect::<Result<_>>()?;
    let metrics: Vec<RunMetrics> = runs.iter().map(|r| r.metrics.clone()).collect();
    Ok(Batch { controller: design.kind().as_str(), seed, summary: BatchSummary::of(&metrics), runs })
}
