//! `acrobot rl train|eval|task52`: PPO training on a task, evaluation of a policy (the shipped
//! one for the task by default) with the course's Task 5.1–5.3 plots and a GIF, and the
//! Task 5.2 success-rate table over the three success heights.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use acrobot_rl::course_task::JudgeFactory;
use acrobot_rl::hybrid_rl::{build_env, judge_factory};
use acrobot_rl::policy_file::{evaluate_in, run_episode_in, Episode, InitPolicy};
use acrobot_rl::{Policy, Ppo, PpoConfig, TaskConfig, TrainingInfo};
use acrobot_sim::State;
use acrobot_viz::{animate_acrobot, palette, save_panels, AnimOptions, HLine, Panel, Series};
use anyhow::Context;
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub cmd: RlCmd,
}

#[derive(clap::Subcommand, Debug)]
pub enum RlCmd {
    /// Train PPO on a task; writes policy.safetensors, policy.json, train_log.csv, learning_curve.svg into --out.
    Train(TrainArgs),
    /// Evaluate a policy: mean/std reward, success rate, mean length; plots and a GIF.
    Eval(EvalArgs),
    /// Task 5.2: evaluate the shipped OCP-reward policies at success heights 1.5/1.7/1.85.
    Task52(Task52Args),
}

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Task: acrobot-v1, continuous, ocp, ocp-1.5, ocp-1.7, ocp-1.85, swingup.
    #[arg(long, default_value = "acrobot-v1")]
    pub task: String,
    #[arg(long)]
    pub timesteps: Option<u64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// PPO hyperparameters (TOML or JSON with PpoConfig fields; missing keys take SB3 defaults; replaces --preset).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Base hyperparameters: `rl-zoo` (rl-zoo3's Acrobot-v1 set), `sb3` (SB3 defaults) or `task` (per-task default).
    #[arg(long, default_value = "task")]
    pub preset: String,
    /// Stop once the 100-episode training mean reaches this.
    #[arg(long, allow_hyphen_values = true)]
    pub target_reward: Option<f64>,
    /// Evaluation episodes after training (deterministic).
    #[arg(long, default_value_t = 100)]
    pub eval_episodes: usize,
    /// Warm start: load this policy directory's weights, log_std and VecNormalize observation
    /// statistics before training (the network and normalization settings must match).
    #[arg(long)]
    pub init_policy: Option<PathBuf>,
    /// Stop after the PPO iteration that passes this wall time [s] (the policy so far is saved).
    #[arg(long)]
    pub max_wall_s: Option<f64>,
}

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Policy directory (default: the shipped policies/<task>/).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Task (a preset or a task JSON file). Without --policy: the shipped policy of this task
    /// (default acrobot-v1). With --policy: the policy runs in this task's env stack (e.g. a
    /// randomized variant of its own), which must have the policy's observation size and action
    /// space; without --task, in the policy's own task.
    #[arg(long)]
    pub task: Option<String>,
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Deterministic actions (argmax / mean). Without it actions are sampled.
    #[arg(long)]
    pub deterministic: bool,
    /// Episode i is reset with seed + i.
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Episodes drawn in the figure.
    #[arg(long, default_value_t = 5)]
    pub plot_episodes: usize,
    #[arg(long)]
    pub no_plots: bool,
    #[arg(long)]
    pub no_gif: bool,
}

#[derive(clap::Args, Debug)]
pub struct Task52Args {
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
}

/// `policies/` in the workspace (compile-time location), or `./policies`.
pub fn shipped_policy_dir(task: &str) -> PathBuf {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(|p| p.join("policies").join(task));
    match ws {
        Some(p) if p.exists() => p,
        _ => PathBuf::from("policies").join(task),
    }
}

/// The capture judges a task needs (`swingup-held`: the balancing policy its
/// `capture_policy` names, relative paths from the working directory, else from the
/// workspace this binary was built in).
fn judges_for(task: &TaskConfig) -> anyhow::Result<Option<JudgeFactory>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent();
    judge_factory(task, root).with_context(|| format!("loading the capture judge of task `{}`", task.name))
}

