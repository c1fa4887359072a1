//! `acrobot report --out DIR [--bags A.mcap B.mcap ...] [--no-ocp] [--starts N --seed S]`: the
//! course's completed notebook as one Markdown report (`DIR/report.md`, figures in
//! `DIR/figures/`), every number computed while it is generated (see `bags::report`).
//!
//! Computed here (also for `acrobot demo`, through [`study_sections`]):
//! * Tasks 3.2 and 4 — the MPC-tracked swing-up and the hybrid MPC → LQR run with the
//!   `acrobot hybrid` implementation and its defaults, its three robustness runs
//!   ([`super::hybrid::robustness`]: x0 = [0.1, −0.1, 0, 0], plant m2 + 10 %, torque noise)
//!   with which it survives, and its success rate on N seeded perturbed starts;
//! * Task 5 — the shipped policies evaluated with `acrobot_rl::evaluate`;
//! * Task 5.4 — the RL hybrid: `acrobot hybrid --controller rl --starts N --seed S` (run as a
//!   child process of this executable, so the switching level is chosen exactly as the CLI
//!   does), beside the model-based hybrid on the same starts, both basins (same samples and
//!   settings), the basin figure, and the same three robustness runs in-process with the
//!   CLI's switching level;
//! * the [`bags::discussion::StudyFacts`] for the Task 6 discussion (success rates,
//!   robustness, basins, what each controller needed: model/OCP/MPC/LQR vs reward design and
//!   the training steps and wall time from the policy sidecars).
//!
//! Task 6 needs at least two recorded bags.

use std::fmt::Write as _;
use std::path::PathBuf;

use acrobot_viz::{HLine, Panel, Series};
use anyhow::Context;
use clap::Parser;
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Recorded runs for the Task 6 comparison (model-based and RL bags).
    #[arg(long, num_args = 1..)]
    pub bags: Vec<PathBuf>,
    /// Skip the swing-up trajectory optimization (Task 3.1).
    #[arg(long)]
    pub no_ocp: bool,
    /// Skip the MPC / hybrid section (Tasks 3.2 and 4).
    #[arg(long)]
    pub no_hybrid: bool,
    /// Skip the RL evaluation (Task 5).
    #[arg(long)]
    pub no_rl: bool,
    /// Episodes per shipped policy in Task 5.
    #[arg(long, default_value_t = 100)]
    pub rl_episodes: usize,
    /// Seeded perturbed starts for the model-based vs RL hybrid success rates (Task 5.4).
    #[arg(long, default_value_t = StudyOptions::default().starts)]
    pub starts: usize,
    /// Seed of those starts (`acrobot hybrid --starts N --seed S`).
    #[arg(long, default_value_t = StudyOptions::default().seed)]
    pub seed: u64,
}

/// What the CLI computes for the report besides `bags::report` (also used by `acrobot demo`).
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// Tasks 3.2 and 4 (MPC tracking, hybrid MPC → LQR, robustness runs).
    pub hybrid: bool,
    /// Task 5 (shipped policies) and Task 5.4 (RL hybrid vs model-based on the same starts).
    pub rl: bool,
    pub rl_episodes: usize,
    pub starts: usize,
    pub seed: u64,
}

impl Default for StudyOptions {
    fn default() -> Self {
        Self { hybrid: true, rl: true, rl_episodes: 100, starts: 50, seed: 1 }
    }
}

impl StudyOptions {
    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(self.starts >= 2, "--starts must be >= 2 (perturbed starts), got {}", self.starts);
        anyhow::ensure!(self.rl_episodes >= 1, "--rl-episodes must be >= 1");
        Ok(())
    }
}

/// `acrobot hybrid`'s arguments with their defaults.
#[derive(Parser, Debug)]
pub struct HybridDefaults {
    #[command(flatten)]
    args: super::hybrid::Args,
}

