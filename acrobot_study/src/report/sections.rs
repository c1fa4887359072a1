//! The study's own sections of the report, computed in process: the model-based hybrid
//! (Tasks 3.2 and 4), the shipped policies (Task 5), the RL hybrid beside the model-based one
//! on the same seeded starts (Task 5.4), and the robustness protocol for both hybrids and the
//! saturated LQR — every run judged by the one success definition, with the designs and
//! defaults `acrobot hybrid` and `acrobot robustness` use, so the numbers are the ones those
//! commands print.

use std::fmt::Write as _;
use std::path::PathBuf;

use acrobot_viz::{HLine, Panel, Series};
use serde_json::json;

use crate::design::artifact;
use crate::error::{Result, StudyError};
use crate::{run_batch, run_nominal, ControllerKind, Design, Scenario, Starts};

/// A section of the report computed apart from Tasks 1–3 and 6 (the study's, or a caller's).
#[derive(Clone, Debug, Default)]
pub struct ExtraSection {
    /// Short name for the section list, e.g. `Task 4`.
    pub name: String,
    /// Markdown, starting with its `##` heading.
    pub markdown: String,
    pub figures: Vec<PathBuf>,
    pub numbers: serde_json::Value,
}

/// What the study sections compute (`acrobot report` defaults; `acrobot demo` turns the robustness protocol off).
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// Tasks 3.2 and 4 (MPC tracking, hybrid MPC → LQR, robustness runs).
    pub hybrid: bool,
    /// Task 5 (shipped policies) and Task 5.4 (RL hybrid vs model-based on the same starts).
    pub rl: bool,
    pub rl_episodes: usize,
    pub starts: usize,
    pub seed: u64,
    /// Run length of every study run [s].
    pub duration: f64,
    /// The robustness protocol section.
    pub robustness: bool,
}

impl Default for StudyOptions {
    fn default() -> Self {
        Self {
            hybrid: true,
            rl: true,
            rl_episodes: 100,
            starts: 50,
            seed: 1,
            duration: crate::DEFAULT_DURATION_S,
            robustness: true,
        }
    }
}

impl StudyOptions {
    pub fn validate(&self) -> Result<()> {
        if self.starts < 2 {
            return Err(StudyError::bad("starts", format!("must be >= 2 (perturbed starts), got {}", self.starts)));
        }
        if self.rl_episodes == 0 {
            return Err(StudyError::bad("rl_episodes", "must be >= 1"));
        }
        crate::success::check_duration(self.duration, &crate::success::SuccessCriterion::default())?;
        Ok(())
    }
}

/// The facts of a batch for the discussion.
fn batch_facts(label: &str, b: &crate::BatchSummary) -> crate::report::discussion::ControllerFacts {
    crate::report::discussion::ControllerFacts {
        label: label.into(),
        success_rate: Some(b.success_rate),
        median_time_to_upright_s: b.median_time_to_upright_s,
        median_energy: b.median_energy,
        max_abs_u: b.max_abs_u,
        median_region_reached_s: b.median_reached_s,
        ..Default::default()
    }
}

/// The seeded perturbed starts of Task 5.4 (the draw of `acrobot hybrid --starts N --seed S`).
fn seeded(o: &StudyOptions) -> Scenario {
    Scenario { starts: Starts::Perturbed { amplitude: 0.05 }, ..Default::default() }.with_duration(o.duration)
}