/// Per-task default PPO settings (what the shipped policies were trained with).
pub fn task_default_config(task: &str) -> PpoConfig {
    match task {
        "acrobot-v1" | "Acrobot-v1" => PpoConfig { total_timesteps: 200_000, ..PpoConfig::rl_zoo_acrobot() },
        _ => PpoConfig {
            n_envs: 16,
            n_steps: 256,
            n_epochs: 10,
            gae_lambda: 0.95,
            normalize: true,
            total_timesteps: 1_000_000,
            ..PpoConfig::default()
        },
    }
}

fn train(a: &TrainArgs, common: &Common) -> anyhow::Result<()> {
    let task = TaskConfig::preset(&a.task)?;
    let mut cfg = match a.preset.as_str() {
        "task" => task_default_config(&a.task),
        p => PpoConfig::preset(p)?,
    };
    if let Some(f) = &a.config {
        cfg = PpoConfig::from_file(f)?;
    }
    cfg.seed = a.seed;
    if let Some(n) = a.timesteps {
        cfg.total_timesteps = n;
    }
    cfg.validate()?;
    let out = common.out_dir()?.to_path_buf();
    let command = format!("acrobot {}", std::env::args().skip(1).collect::<Vec<_>>().join(" "));
    let t0 = Instant::now();
    let judges = judges_for(&task)?;
    let mut ppo = Ppo::with_envs(cfg.clone(), task.clone(), |_| build_env(&task, judges.as_ref()))?;
    let init_policy = match &a.init_policy {
        Some(dir) => {
            let (p, training) = Policy::load(dir).with_context(|| format!("loading init policy {}", dir.display()))?;
            if p.task != task {
                common
                    .note(format!("init policy was trained on task `{}`; fine-tuning on `{}`", p.task.name, task.name));
            }
            ppo.warm_start(&p).with_context(|| format!("warm start from {}", dir.display()))?;
            common.note(format!(
                "warm start from {} ({} steps: {})",
                dir.display(),
                training.timesteps,
                training.command
            ));
            Some(InitPolicy { dir: dir.display().to_string(), training: Box::new(training) })
        }
        None => None,
    };
    let pb = indicatif::ProgressBar::new(cfg.total_timesteps);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} steps {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let log_path = out.join("train_log.csv");
    let mut log = std::fs::File::create(&log_path).with_context(|| format!("create {}", log_path.display()))?;
    writeln!(log, "{}", acrobot_rl::LogRow::CSV_HEADER)?;
    let solve_threshold = -100.0;
    let mut time_to_solve: Option<(f64, u64)> = None;
    let target = a.target_reward;
    let mut io_err = None;
    ppo.learn(cfg.total_timesteps, |_, row| {
        pb.set_position(row.timesteps);
        pb.set_message(format!("ep_rew_mean {:.1} ep_len {:.0} fps {:.0}", row.ep_rew_mean, row.ep_len_mean, row.fps));
        if let Err(e) = writeln!(log, "{}", row.csv()) {
            io_err = Some(e);
        }
        if task.name == "acrobot-v1" && time_to_solve.is_none() && row.ep_rew_mean >= solve_threshold {
            time_to_solve = Some((t0.elapsed().as_secs_f64(), row.timesteps));
        }
        let out_of_time = a.max_wall_s.is_some_and(|m| t0.elapsed().as_secs_f64() >= m);
        !target.is_some_and(|t| row.ep_rew_mean >= t) && !out_of_time
    })?;
    pb.finish_and_clear();
    if let Some(e) = io_err {
        return Err(e).context("writing train_log.csv");
    }
    let wall = t0.elapsed().as_secs_f64();
    let last = ppo.log.last().cloned().unwrap_or_default();
    let policy = ppo.to_policy();
    let info = TrainingInfo {
        command,
        seed: a.seed,
        timesteps: ppo.num_timesteps,
        wall_s: wall,
        ppo: Some(serde_json::to_value(&cfg)?),
        final_ep_rew_mean: Some(last.ep_rew_mean),
        init_policy: init_policy.clone(),
    };
    policy.save(&out, &info)?;
    // learning curve
    let x: Vec<f64> = ppo.log.iter().map(|r| r.timesteps as f64).collect();
    let col = |f: fn(&acrobot_rl::LogRow) -> f64| ppo.log.iter().map(f).collect::<Vec<f64>>();
    let mut reward_panel = Panel::new("training episode reward (mean of last 100)", "timesteps", "ep_rew_mean")
        .with(Series::line("ep_rew_mean", x.clone(), col(|r| r.ep_rew_mean)));
    if task.name == "acrobot-v1" {
        reward_panel = reward_panel.hline(HLine::new(-100.0, "Gymnasium threshold −100"));
    }
    let fig = out.join("learning_curve.svg");
    save_panels(
        &fig,
        &format!("PPO on {} (seed {})", task.name, a.seed),
        &[
            reward_panel,
            Panel::new("episode length", "timesteps", "ep_len_mean").with(Series::line(
                "ep_len_mean",
                x.clone(),
                col(|r| r.ep_len_mean),
            )),
            Panel::new("losses", "timesteps", "loss")
                .with(Series::line("value_loss", x.clone(), col(|r| r.value_loss)))
                .with(Series::line("policy_gradient_loss", x.clone(), col(|r| r.policy_gradient_loss))),
            Panel::new("diagnostics", "timesteps", "")
                .with(Series::line("approx_kl×100", x.clone(), col(|r| 100.0 * r.approx_kl)))
                .with(Series::line("clip_fraction", x.clone(), col(|r| r.clip_fraction)))
                .with(Series::line("explained_variance", x.clone(), col(|r| r.explained_variance))),
        ],
        2,
    )?;
    let make = || build_env(&policy.task, judges.as_ref());
    let ev = if a.eval_episodes > 0 { Some(evaluate_in(&policy, &make, a.eval_episodes, 1000, true)?) } else { None };
    common.note(format!(
        "wrote {}, {}, {}",
        out.join("policy.safetensors").display(),
        log_path.display(),
        fig.display()
    ));
    let v = json!({
        "task": task.name,
        "timesteps": ppo.num_timesteps,
        "seed": a.seed,
        "wall_s": wall,
        "fps": ppo.num_timesteps as f64 / wall,
        "final_ep_rew_mean": last.ep_rew_mean,
        "time_to_solve_s": time_to_solve.map(|t| t.0),
        "timesteps_to_solve": time_to_solve.map(|t| t.1),
        "eval": ev.as_ref().map(|e| json!({"mean_reward": e.mean_reward, "std_reward": e.std_reward, "success_rate": e.success_rate, "mean_length": e.mean_length, "episodes": e.episodes})),
        "policy_dir": out.display().to_string(),
        "init_policy": a.init_policy.as_ref().map(|d| d.display().to_string()),
        "figures": [fig.display().to_string()],
    });
    common.emit(&v, || {
        format!(
            "trained {} for {} steps in {:.1} s; final ep_rew_mean {:.1}; eval {:?}",
            task.name,
            ppo.num_timesteps,
            wall,
            last.ep_rew_mean,
            ev.map(|e| (e.mean_reward, e.std_reward, e.success_rate))
        )
    });
    Ok(())
}