/// Median of the finite values (None when there are none).
fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Success rate and medians of a batch of `analyse` rows (successful runs for the times and energy).
fn batch_facts(label: &str, rows: &[serde_json::Value]) -> bags::discussion::ControllerFacts {
    let ok: Vec<&serde_json::Value> = rows.iter().filter(|r| r["success"] == json!(true)).collect();
    let col = |rs: &[&serde_json::Value], k: &str| rs.iter().filter_map(|r| r[k].as_f64()).collect::<Vec<f64>>();
    let all: Vec<&serde_json::Value> = rows.iter().collect();
    bags::discussion::ControllerFacts {
        label: label.into(),
        success_rate: (!rows.is_empty()).then(|| ok.len() as f64 / rows.len() as f64),
        median_time_to_upright_s: median(col(&ok, "switch_time_s")),
        median_energy: median(col(&ok, "energy")),
        max_abs_u: col(&ok, "max_abs_u").into_iter().reduce(f64::max),
        median_region_reached_s: median(col(&all, "region_reached_s")),
        ..Default::default()
    }
}

fn robustness_rows(md: &mut String, rob: &serde_json::Value) -> anyhow::Result<Vec<(String, bool)>> {
    let mut out = vec![];
    if let Some(m) = rob.as_object() {
        for (name, v) in m {
            let f = |k: &str| v[k].as_f64().map_or("—".to_string(), |x| format!("{x:.2}"));
            let ok = v["success"] == json!(true);
            writeln!(md, "| `{name}` | {} | {} | {} | {} | {} | {} |", if ok { "**survives**" } else { "**fails**" }, f("region_reached_s"), f("switch_time_s"), f("upright_hold_s"), f("energy"), f("max_abs_u"))?;
            out.push((name.clone(), ok));
        }
    }
    Ok(out)
}

const ROB_HEADER: &str = "| case | verdict | region reached [s] | switch [s] | held after the last switch [s] | ∫u² dt | max \\|u\\| |\n|---|---|---|---|---|---|---|";

