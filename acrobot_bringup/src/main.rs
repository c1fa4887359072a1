//! `acrobot`: the one user-facing command of the Acrobot control study.
//!
//! Every computing subcommand takes `--json` (one JSON object on stdout) and
//! writes its figures into `--out DIR` (default `out/`). Subcommands live in
//! `cmd/<name>.rs`, each with an `Args` struct and a `run` function.

use clap::{Parser, Subcommand};

mod cmd;
mod common;
mod logger;
mod netns;
mod two_hosts;

use common::Common;

#[derive(Parser, Debug)]
#[command(name = "acrobot", version, about = "Acrobot control study: model-based and RL control as ROS 2 nodes")]
struct Cli {
    #[command(flatten)]
    common: Common,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Task 2.1–2.2: upright equilibrium, linearization, controllability.
    Model(cmd::model::Args),
    /// Task 1: passive motion from x0 = [0.3, 0.4, 0, 0], plot and animation.
    Passive(cmd::passive::Args),
    /// Task 2.3: LQR at upright, closed loops on the nonlinear plant, (Q, R) comparison.
    Lqr(cmd::lqr::Args),
    /// Debug/check the exact Acrobot-v1 port: `gym replay --initial-state .. --actions ..|--torques ..`.
    Gym(cmd::gym::Args),
    /// Task 5: PPO `rl train`, `rl eval`, `rl task52`.
    Rl(cmd::rl::Args),
    /// Task 3.1: minimum-effort swing-up trajectory (multiple shooting + SQP, Riccati interior-point QPs), or the shortest feasible horizon.
    Swingup(cmd::swingup::Args),
    /// Recorded bags: `recover FILE`, `animate FILE --out run.gif`, `info FILE`.
    Bag(cmd::bag::Args),
    /// Task 6: compare recorded runs (figures + metrics table).
    Compare(cmd::compare::Args),
    /// The completed course notebook as one Markdown report (`--out DIR`, `--bags` for Task 6).
    Report(cmd::report::Args),
    /// Task 3.2: track the swing-up reference with the LTV-MPC on the nonlinear plant.
    Track(cmd::track::Args),
    /// Task 4: hybrid MPC swing-up → saturated LQR, basin estimate, robustness runs.
    Hybrid(Box<cmd::hybrid::Args>),
    /// The RealAIGym robustness protocol: scores per criterion and overall, success-vs-level plots.
    Robustness(cmd::robustness::Args),
    /// Run one ROS 2 node: `node simulator|lqr|mpc|hybrid|constant --params FILE --set k=v`.
    Node(cmd::node::Args),
    /// The main job: model-based and RL hybrids over DDS, recorded, compared, reported.
    Demo(cmd::demo::Args),
    /// Launch a scenario (`lqr_balance`, `mpc_track`, `hybrid_mpc_lqr`, or a TOML file) as separate node processes.
    Run(cmd::run::Args),
    /// Issue 16: the two-host real-time sweep (success, ∫u² dt, latency against wire delay and loss).
    Sweep(cmd::sweep::Args),
    /// DDS Security keystore (SROS2 layout): `keystore init DIR`, `keystore enclave DIR [NAME..] --scenario S`.
    Keystore(cmd::keystore::Args),
}

fn main() {
    logger::init_from_env();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Model(a) => cmd::model::run(a, &cli.common),
        Command::Passive(a) => cmd::passive::run(a, &cli.common),
        Command::Lqr(a) => cmd::lqr::run(a, &cli.common),
        Command::Gym(a) => cmd::gym::run(a, &cli.common),
        Command::Rl(a) => cmd::rl::run(a, &cli.common),
        Command::Swingup(a) => cmd::swingup::run(a, &cli.common),
        Command::Bag(a) => cmd::bag::run(a, &cli.common),
        Command::Compare(a) => cmd::compare::run(a, &cli.common),
        Command::Report(a) => cmd::report::run(a, &cli.common),
        Command::Track(a) => cmd::track::run(a, &cli.common),
        Command::Hybrid(a) => cmd::hybrid::run(a, &cli.common),
        Command::Robustness(a) => cmd::robustness::run(a, &cli.common),
        Command::Node(a) => cmd::node::run(a, &cli.common),
        Command::Demo(a) => cmd::demo::run(a, &cli.common),
        Command::Run(a) => cmd::run::run(a, &cli.common),
        Command::Keystore(a) => cmd::keystore::run(a, &cli.common),
        Command::Sweep(a) => cmd::sweep::run(a, &cli.common),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        // Bad input (a field out of range, an unknown name) exits 2, like a usage error.
        let bad_input = e.chain().any(|c| {
            matches!(c.downcast_ref::<acrobot_study::StudyError>(), Some(acrobot_study::StudyError::BadField { .. }))
                || matches!(
                    c.downcast_ref::<acrobot_ros::RosError>(),
                    Some(
                        acrobot_ros::RosError::File { .. }
                            | acrobot_ros::RosError::Settings { .. }
                            | acrobot_ros::RosError::BadEnv { .. }
                    )
                )
        });
        std::process::exit(if bad_input { 2 } else { 1 });
    }
}