fn episode_panels(task: &TaskConfig, eps: &[Episode]) -> Vec<Panel> {
    let h = |s: &[f64; 4]| -s[0].cos() - (s[1] + s[0]).cos();
    let mut th1 = Panel::new("θ1", "time [s]", "θ1 [rad]");
    let mut th2 = Panel::new("θ2", "time [s]", "θ2 [rad]");
    let mut ht = Panel::new("tip height −cos θ1 − cos(θ1 + θ2)", "time [s]", "height [m]");
    let mut tq = Panel::new("torque", "time [s]", "u [N·m]");
    let mut rw = Panel::new("reward per step", "time [s]", "reward");
    for (i, e) in eps.iter().enumerate() {
        let c = palette(i);
        let name = format!("ep {} ({} steps{})", i, e.length, if e.success { ", success" } else { "" });
        th1 = th1.with(Series::line(&name, e.t.clone(), e.states.iter().map(|s| s[0]).collect()).with_color(c));
        th2 = th2.with(Series::line(&name, e.t.clone(), e.states.iter().map(|s| s[1]).collect()).with_color(c));
        ht = ht.with(Series::line(&name, e.t.clone(), e.states.iter().map(h).collect()).with_color(c));
        tq = tq.with(Series::line(&name, e.t[1..].to_vec(), e.torques.clone()).with_color(c));
        rw = rw.with(Series::line(&name, e.t[1..].to_vec(), e.rewards.clone()).with_color(c));
    }
    let thr = match &task.reward {
        acrobot_rl::RewardConfig::Gym => task.acrobot.terminate_height.unwrap_or(1.0),
        acrobot_rl::RewardConfig::Ocp(c) => c.success_height_threshold,
        acrobot_rl::RewardConfig::SwingUp(c) => c.success_height,
    };
    ht = ht.hline(HLine::new(thr, format!("success height {thr}")));
    vec![th1, th2, ht, tq, rw]
}