/// Tasks 3.2 and 4, plus the model-based hybrid's robustness runs and seeded starts.
fn hybrid_section(fig_dir: &std::path::Path, o: &StudyOptions) -> anyhow::Result<(bags::report::ExtraSection, bags::discussion::ControllerFacts, HybridDefaults)> {
    let hd = HybridDefaults::try_parse_from(["hybrid", "--no-gif"])?;
    let h = &hd.args;
    let d = super::hybrid::design(h)?;
    let p = *d.reference.params();
    let r = super::hybrid::run_once(h, &d, p, acrobot_sim::model::hanging_down(), None)?;
    let v = &r.value;
    let t = &r.traj.t;
    let fig = fig_dir.join("task4_hybrid.svg");
    let switch = v["switch_time_s"].as_f64();
    let mut angles = Panel::new("Angles", "t [s]", "rad")
        .with(Series::line("θ1", t.clone(), r.traj.x.iter().map(|x| x[0]).collect()))
        .with(Series::line("θ2", t.clone(), r.traj.x.iter().map(|x| x[1]).collect()))
        .hline(HLine::new(std::f64::consts::PI, "π"));
    let mut u = Panel::new("Torque (|u| ≤ u_max)", "t [s]", "u [N m]").with(Series::line("u", t[..r.traj.u.len()].to_vec(), r.traj.u.clone()));
    if let Some(ts) = switch {
        let shade = acrobot_viz::Shade { x0: ts, x1: *t.last().unwrap_or(&ts), label: "LQR (stabilize)".into(), color: (200, 230, 200) };
        angles = angles.shade(shade.clone());
        u = u.shade(shade);
    }
    acrobot_viz::save_panels(&fig, "Tasks 3.2 and 4: MPC swing-up tracking, then LQR", &[angles, u], 1)?;
    let f = |k: &str| v[k].as_f64().map_or("—".to_string(), |x| format!("{x:.3}"));
    let mut md = String::new();
    writeln!(md, "## Tasks 3.2 and 4 — MPC tracking of the swing-up and the hybrid controller\n")?;
    writeln!(
        md,
        "From hanging down, the LTV-MPC tracks the swing-up reference (`{}`, horizon N = {}, period {} s, |u| ≤ {} N·m) until the state enters the \
         saturated LQR's estimated basin {{x : (x − x*)ᵀ S (x − x*) ≤ {:.2}}} (the switching level, set by the {}; from {} sampled starts per set: {:.1} % of the course's \
         upright region and {:.1} % of a quarter-size region are captured), then the LQR (Q = diag({}), R = {}) holds the upright.\n",
        h.mpc.trajectory.display(),
        h.mpc.horizon,
        h.mpc.period,
        h.mpc.u_max,
        d.level,
        if d.level_from == "slice" { "θ1–θ2 slice's first failure" } else { "sampled estimate" },
        h.basin_samples,
        100.0 * d.basin.fraction_region,
        100.0 * d.basin.fraction_quarter,
        h.lqr_q,
        h.lqr_r
    )?;
    writeln!(
        md,
        "| success | region reached [s] | switch [s] | settled [s] | held upright after the switch [s] | ∫u² dt | max \\|u\\| | \\|Δu\\| at the switch | MPC solve median / p99 / max [ms] |\n|---|---|---|---|---|---|---|---|---|\n| {} | {} | {} | {} | {} | {} | {} | {} | {:.3} / {:.3} / {:.3} |\n",
        if r.success { "yes" } else { "no" },
        f("region_reached_s"),
        f("switch_time_s"),
        f("settle_time_s"),
        f("upright_hold_s"),
        f("energy"),
        f("max_abs_u"),
        f("switch_du"),
        v["solve_time_s"]["median"].as_f64().unwrap_or(f64::NAN) * 1e3,
        v["solve_time_s"]["p99"].as_f64().unwrap_or(f64::NAN) * 1e3,
        v["solve_time_s"]["max"].as_f64().unwrap_or(f64::NAN) * 1e3,
    )?;
    writeln!(md, "![Hybrid run](figures/task4_hybrid.svg)\n")?;

    // Robustness runs (the hybrid-controller issue's three cases, `acrobot hybrid`'s implementation).
    let rob = super::hybrid::robustness(h, &d, p, &|m| eprintln!("report: {m}"))?;
    writeln!(
        md,
        "**Robustness runs** (controller designed on the nominal model, 15 s each; success = the last switch is into stabilize and the state then stays in the course region ≥ 10 s). \
         Cases: start [0.1, −0.1, 0, 0] instead of hanging down; the plant's m2 = {:.2} kg (+10 %) while MPC and LQR keep m2 = {:.2} kg; Gaussian torque noise σ = {} N·m added to every applied step.\n",
        p.with_m2_scaled(1.1).m2,
        p.m2,
        h.noise
    )?;
    writeln!(md, "{ROB_HEADER}")?;
    let rob_rows = robustness_rows(&mut md, &rob)?;
    let survived: Vec<&str> = rob_rows.iter().filter(|r| r.1).map(|r| r.0.as_str()).collect();
    let failed: Vec<&str> = rob_rows.iter().filter(|r| !r.1).map(|r| r.0.as_str()).collect();
    writeln!(md, "\nThe model-based hybrid survives {} of {}: {}{}.\n", survived.len(), rob_rows.len(), if survived.is_empty() { "none".to_string() } else { survived.join(", ") }, if failed.is_empty() { String::new() } else { format!("; it fails {}", failed.join(", ")) })?;

    // Seeded perturbed starts (the same draw as `acrobot hybrid --starts N --seed S`).
    let starts = acrobot_rl::hybrid_rl::perturbed_starts(o.starts, o.seed, h.perturbation);
    let mut rows = Vec::with_capacity(starts.len());
    for x0 in &starts {
        let rr = super::hybrid::run_once(h, &d, p, *x0, None)?;
        rows.push(rr.value);
    }
    let mut facts = batch_facts("model-based (MPC → LQR)", &rows);
    facts.robustness = rob_rows;
    facts.basin_fraction_region = Some(d.basin.fraction_region);
    facts.basin_fraction_quarter = Some(d.basin.fraction_quarter);
    let solve = &v["solve_time_s"];
    facts.build = vec![
        format!("the plant model (m1 = {}, m2 = {}, l1 = {}, l2 = {}, lc1 = {}, lc2 = {}, I1 = {}, I2 = {}) with its analytic linearization", p.m1, p.m2, p.l1, p.l2, p.lc1, p.lc2, p.i1, p.i2),
        format!("the swing-up OCP solved offline into the reference `{}` (Task 3.1)", h.mpc.trajectory.display()),
        format!(
            "an LTV-MPC (N = {}, period {} s, a QP per step: median {:.2} ms, max {:.2} ms in the nominal run)",
            h.mpc.horizon,
            h.mpc.period,
            solve["median"].as_f64().unwrap_or(f64::NAN) * 1e3,
            solve["max"].as_f64().unwrap_or(f64::NAN) * 1e3
        ),
        format!("the upright LQR (Q = diag({}), R = {}) and its basin estimate ({} + {} sampled runs, {}² slice) to set the switch", h.lqr_q, h.lqr_r, h.basin_samples, h.basin_samples, h.basin_grid),
        "no training".into(),
    ];
    let nums = json!({"nominal": v, "robustness": rob, "seeded_starts": {"starts": o.starts, "seed": o.seed, "perturbation": h.perturbation, "success_rate": facts.success_rate, "median_switch_time_s": facts.median_time_to_upright_s, "median_energy": facts.median_energy, "max_abs_u": facts.max_abs_u}});
    Ok((bags::report::ExtraSection { name: "Tasks 3.2 and 4".into(), markdown: md, figures: vec![fig], numbers: nums }, facts, hd))
}