/// Tasks 3.2 and 4: the model-based hybrid's nominal run (figure and table) and its batch.
fn hybrid_section(
    fig_dir: &std::path::Path,
    o: &StudyOptions,
    d: &Design,
) -> Result<(ExtraSection, crate::report::discussion::ControllerFacts)> {
    let Design::MpcLqr(m) = d else {
        return Err(StudyError::design("mpc-lqr", "the model-based section needs the mpc-lqr design"));
    };
    let nominal = Scenario { starts: Starts::Nominal, ..Default::default() }.with_duration(o.duration);
    let r = run_nominal(d, &nominal)?;
    let v = &r.metrics;
    let t = &r.traj.t;
    let fig = fig_dir.join("task4_hybrid.svg");
    let mut angles = Panel::new("Angles", "t [s]", "rad")
        .with(Series::line("θ1", t.clone(), r.traj.x.iter().map(|x| x[0]).collect()))
        .with(Series::line("θ2", t.clone(), r.traj.x.iter().map(|x| x[1]).collect()))
        .hline(HLine::new(std::f64::consts::PI, "π"));
    let mut u = Panel::new("Torque (|u| ≤ u_max)", "t [s]", "u [N m]").with(Series::line(
        "u",
        t[..r.traj.u.len()].to_vec(),
        r.traj.u.clone(),
    ));
    if let Some(ts) = v.switch_time_s {
        let shade = acrobot_viz::Shade {
            x0: ts,
            x1: *t.last().unwrap_or(&ts),
            label: "LQR (stabilize)".into(),
            color: (200, 230, 200),
        };
        angles = angles.shade(shade.clone());
        u = u.shade(shade);
    }
    acrobot_viz::save_panels(&fig, "Tasks 3.2 and 4: MPC swing-up tracking, then LQR", &[angles, u], 1)?;
    let f = |x: Option<f64>| x.map_or("—".to_string(), |x| format!("{x:.3}"));
    let o_ = &m.options;
    let mut md = String::new();
    writeln!(md, "## Tasks 3.2 and 4 — MPC tracking of the swing-up and the hybrid controller\n")?;
    writeln!(
        md,
        "From hanging down, the LTV-MPC tracks the swing-up reference (`{}`, horizon N = {}, period {} s, |u| ≤ {} N·m) until the state enters the \
         saturated LQR's estimated basin {{x : (x − x*)ᵀ S (x − x*) ≤ {:.2}}} (level from the {}; from {} sampled starts per set: {:.1} % of the course's \
         upright region and {:.1} % of a quarter-size region are captured), then the LQR (Q = diag({:?}), R = {}) holds the upright. {} s run, judged by the study's \
         success definition (ends within (0.1, 0.1, 0.5, 0.5) of upright, in the course region for the last 10 s, in `stabilize` meanwhile).\n",
        o_.trajectory.display(),
        o_.horizon,
        o_.period,
        o_.u_max,
        m.switch.level,
        m.switch.level_from,
        o_.basin_samples,
        100.0 * m.switch.basin.fraction_region,
        100.0 * m.switch.basin.fraction_quarter,
        o_.lqr_q,
        o_.lqr_r,
        o.duration
    )?;
    writeln!(
        md,
        "| success | region reached [s] | stayed from [s] | switch [s] | settled [s] | ∫u² dt | max \\|u\\| | \\|Δu\\| at the switch | MPC solve median / p99 / max [ms] |\n|---|---|---|---|---|---|---|---|---|\n| {} | {} | {} | {} | {} | {:.3} | {:.3} | {} | {:.3} / {:.3} / {:.3} |\n",
        if v.success { "yes" } else { "no" },
        f(v.verdict.reached_s),
        f(v.verdict.stayed_from_s),
        f(v.switch_time_s),
        f(v.settle_time_s),
        v.energy,
        v.max_abs_u,
        f(v.switch_du),
        v.solve_time_s.median * 1e3,
        v.solve_time_s.p99 * 1e3,
        v.solve_time_s.max * 1e3,
    )?;
    writeln!(md, "![Hybrid run](figures/task4_hybrid.svg)\n")?;
    let batch = run_batch(d, &seeded(o), o.starts, o.seed)?;
    let mut facts = batch_facts(ControllerKind::MpcLqr.label(), &batch.summary);
    facts.basin_fraction_region = Some(m.switch.basin.fraction_region);
    facts.basin_fraction_quarter = Some(m.switch.basin.fraction_quarter);
    let p = d.model();
    facts.build = vec![
        format!("the plant model (m1 = {}, m2 = {}, l1 = {}, l2 = {}, lc1 = {}, lc2 = {}, I1 = {}, I2 = {}) with its analytic linearization", p.m1, p.m2, p.l1, p.l2, p.lc1, p.lc2, p.i1, p.i2),
        format!("the swing-up OCP solved offline into the reference `{}` (Task 3.1)", o_.trajectory.display()),
        format!("an LTV-MPC (N = {}, period {} s, a QP per step: median {:.2} ms, max {:.2} ms in the nominal run)", o_.horizon, o_.period, v.solve_time_s.median * 1e3, v.solve_time_s.max * 1e3),
        format!("the upright LQR (Q = diag({:?}), R = {}) and its basin estimate ({} + {} sampled runs, {}² slice) to set the switch", o_.lqr_q, o_.lqr_r, o_.basin_samples, o_.basin_samples, o_.basin_grid),
        "no training".into(),
    ];
    let nums = json!({"nominal": v, "seeded_starts": {"starts": o.starts, "seed": o.seed, "summary": batch.summary}});
    Ok((ExtraSection { name: "Tasks 3.2 and 4".into(), markdown: md, figures: vec![fig], numbers: nums }, facts))
}