/// The task `rl eval` runs the policy in: `--task` when a `--policy` is given with it (checked
/// against the policy's observation size and action space), else the policy's own task.
fn eval_task(a: &EvalArgs, policy: &Policy) -> anyhow::Result<TaskConfig> {
    let (Some(_), Some(name)) = (&a.policy, &a.task) else { return Ok(policy.task.clone()) };
    let task = TaskConfig::preset(name)?;
    let env = task.build_for_shapes()?;
    let own = policy.task.build_for_shapes()?;
    if env.obs_dim() != policy.net.obs_dim || env.action_space() != own.action_space() {
        let reason = format!(
            "`{}` has observation size {} and action space {:?}; the policy needs {} and {:?}",
            task.name,
            env.obs_dim(),
            env.action_space(),
            policy.net.obs_dim,
            own.action_space()
        );
        return Err(acrobot_study::StudyError::bad("task", reason).into());
    }
    Ok(task)
}

fn eval(a: &EvalArgs, common: &Common) -> anyhow::Result<()> {
    let dir = a.policy.clone().unwrap_or_else(|| shipped_policy_dir(a.task.as_deref().unwrap_or("acrobot-v1")));
    let (policy, training) = Policy::load(&dir).with_context(|| format!("loading policy {}", dir.display()))?;
    let task = eval_task(a, &policy)?;
    if task != policy.task {
        common.note(format!("policy trained on task `{}`, evaluated in task `{}`", policy.task.name, task.name));
    }
    let judges = judges_for(&task)?;
    let make = || build_env(&task, judges.as_ref());
    let r = evaluate_in(&policy, &make, a.episodes, a.seed, a.deterministic)?;
    let mut figures = vec![];
    if !a.no_plots {
        let out = common.out_dir()?;
        let eps: Vec<Episode> = (0..a.plot_episodes.min(a.episodes) as u64)
            .map(|i| run_episode_in(&policy, &make, a.seed + i, None, a.deterministic, true))
            .collect::<Result<_, _>>()?;
        if !eps.is_empty() {
            let fig = out.join(format!("rl_eval_{}.svg", task.name));
            save_panels(
                &fig,
                &format!("{} policy, {} episodes (Tasks 5.1–5.3)", task.name, eps.len()),
                &episode_panels(&task, &eps),
                2,
            )?;
            figures.push(fig.display().to_string());
            if !a.no_gif {
                let gif = out.join(format!("rl_{}.gif", task.name));
                let e = &eps[0];
                let xs: Vec<State> = e.states.iter().map(|s| State::from(*s)).collect();
                let opts = AnimOptions {
                    title: format!("{} policy, episode 0 ({} steps)", task.name, e.length),
                    ..Default::default()
                };
                animate_acrobot(&gif, &task.acrobot.params, &e.t, &xs, &opts)?;
                figures.push(gif.display().to_string());
            }
        }
    }
    for f in &figures {
        common.note(format!("wrote {f}"));
    }
    let v = json!({
        "mean_reward": r.mean_reward,
        "std_reward": r.std_reward,
        "success_rate": r.success_rate,
        "mean_length": r.mean_length,
        "episodes": r.episodes,
        "task": task.name,
        "policy": dir.display().to_string(),
        "deterministic": a.deterministic,
        "seed": a.seed,
        "trained_with": training.command,
        "figures": figures,
    });
    common.emit(&v, || {
        format!(
            "{}: mean reward {:.2} ± {:.2}, success {:.0} %, mean length {:.1} over {} episodes",
            task.name,
            r.mean_reward,
            r.std_reward,
            100.0 * r.success_rate,
            r.mean_length,
            r.episodes
        )
    });
    Ok(())
}