/// Task 5.4: the RL hybrid with `acrobot hybrid --controller rl --starts N --seed S` (run as a
/// child process of this executable so its level selection is exactly the CLI's), its
/// robustness runs in-process with the shipped policies and the CLI's switching level, and
/// the model-based hybrid's numbers on the same starts beside it.
fn rl_hybrid_section(fig_dir: &std::path::Path, o: &StudyOptions, hd: &HybridDefaults, mb: &mut bags::discussion::ControllerFacts) -> anyhow::Result<(bags::report::ExtraSection, bags::discussion::ControllerFacts)> {
    use acrobot_rl::hybrid_rl::{RlHybridSettings, RlPolicies};
    let h = &hd.args;
    let sub = fig_dir.join("task54");
    std::fs::create_dir_all(&sub)?;
    let exe = std::env::current_exe().context("cannot locate the acrobot executable")?;
    let out = std::process::Command::new(&exe)
        .arg("--json")
        .arg("--out")
        .arg(&sub)
        .args(["hybrid", "--controller", "rl", "--no-gif", "--starts", &o.starts.to_string(), "--seed", &o.seed.to_string()])
        .stderr(std::process::Stdio::inherit())
        .output()
        .with_context(|| format!("running {} hybrid --controller rl", exe.display()))?;
    anyhow::ensure!(out.status.success(), "acrobot hybrid --controller rl failed ({})", out.status);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).context("acrobot hybrid --controller rl: stdout is not one JSON object")?;
    let rows = v["runs"].as_array().cloned().unwrap_or_default();
    anyhow::ensure!(rows.len() == o.starts, "acrobot hybrid --controller rl returned {} runs for {} starts", rows.len(), o.starts);
    let mut facts = batch_facts("RL (swing-up policy → balancing policy)", &rows);
    let level = v["basin"]["switch_level"].as_f64().context("no basin.switch_level in the RL hybrid's JSON")?;
    facts.basin_fraction_region = v["basin"]["balancer"]["fraction_region"].as_f64();
    facts.basin_fraction_quarter = v["basin"]["balancer"]["fraction_quarter"].as_f64();
    // For the side-by-side basins the saturated LQR's estimate with the same samples and settings.
    mb.basin_fraction_region = v["basin"]["lqr"]["fraction_region"].as_f64();
    mb.basin_fraction_quarter = v["basin"]["lqr"]["fraction_quarter"].as_f64();

    // Robustness, same three cases, same definition of success.
    let sw = super::rl::shipped_policy_dir("swingup_course");
    let ba = super::rl::shipped_policy_dir("balance");
    let pol = RlPolicies::load(&sw, &ba)?;
    let params = pol.params();
    let period = pol.period();
    let q = crate::common::parse_list(&h.lqr_q, "--lqr-q")?;
    anyhow::ensure!(q.len() == 4, "--lqr-q needs 4 numbers");
    let settings = RlHybridSettings { lqr_q: [q[0], q[1], q[2], q[3]], lqr_r: h.lqr_r, enter_level: level, u_max: h.mpc.u_max, duration: h.duration, substeps: h.rl.rl_substeps, ..Default::default() };
    settings.validate()?;
    let mut rob = serde_json::Map::new();
    type Case = (&'static str, acrobot_sim::AcrobotParams, acrobot_sim::State, Option<(f64, u64)>);
    let cases: [Case; 3] = [
        ("x0_perturbed_[0.1,-0.1,0,0]", params, acrobot_sim::State::new(0.1, -0.1, 0.0, 0.0), None),
        ("plant_m2_plus_10pct", params.with_m2_scaled(1.1), acrobot_sim::State::zeros(), None),
        ("torque_noise", params, acrobot_sim::State::zeros(), Some((h.noise, h.seed.wrapping_add(1)))),
    ];
    for (name, pp, x0, noise) in cases {
        let plant = acrobot_sim::Plant::new(pp, acrobot_sim::Integrator::Rk4 { substeps: settings.substeps })?;
        let mut ctl = pol.hybrid(&settings)?;
        let mut opts = acrobot_sim::SampledOptions::new(period, settings.duration).with_u_max(settings.u_max);
        opts.torque_noise = noise;
        let traj = acrobot_sim::simulate_sampled(&plant, &mut ctl, &x0, &opts)?;
        let mut rv = super::hybrid::analyse(traj, period).value;
        if let Some((s, _)) = noise {
            rv["noise_std"] = json!(s);
        }
        rob.insert(name.to_string(), rv);
    }
    let rob = serde_json::Value::Object(rob);

    let mut md = String::new();
    writeln!(md, "## Task 5.4 — the RL hybrid beside the model-based hybrid\n")?;
    writeln!(
        md,
        "The course swing-up policy (`policies/swingup_course`) until the switching condition, then the balancing policy (`policies/balance`), both at {period} s on the course plant, \
         through the same switcher as the model-based hybrid (V = eᵀ S e with the LQR's S, course region as the gate); the entry level V ≤ {level:.3} comes from the balancing policy's \
         measured basin ({}). Both hybrids run from the same {} starts: hanging down with every component perturbed uniformly by ±{} (seed {}), {} s each \
         (`acrobot hybrid --controller rl|mpc-lqr --starts {} --seed {}`).\n",
        v["basin"]["level_from"].as_str().unwrap_or("?"),
        o.starts,
        h.perturbation,
        o.seed,
        h.duration,
        o.starts,
        o.seed
    )?;
    let cell = |x: Option<f64>, d: usize| x.map_or("—".to_string(), |y| format!("{y:.d$}"));
    writeln!(md, "| controller | success rate | median time to upright, successful runs [s] | median ∫u² dt, successful | peak \\|u\\|, successful [N·m] | median first region entry, all runs [s] |\n|---|---|---|---|---|---|")?;
    for c in [&*mb, &facts] {
        writeln!(
            md,
            "| {} | **{}** | {} | {} | {} | {} |",
            c.label,
            c.success_rate.map_or("—".into(), |r| format!("{:.0} %", 100.0 * r)),
            cell(c.median_time_to_upright_s, 2),
            cell(c.median_energy, 1),
            cell(c.max_abs_u, 2),
            cell(c.median_region_reached_s, 2)
        )?;
    }
    let goal = facts.success_rate.is_some_and(|r| r >= 0.9);
    writeln!(md, "\nThe issue's criterion (≥ 90 % of the starts reach the upright and hold it ≥ 10 s) is **{}** by the RL hybrid on these starts.\n", if goal { "met" } else { "not met" })?;
    let lb = &v["basin"]["lqr"];
    let bb = &v["basin"]["balancer"];
    let pct = |x: &serde_json::Value| x.as_f64().map_or("—".to_string(), |y| format!("{:.1} %", 100.0 * y));
    writeln!(
        md,
        "**Basins** ({} uniform samples per set, 5 s runs, |u| ≤ {} N·m, captured within 0.05 of upright): saturated LQR (period {} s) {} of the course region, {} of its quarter, {} of the ω = 0 slice inside the region; \
         balancing policy (period {} s) {} of the region, {} of the quarter, {} of the slice.\n",
        v["basin"]["samples_per_set"],
        h.mpc.u_max,
        lb["period"],
        pct(&lb["fraction_region"]),
        pct(&lb["fraction_quarter"]),
        pct(&lb["slice_fraction_in_region_at_zero_velocity"]),
        bb["period"],
        pct(&bb["fraction_region"]),
        pct(&bb["fraction_quarter"]),
        pct(&bb["slice_fraction_in_region_at_zero_velocity"])
    )?;
    let mut figures = vec![];
    for (name, title) in [("hybrid_rl_basins.svg", "Basins: saturated LQR vs balancing policy"), ("hybrid_rl.svg", "RL hybrid, first start")] {
        let p = sub.join(name);
        if p.is_file() {
            writeln!(md, "![{title}](figures/task54/{name})\n")?;
            figures.push(p);
        }
    }
    writeln!(md, "**Robustness runs of the RL hybrid** (the same three cases; the policies keep their nominal training plant):\n\n{ROB_HEADER}")?;
    facts.robustness = robustness_rows(&mut md, &rob)?;
    writeln!(md)?;
    let mut build = vec!["no model at run time, but a simulator of the plant (RK4, 10 substeps) for training".to_string()];
    for dir in [&sw, &ba] {
        let (pl, tr) = acrobot_rl::Policy::load(dir)?;
        build.push(format!(
            "`{}`: reward design `{}` ({} torque ±{} N·m, {} s period), PPO {} steps in {:.0} s of training",
            dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default(),
            pl.task.name,
            if pl.task.is_continuous() { "continuous" } else { "discrete" },
            pl.task.torque_limit.unwrap_or(f64::NAN),
            pl.task.acrobot.dt,
            tr.timesteps,
            tr.wall_s
        ));
    }
    build.push(format!("a basin estimate of the balancer to set the switch (V ≤ {level:.3})"));
    facts.build = build;
    let nums = json!({"rl_hybrid": {"success_rate": facts.success_rate, "median_switch_time_s": facts.median_time_to_upright_s, "median_energy": facts.median_energy, "max_abs_u": facts.max_abs_u, "basin": v["basin"], "robustness": rob}, "model_based": {"success_rate": mb.success_rate, "median_switch_time_s": mb.median_time_to_upright_s}, "starts": o.starts, "seed": o.seed});
    Ok((bags::report::ExtraSection { name: "Task 5.4".into(), markdown: md, figures, numbers: nums }, facts))
}