/// Task 5.4: the RL hybrid on the same seeded starts as the model-based one, side by side.
fn rl_hybrid_section(
    o: &StudyOptions,
    rl: &Design,
    mb: &crate::report::discussion::ControllerFacts,
) -> Result<(ExtraSection, crate::report::discussion::ControllerFacts)> {
    let Design::Rl(r) = rl else { return Err(StudyError::design("rl", "the RL section needs the rl design")) };
    let batch = run_batch(rl, &seeded(o), o.starts, o.seed)?;
    let mut facts = batch_facts(ControllerKind::Rl.label(), &batch.summary);
    let period = r.policies.period();
    let mut md = String::new();
    writeln!(md, "## Task 5.4 — the RL hybrid beside the model-based hybrid\n")?;
    writeln!(
        md,
        "The course swing-up policy (`{}`) until the switching condition, then the balancing policy (`{}`), both at {period} s on the course plant, \
         through the same switcher as the model-based hybrid (V = eᵀ S e with the LQR's S, course region as the gate; entry level V ≤ {:.3e}, i.e. {}). \
         Both hybrids run from the same {} starts: hanging down with every component perturbed uniformly by ±0.05 (seed {}), {} s each, judged by the one success definition \
         (`acrobot hybrid --controller rl|mpc-lqr --starts {} --seed {}` prints the same rates).\n",
        r.options.swingup_policy.display(),
        r.options.balance_policy.display(),
        r.settings.enter_level,
        if r.settings.enter_level >= crate::design::RL_GATE_ONLY_LEVEL { "the course region alone" } else { "a level set" },
        o.starts,
        o.seed,
        o.duration,
        o.starts,
        o.seed
    )?;
    let cell = |x: Option<f64>, d: usize| x.map_or("—".to_string(), |y| format!("{y:.d$}"));
    writeln!(md, "| controller | success rate | median time to upright, successful runs [s] | median ∫u² dt, successful | peak \\|u\\|, successful [N·m] | median first region entry, all runs [s] |\n|---|---|---|---|---|---|")?;
    for c in [mb, &facts] {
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
    writeln!(
        md,
        "\nThe course's criterion (≥ 90 % of the starts succeed) is **{}** by the RL hybrid on these starts.\n",
        if goal { "met" } else { "not met" }
    )?;
    let mut build =
        vec!["no model at run time, but a simulator of the plant (RK4, 10 substeps) for training".to_string()];
    for dir in [&r.options.swingup_policy, &r.options.balance_policy] {
        let (pl, tr) = acrobot_rl::Policy::load(&artifact(dir)).map_err(|e| StudyError::design("rl", e))?;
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
    facts.build = build;
    let nums = json!({"rl_hybrid": batch.summary, "model_based_success_rate": mb.success_rate, "starts": o.starts, "seed": o.seed});
    Ok((ExtraSection { name: "Task 5.4".into(), markdown: md, figures: vec![], numbers: nums }, facts))
}

/// The robustness protocol for the hybrids and the saturated LQR, with the leaderboard's best.
fn robustness_section(
    fig_dir: &std::path::Path,
    designs: &[&Design],
    facts: &mut [&mut crate::report::discussion::ControllerFacts],
) -> Result<ExtraSection> {
    use crate::robustness::{evaluate, plot, Criterion, Protocol};
    let p = Protocol::default();
    let mut results = vec![];
    for d in designs {
        eprintln!(
            "report: robustness protocol for {} ({} runs)...",
            d.kind().as_str(),
            9 * p.levels + 2 * p.levels * p.repetitions + 2 * p.levels
        );
        results.push(evaluate(d, &p, &|_, _| {})?);
    }
    for (f, r) in facts.iter_mut().zip(&results) {
        f.robustness = Criterion::ALL
            .iter()
            .filter_map(|c| {
                r.criteria.get(*c).map(|s| (format!("{} ({:.0} % of levels)", c.as_str(), 100.0 * s), s >= 0.5))
            })
            .collect();
    }
    let fig = fig_dir.join("robustness.svg");
    plot(&results, &fig)?;
    let mut md = String::new();
    writeln!(md, "## Robustness — the RealAIGym acrobot protocol\n")?;
    writeln!(
        md,
        "Each criterion varied alone in {} levels while the controller keeps its nominal design, every run from the controller's nominal start, {} s, judged by the one success definition \
         (`acrobot robustness --controller mpc-lqr,rl,tvlqr-lqr,mpc-lqr-robust,nmpc-lqr,lqr` prints the same table). Model: m1·lc1, I1, m2·lc2, m2, I2 at 0.75–1.25×, b1, b2 ∈ [−0.1, 0.1], cf1, cf2 ∈ [−0.2, 0.2]; \
         velocity noise σ ∈ [0, 0.5] rad/s and torque noise σ ∈ [0, 1.1] N·m ({} runs per level, a level succeeds when more than half do); torque response k ∈ [0.1, 2]; delay ∈ [0, 0.04] s. \
         Overall = the mean of the five. The leaderboard's row is its published best (its plant, 6 N·m limit, 10 s runs and any-time ε success differ from the course's).\n",
        p.levels,
        p.scenario.duration,
        p.repetitions
    )?;
    md += &crate::robustness::table(&results);
    writeln!(md, "\nModel criterion per parameter (fraction of levels that succeed):\n")?;
    writeln!(
        md,
        "| controller | {} |\n|---|{}",
        crate::robustness::ModelParam::ALL.map(|m| m.as_str()).join(" | "),
        "---|".repeat(9)
    )?;
    for r in &results {
        let cells: Vec<String> = crate::robustness::ModelParam::ALL
            .iter()
            .map(|m| format!("{:.0} %", 100.0 * r.model_parameters.get(m.as_str()).copied().unwrap_or(f64::NAN)))
            .collect();
        writeln!(md, "| {} | {} |", r.controller, cells.join(" | "))?;
    }
    writeln!(md, "\n![Robustness](figures/robustness.svg)\n")?;
    Ok(ExtraSection {
        name: "Robustness".into(),
        markdown: md,
        figures: vec![fig],
        numbers: serde_json::to_value(&results).unwrap_or_default(),
    })
}

/// Task 5: the shipped policies evaluated now (deterministic, episodes reset with seeds 1000…).
fn rl_section(episodes: usize) -> Result<ExtraSection> {
    let mut md = String::new();
    writeln!(md, "## Task 5 — reinforcement learning (the shipped PPO policies, evaluated now)\n")?;
    writeln!(md, "Each policy in `policies/<task>/` is loaded (safetensors + JSON sidecar) and run deterministically for {episodes} episodes, episode i reset with seed 1000 + i, in its own task stack (plant, period, torque limit, reward, time limit).\n")?;
    writeln!(
        md,
        "| task | what | mean return ± std | success rate | mean episode length [steps] |\n|---|---|---|---|---|"
    )?;
    let mut nums = serde_json::Map::new();
    for (task, what) in [
        ("acrobot-v1", "Task 5.1: Gymnasium Acrobot-v1 (discrete torque {−1, 0, 1})"),
        ("ocp-1.5", "Task 5.2: ±5 N·m, OCP-like reward, success height 1.5 m"),
        ("ocp-1.7", "Task 5.2: success height 1.7 m"),
        ("ocp-1.85", "Task 5.2: success height 1.85 m"),
        ("swingup", "Task 5.3: ±5 N·m swing-up reward, ends at h ≥ 1.8 m"),
    ] {
        let dir = artifact(&std::path::Path::new("policies").join(task));
        let (policy, _) = acrobot_rl::Policy::load(&dir)
            .map_err(|e| StudyError::design("rl", format!("policy {}: {e}", dir.display())))?;
        let r = acrobot_rl::evaluate(&policy, episodes, 1000, true).map_err(|e| StudyError::design("rl", e))?;
        writeln!(
            md,
            "| `{task}` | {what} | {:.1} ± {:.1} | {:.0} % | {:.1} |",
            r.mean_reward,
            r.std_reward,
            100.0 * r.success_rate,
            r.mean_length
        )?;
        nums.insert(task.into(), json!({"mean_reward": r.mean_reward, "std_reward": r.std_reward, "success_rate": r.success_rate, "mean_length": r.mean_length, "episodes": r.episodes}));
    }
    writeln!(md)?;
    Ok(ExtraSection { name: "Task 5".into(), markdown: md, figures: vec![], numbers: serde_json::Value::Object(nums) })
}

/// The CLI-computed sections and the facts for the Task 6 discussion (also for `acrobot demo`).
pub fn study_sections(
    fig_dir: &std::path::Path,
    o: &StudyOptions,
) -> Result<(Vec<ExtraSection>, Option<crate::report::discussion::StudyFacts>)> {
    o.validate()?;
    std::fs::create_dir_all(fig_dir).map_err(|e| StudyError::io(fig_dir, e))?;
    let mut extra = Vec::new();
    let mut controllers = vec![];
    let mb_design = if o.hybrid { Some(Design::default_for(ControllerKind::MpcLqr)?) } else { None };
    let rl_design = if o.rl { Some(Design::default_for(ControllerKind::Rl)?) } else { None };
    if let Some(d) = &mb_design {
        let (sec, mb) = hybrid_section(fig_dir, o, d)?;
        extra.push(sec);
        controllers.push(mb);
    }
    if o.rl {
        extra.push(rl_section(o.rl_episodes)?);
    }
    if let (Some(rl), Some(mb)) = (&rl_design, controllers.first()) {
        let (sec, f) = rl_hybrid_section(o, rl, mb)?;
        extra.push(sec);
        controllers.push(f);
    }
    if o.robustness {
        // The two shipped hybrids first (their facts go to the discussion), then the robust
        // model-based routes and the saturated LQR, each with its row.
        // The domain-randomized RL hybrid (issue 14) sits beside the nominal one when its
        // policies are shipped.
        let dr_shipped = [crate::design::DR_SWINGUP_POLICY, crate::design::DR_BALANCE_POLICY]
            .iter()
            .all(|d| artifact(std::path::Path::new(d)).join("policy.json").exists());
        let rl_dr = if o.rl && dr_shipped { Some(Design::default_for(ControllerKind::RlDr)?) } else { None };
        let others =
            [ControllerKind::TvlqrLqr, ControllerKind::MpcLqrRobust, ControllerKind::NmpcLqr, ControllerKind::Lqr]
                .into_iter()
                .map(Design::default_for)
                .collect::<Result<Vec<_>>>()?;
        let designs: Vec<&Design> =
            mb_design.iter().chain(rl_design.iter()).chain(rl_dr.iter()).chain(others.iter()).collect();
        let mut refs: Vec<&mut crate::report::discussion::ControllerFacts> = controllers.iter_mut().collect();
        extra.push(robustness_section(fig_dir, &designs, &mut refs)?);
    }
    let facts = (!controllers.is_empty()).then_some(crate::report::discussion::StudyFacts {
        starts: o.starts,
        seed: o.seed,
        perturbation: 0.05,
        controllers,
    });
    Ok((extra, facts))
}