fn task52(a: &Task52Args, common: &Common) -> anyhow::Result<()> {
    let out = common.out_dir()?.to_path_buf();
    let mut rows = vec![];
    let mut panels = vec![];
    for (task, h) in [("ocp-1.5", 1.5), ("ocp-1.7", 1.7), ("ocp-1.85", 1.85)] {
        let dir = shipped_policy_dir(task);
        let (policy, _) = Policy::load(&dir).with_context(|| format!("loading {}", dir.display()))?;
        let make = || policy.task.build();
        let r = evaluate_in(&policy, &make, a.episodes, a.seed, true)?;
        let eps: Vec<Episode> =
            (0..5).map(|i| run_episode_in(&policy, &make, a.seed + i, None, true, true)).collect::<Result<_, _>>()?;
        let p = episode_panels(&policy.task, &eps);
        let mut it = p.into_iter();
        let (_, _, mut ht, mut tq) =
            (it.next(), it.next(), it.next().expect("height panel"), it.next().expect("torque panel"));
        ht.title = format!("success height {h}: tip height");
        tq.title = format!("success height {h}: torque");
        panels.push(ht);
        panels.push(tq);
        rows.push(json!({"success_height": h, "task": task, "success_rate": r.success_rate, "mean_reward": r.mean_reward, "std_reward": r.std_reward, "mean_length": r.mean_length, "episodes": r.episodes}));
    }
    let fig = out.join("task5_2_ocp_heights.svg");
    save_panels(&fig, "Task 5.2: OCP-like reward at three success heights (5 episodes each)", &panels, 2)?;
    let mut md = String::from("| success height | success rate | mean reward | mean length |\n|---|---|---|---|\n");
    for r in &rows {
        md += &format!(
            "| {} | {:.0} % | {:.1} ± {:.1} | {:.1} |\n",
            r["success_height"],
            100.0 * r["success_rate"].as_f64().unwrap_or(0.0),
            r["mean_reward"].as_f64().unwrap_or(0.0),
            r["std_reward"].as_f64().unwrap_or(0.0),
            r["mean_length"].as_f64().unwrap_or(0.0)
        );
    }
    let table = out.join("task5_2_success.md");
    std::fs::write(&table, &md)?;
    common.note(format!("wrote {}, {}", fig.display(), table.display()));
    common.emit(
        &json!({"rows": rows, "figures": [fig.display().to_string()], "table": table.display().to_string()}),
        || md.clone(),
    );
    Ok(())
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    match &args.cmd {
        RlCmd::Train(a) => train(a, common),
        RlCmd::Eval(a) => eval(a, common),
        RlCmd::Task52(a) => task52(a, common),
    }
}