/// Task 5: the shipped policies evaluated now (deterministic, episodes reset with seeds 1000…).
fn rl_section(episodes: usize) -> anyhow::Result<bags::report::ExtraSection> {
    let mut md = String::new();
    writeln!(md, "## Task 5 — reinforcement learning (the shipped PPO policies, evaluated now)\n")?;
    writeln!(md, "Each policy in `policies/<task>/` is loaded (safetensors + JSON sidecar) and run deterministically for {episodes} episodes, episode i reset with seed 1000 + i, in its own task stack (plant, period, torque limit, reward, time limit).\n")?;
    writeln!(md, "| task | what | mean return ± std | success rate | mean episode length [steps] |\n|---|---|---|---|---|")?;
    let mut nums = serde_json::Map::new();
    for (task, what) in [
        ("acrobot-v1", "Task 5.1: Gymnasium Acrobot-v1 (discrete torque {−1, 0, 1})"),
        ("ocp-1.5", "Task 5.2: ±5 N·m, OCP-like reward, success height 1.5 m"),
        ("ocp-1.7", "Task 5.2: success height 1.7 m"),
        ("ocp-1.85", "Task 5.2: success height 1.85 m"),
        ("swingup", "Task 5.3: ±5 N·m swing-up reward, ends at h ≥ 1.8 m"),
    ] {
        let dir = super::rl::shipped_policy_dir(task);
        let (policy, _) = acrobot_rl::Policy::load(&dir).map_err(|e| anyhow::anyhow!("policy {}: {e}", dir.display()))?;
        let r = acrobot_rl::evaluate(&policy, episodes, 1000, true)?;
        writeln!(md, "| `{task}` | {what} | {:.1} ± {:.1} | {:.0} % | {:.1} |", r.mean_reward, r.std_reward, 100.0 * r.success_rate, r.mean_length)?;
        nums.insert(task.into(), json!({"mean_reward": r.mean_reward, "std_reward": r.std_reward, "success_rate": r.success_rate, "mean_length": r.mean_length, "episodes": r.episodes}));
    }
    writeln!(md)?;
    Ok(bags::report::ExtraSection { name: "Task 5".into(), markdown: md, figures: vec![], numbers: serde_json::Value::Object(nums) })
}

