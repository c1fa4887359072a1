//! `acrobot robustness --controller mpc-lqr|rl|lqr[,…]`: the RealAIGym acrobot robustness
//! protocol (`acrobot_study::robustness`) for each controller: the score table, and
//! `robustness.svg` with success against the level of every criterion, the controllers
//! overlaid. `--json` prints the result object (one controller) or `{"results": [...]}`.

use acrobot_study::robustness::{evaluate, plot, table, Criterion, Protocol, Range, RobustnessResult};
use acrobot_study::{ControllerKind, Design, StudyError};
use indicatif::{ProgressBar, ProgressStyle};

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Controllers, comma-separated: mpc-lqr, rl, rl-dr, lqr, tvlqr-lqr, mpc-lqr-robust, nmpc-lqr.
    #[arg(long, default_value = "mpc-lqr")]
    pub controller: String,
    /// Criteria, comma-separated (default all): model, velocity_noise, torque_noise, torque_response, delay.
    #[arg(long)]
    pub criteria: Option<String>,
    /// Levels per criterion.
    #[arg(long, default_value_t = 21)]
    pub levels: usize,
    /// Runs per noise level (a level succeeds when more than half do).
    #[arg(long, default_value_t = 10)]
    pub repetitions: usize,
    /// Seed of the noise streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run length [s].
    #[arg(long, default_value_t = acrobot_study::DEFAULT_DURATION_S)]
    pub duration: f64,
    /// Level range NAME=LO:HI, repeatable; NAME is model (factor), damping, friction,
    /// velocity_noise, torque_noise, torque_response or delay.
    #[arg(long = "range", value_name = "NAME=LO:HI")]
    pub ranges: Vec<String>,
}

/// The protocol the arguments describe.
pub fn protocol(args: &Args) -> anyhow::Result<Protocol> {
    let mut p = Protocol { levels: args.levels, repetitions: args.repetitions, seed: args.seed, ..Default::default() };
    p.scenario.duration = args.duration;
    if let Some(c) = &args.criteria {
        p.criteria = c.split(',').map(|s| s.trim().parse::<Criterion>()).collect::<Result<_, _>>()?;
    }
    for spec in &args.ranges {
        let (name, r) =
            spec.split_once('=').ok_or_else(|| StudyError::bad("range", format!("`{spec}`: expected NAME=LO:HI")))?;
        let range = Range::parse(name, r)?;
        let slot = match name {
            "model" => &mut p.model_factor,
            "damping" => &mut p.damping,
            "friction" => &mut p.friction,
            "velocity_noise" => &mut p.velocity_noise,
            "torque_noise" => &mut p.torque_noise,
            "torque_response" => &mut p.torque_response,
            "delay" => &mut p.delay,
            other => return Err(StudyError::bad("range", format!("unknown range `{other}`")).into()),
        };
        *slot = range;
    }
    p.validate()?;
    Ok(p)
}

/// Run the protocol for `kinds`, with a progress bar per controller.
pub fn evaluate_all(kinds: &[ControllerKind], p: &Protocol, common: &Common) -> anyhow::Result<Vec<RobustnessResult>> {
    let mut results = vec![];
    for kind in kinds {
        let design = Design::default_for(*kind)?;
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{prefix:>8} [{bar:40}] {pos}/{len} runs {elapsed}")
                .expect("template")
                .progress_chars("=> "),
        );
        bar.set_prefix(kind.as_str());
        if common.json {
            bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        let r = evaluate(&design, p, &|done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        })?;
        bar.finish();
        results.push(r);
    }
    Ok(results)
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let kinds: Vec<ControllerKind> = args.controller.split(',').map(|s| s.trim().parse()).collect::<Result<_, _>>()?;
    let p = protocol(args)?;
    let results = evaluate_all(&kinds, &p, common)?;
    let out = common.out_dir()?;
    let fig = out.join("robustness.svg");
    plot(&results, &fig)?;
    common.note(format!("wrote {}", fig.display()));
    let value =
        if results.len() == 1 { serde_json::to_value(&results[0])? } else { serde_json::json!({ "results": results }) };
    common.emit(&value, || format!("{}\nfigure: {}", table(&results), fig.display()));
    Ok(())
}
