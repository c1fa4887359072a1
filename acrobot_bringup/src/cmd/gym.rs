//! `acrobot gym replay`: run the exact Acrobot-v1 port (optionally wrapped) from an explicit
//! initial state with a given action or torque sequence, one JSON object per step:
//! `{"obs": [6], "reward": f, "terminated": b, "truncated": b, "state": [4]}`.
//! A debugging tool, and how the port is checked against Gymnasium (`peers/gym_replay.py`).

use acrobot_rl::{Action, Env, ResetOptions, TaskConfig};
use serde_json::json;

use crate::common::{parse_list, parse_state, Common};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub cmd: GymCmd,
}

#[derive(clap::Subcommand, Debug)]
pub enum GymCmd {
    /// Replay actions (Acrobot-v1) or torques (continuous wrapper) from a state.
    Replay(ReplayArgs),
}

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// Initial state θ1,θ2,ω1,ω2 (float64, used as is).
    #[arg(long, allow_hyphen_values = true)]
    pub initial_state: String,
    /// Discrete actions 0/1/2, comma-separated.
    #[arg(long, conflicts_with = "torques")]
    pub actions: Option<String>,
    /// Torques [N·m], comma-separated (ContinuousAcrobotActionWrapper, clipped to ±5).
    #[arg(long, allow_hyphen_values = true)]
    pub torques: Option<String>,
    /// Task stack (default: `acrobot-v1` for --actions, `continuous` for --torques).
    #[arg(long)]
    pub task: Option<String>,
    /// Keep stepping after the episode ends (Gymnasium would need a reset).
    #[arg(long)]
    pub through_end: bool,
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let GymCmd::Replay(a) = &args.cmd;
    let x0 = parse_state(&a.initial_state)?;
    let (actions, default_task): (Vec<Action>, &str) = match (&a.actions, &a.torques) {
        (Some(s), None) => (
            s.split(',')
                .map(|p| {
                    p.trim()
                        .parse::<usize>()
                        .map(Action::Discrete)
                        .map_err(|_| anyhow::anyhow!("--actions: `{p}` is not an action index"))
                })
                .collect::<anyhow::Result<_>>()?,
            "acrobot-v1",
        ),
        (None, Some(s)) => (parse_list(s, "torques")?.into_iter().map(Action::Continuous).collect(), "continuous"),
        _ => anyhow::bail!("give exactly one of --actions or --torques"),
    };
    let task = TaskConfig::preset(a.task.as_deref().unwrap_or(default_task))?;
    let mut env = task.build()?;
    let (mut obs, _) = env.reset(Some(0), &ResetOptions::at([x0[0], x0[1], x0[2], x0[3]]))?;
    let mut lines = Vec::new();
    for act in actions {
        let t = env.step_into(act, &mut obs)?;
        let v = json!({"obs": obs, "reward": t.reward, "terminated": t.terminated, "truncated": t.truncated, "state": t.info.state});
        if common.json {
            println!("{}", serde_json::to_string(&v)?);
        } else {
            lines.push(format!(
                "obs {:?} reward {} terminated {} truncated {} state {:?}",
                obs, t.reward, t.terminated, t.truncated, t.info.state
            ));
        }
        if (t.terminated || t.truncated) && !a.through_end {
            break;
        }
    }
    if !common.json {
        println!("{}", lines.join("\n"));
    }
    Ok(())
}