/// The CLI-computed sections and the facts for the Task 6 discussion. A failing RL part is
/// left out with a note (the report lists the sections it has).
pub fn study_sections(fig_dir: &std::path::Path, o: &StudyOptions) -> anyhow::Result<(Vec<bags::report::ExtraSection>, Option<bags::discussion::StudyFacts>)> {
    o.validate()?;
    std::fs::create_dir_all(fig_dir)?;
    let mut extra = Vec::new();
    let mut facts = None;
    let mut hybrid = None;
    if o.hybrid {
        let (sec, mb, hd) = hybrid_section(fig_dir, o)?;
        extra.push(sec);
        hybrid = Some((mb, hd));
    }
    if o.rl {
        extra.push(rl_section(o.rl_episodes)?);
        if let Some((mb, hd)) = &mut hybrid {
            match rl_hybrid_section(fig_dir, o, hd, mb) {
                Ok((sec, rl)) => {
                    extra.push(sec);
                    facts = Some(bags::discussion::StudyFacts { starts: o.starts, seed: o.seed, perturbation: hd.args.perturbation, controllers: vec![mb.clone(), rl] });
                }
                Err(e) => eprintln!("report: Task 5.4 left out: {e:#}"),
            }
        }
    }
    if facts.is_none() {
        if let Some((mb, hd)) = hybrid {
            facts = Some(bags::discussion::StudyFacts { starts: o.starts, seed: o.seed, perturbation: hd.args.perturbation, controllers: vec![mb] });
        }
    }
    Ok((extra, facts))
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let out = common.out_dir()?.to_path_buf();
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir)?;
    let so = StudyOptions { hybrid: !args.no_hybrid, rl: !args.no_rl, rl_episodes: args.rl_episodes, starts: args.starts, seed: args.seed };
    let (extra, facts) = study_sections(&fig_dir, &so)?;
    let opts = bags::report::ReportOptions { out_dir: out, bags: args.bags.clone(), ocp: !args.no_ocp, extra, facts, ..Default::default() };
    let rep = bags::report::generate(&opts)?;
    common.note(format!("wrote {} ({} figures; sections: {})", rep.markdown.display(), rep.figures.len(), rep.sections.join(", ")));
    let v = json!({"report": rep.markdown, "figures": rep.figures, "sections": rep.sections, "numbers": rep.numbers});
    common.emit(&v, || format!("{}", rep.markdown.display()));
    Ok(())
}
