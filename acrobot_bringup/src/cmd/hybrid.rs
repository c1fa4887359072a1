//! `acrobot hybrid`: course Tasks 4 and 5.4 — the swing-up → balance hybrids of the study
//! (`--controller mpc-lqr`: MPC tracking → saturated LQR; `--controller rl`: swing-up policy
//! → balancing policy), designed and run by `acrobot_study` and judged by its one success
//! definition. One run from hanging down (`--starts 1`), or N seeded perturbed starts.
//! Figures: the first run (states with the stabilize phase shaded, u, tip height), its GIF
//! and, for `mpc-lqr`, the basin slice with the switch set.
//!
//! `--write-balance-task FILE` (with `--controller rl`) writes the balance task with the
//! states the swing-up policy arrives in added to its start mixture (the balancer's second
//! training round). With `--task-base TASK` (and `rl` or `rl-dr`) the states are instead
//! where the whole hybrid hands over on the base task's randomized plants
//! ([`acrobot_study::handover`]), written into that task; `--write-retry-task FILE` writes the
//! base swing-up task with the states where a failed catch falls back to the swing-up.

use std::f64::consts::PI;
use std::path::PathBuf;

use acrobot_control::hybrid::BasinEstimate;
use acrobot_rl::course_task::{self, StartComponent};
use acrobot_rl::hybrid_rl;
use acrobot_sim::metrics::UprightRegion;
use acrobot_sim::model::tip_height;
use acrobot_sim::{Mode, Trajectory};
use acrobot_study::design::{
    v_slice, Design, MpcLqrDesign, MpcLqrOptions, RlDesign, RlOptions, RobustOptions, TrackerKind,
};
use acrobot_study::handover::Handover;
use acrobot_study::{run_batch, run_one, ControllerKind, Scenario, Starts};
use acrobot_viz::{save_panels, HLine, Panel, Series, Shade};
use anyhow::Context;
use nalgebra::Matrix4;
use serde_json::json;

use super::track::{gif, state_panels, MpcArgs};
use crate::common::{parse_list, Common};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub mpc: MpcArgs,
    /// Swing-up/stabilize pair: `mpc-lqr`, `rl`, `rl-dr`, `tvlqr-lqr`, `mpc-lqr-robust` or `nmpc-lqr`.
    #[arg(long, default_value = "mpc-lqr")]
    pub controller: String,
    /// Number of runs: 1 = from hanging down; N > 1 adds uniform perturbations of every component.
    #[arg(long, default_value_t = 1)]
    pub starts: usize,
    /// Seed of the perturbed starts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Half-width of the uniform start perturbation of each component [rad, rad/s].
    #[arg(long, default_value_t = 0.05)]
    pub perturbation: f64,
    /// Simulated time of each run [s] (the study's default; success needs a 10 s final hold).
    #[arg(long, default_value_t = acrobot_study::DEFAULT_DURATION_S)]
    pub duration: f64,
    /// Diagonal of the LQR's Q (its S shapes the switch set V = eᵀ S e).
    #[arg(long, default_value = "10,10,1,1")]
    pub lqr_q: String,
    /// The LQR's R.
    #[arg(long, default_value_t = 1.0)]
    pub lqr_r: f64,
    /// Samples per set (course region, quarter region) of the LQR basin estimate.
    #[arg(long, default_value_t = 400)]
    pub basin_samples: usize,
    /// Seed of the basin samples (part of the design, not of the evaluated starts).
    #[arg(long, default_value_t = 0)]
    pub basin_seed: u64,
    /// Grid size of the θ1–θ2 basin slice.
    #[arg(long, default_value_t = 41)]
    pub basin_grid: usize,
    /// Swing-up policy directory (`rl`; default: the shipped policies/swingup_course).
    #[arg(long)]
    pub swingup_policy: Option<PathBuf>,
    /// Balancing policy directory (`rl`; default: the shipped policies/balance).
    #[arg(long)]
    pub balance_policy: Option<PathBuf>,
    /// Entry level c_in of the RL hybrid (default: the shipped one, the course region alone).
    #[arg(long)]
    pub rl_level: Option<f64>,
    /// Write the balance task with the swing-up arrival states to this JSON file and exit.
    #[arg(long)]
    pub write_balance_task: Option<PathBuf>,
    /// With `--write-balance-task` / `--write-retry-task`: start from this task file instead of the
    /// `balance` preset, and record where the whole hybrid switches (into stabilize for a balance
    /// task; back to the swing-up after a failed catch for a retry task) in `--starts` runs from
    /// hanging down (±`--perturbation`, `--seed`), each on a plant and disturbances drawn from the
    /// file's `randomization` (none: the nominal plant). The states replace the file's recorded
    /// start states; its boxes, randomization and observation stay.
    #[arg(long)]
    pub task_base: Option<PathBuf>,
    /// Write the `--task-base` swing-up task with the hybrid's retry states (where a failed catch
    /// falls back to the swing-up) added to its start mixture, as many episodes as its other
    /// starts, and exit.
    #[arg(long)]
    pub write_retry_task: Option<PathBuf>,
    /// Reference of `tvlqr-lqr` / `mpc-lqr-robust` (default: the shipped 4.25 N·m swing-up;
    /// `--trajectory` is the `mpc-lqr` reference).
    #[arg(long)]
    pub robust_trajectory: Option<PathBuf>,
    /// `tvlqr-lqr` / `mpc-lqr-robust` / `rl-dr`: act on the raw measurement (no state estimator).
    #[arg(long)]
    pub no_estimator: bool,
    /// `tvlqr-lqr` / `mpc-lqr-robust`: the delay the estimator's predictor compensates [s].
    #[arg(long)]
    pub estimator_delay: Option<f64>,
    /// `tvlqr-lqr` / `mpc-lqr-robust`: tracking-error threshold of the energy fallback.
    #[arg(long)]
    pub fallback_threshold: Option<f64>,
    /// A fixed switch level c_in instead of the basin estimate (robust hybrids).
    #[arg(long)]
    pub enter_level: Option<f64>,
    /// `nmpc-lqr`: the NMPC horizon N (periods; default 50 = 1 s at h = 0.02 s).
    #[arg(long)]
    pub nmpc_horizon: Option<usize>,
    /// Skip the GIF (faster).
    #[arg(long)]
    pub no_gif: bool,
}

fn four(s: &str, what: &str) -> anyhow::Result<[f64; 4]> {
    let v = parse_list(s, what)?;
    anyhow::ensure!(v.len() == 4, "{what} needs 4 numbers, got {}", v.len());
    Ok([v[0], v[1], v[2], v[3]])
}

/// The design the arguments describe (defaults: the study's shipped designs).
pub fn design(args: &Args) -> anyhow::Result<Design> {
    let kind: ControllerKind = args.controller.parse()?;
    let (lqr_q, lqr_r) = (four(&args.lqr_q, "--lqr-q")?, args.lqr_r);
    Ok(match kind {
        ControllerKind::MpcLqr => {
            let m = &args.mpc;
            let o = MpcLqrOptions {
                trajectory: m.trajectory.clone(),
                horizon: m.horizon,
                period: m.period,
                q: four(&m.q, "--q")?,
                r: m.r,
                terminal: m.terminal.clone(),
                u_max: m.u_max,
                lqr_q,
                lqr_r,
                basin_samples: args.basin_samples,
                basin_seed: args.basin_seed,
                basin_grid: args.basin_grid,
                ..Default::default()
            };
            Design::MpcLqr(Box::new(MpcLqrDesign::new(o)?))
        }
        ControllerKind::Rl | ControllerKind::RlDr => {
            let d = if kind == ControllerKind::RlDr { RlOptions::domain_randomized() } else { RlOptions::default() };
            let o = RlOptions {
                swingup_policy: args.swingup_policy.clone().unwrap_or(d.swingup_policy),
                balance_policy: args.balance_policy.clone().unwrap_or(d.balance_policy),
                lqr_q,
                lqr_r,
                enter_level: args.rl_level.unwrap_or(d.enter_level),
                u_max: args.mpc.u_max,
                estimator: if args.no_estimator { None } else { d.estimator },
            };
            Design::Rl(Box::new(RlDesign::of_kind(kind, o)?))
        }
        ControllerKind::TvlqrLqr | ControllerKind::MpcLqrRobust | ControllerKind::NmpcLqr => {
            let tracker = match kind {
                ControllerKind::TvlqrLqr => TrackerKind::Tvlqr,
                ControllerKind::MpcLqrRobust => TrackerKind::Mpc,
                _ => TrackerKind::Nmpc,
            };
            Design::robust(robust_options(args, tracker, lqr_q, lqr_r)?)?
        }
        ControllerKind::Lqr => anyhow::bail!(acrobot_study::StudyError::bad(
            "controller",
            "`lqr` is not a hybrid: use `acrobot lqr` or `acrobot robustness --controller lqr`"
        )),
    })
}

/// The robust hybrid's options: its defaults, with the arguments that apply to it.
fn robust_options(args: &Args, tracker: TrackerKind, lqr_q: [f64; 4], lqr_r: f64) -> anyhow::Result<RobustOptions> {
    let mut o = RobustOptions::with_tracker(tracker);
    o.period = args.mpc.period;
    o.u_max = args.mpc.u_max;
    (o.lqr_q, o.lqr_r) = (lqr_q, lqr_r);
    (o.basin_samples, o.basin_seed, o.basin_grid) = (args.basin_samples, args.basin_seed, args.basin_grid);
    o.enter_level = args.enter_level;
    if tracker == TrackerKind::Mpc {
        o.horizon = args.mpc.horizon;
    }
    if let (TrackerKind::Nmpc, Some(n)) = (tracker, args.nmpc_horizon) {
        o.horizon = n;
    }
    if let Some(t) = &args.robust_trajectory {
        o.trajectory = t.clone();
    }
    if let Some(th) = args.fallback_threshold {
        o.fallback.threshold = th;
    }
    if args.no_estimator {
        o.estimator = None;
    } else if let (Some(d), Some(e)) = (args.estimator_delay, o.estimator.as_mut()) {
        e.delay_s = d;
    }
    Ok(o)
}

/// The scenario of `--starts/--perturbation/--duration`.
pub fn scenario(args: &Args) -> anyhow::Result<Scenario> {
    anyhow::ensure!(args.starts >= 1, acrobot_study::StudyError::bad("starts", "must be >= 1"));
    let starts = if args.starts == 1 { Starts::Nominal } else { Starts::Perturbed { amplitude: args.perturbation } };
    let s = Scenario { starts, duration: args.duration, ..Default::default() };
    s.validate()?;
    Ok(s)
}

fn stabilize_shades(traj: &Trajectory, label: &str) -> Vec<Shade> {
    let mut out = Vec::new();
    let mut k0 = None;
    for k in 0..=traj.controls.len() {
        let stab = k < traj.controls.len() && traj.controls[k].mode == Mode::Stabilize;
        match (stab, k0) {
            (true, None) => k0 = Some(k),
            (false, Some(s)) => {
                out.push(Shade { x0: traj.t[s], x1: traj.t[k], label: label.into(), color: (190, 230, 190) });
                k0 = None;
            }
            _ => {}
        }
    }
    out
}

fn plot_run(
    path: &std::path::Path,
    title: &str,
    traj: &Trajectory,
    p: &acrobot_sim::AcrobotParams,
    u_max: f64,
) -> anyhow::Result<()> {
    let shades = stabilize_shades(traj, "stabilize");
    let mut panels = state_panels(&traj.t, &traj.x, None);
    panels[0] = panels[0].clone().hline(HLine::new(PI, "π (upright)"));
    let tu: Vec<f64> = traj.t[..traj.u.len()].to_vec();
    panels.push(
        Panel::new("torque", "time [s]", "u [N·m]")
            .with(Series::line("u", tu, traj.u.clone()))
            .hline(HLine::new(u_max, "+u_max"))
            .hline(HLine::new(-u_max, "−u_max")),
    );
    let tip: Vec<f64> = traj.x.iter().map(|x| tip_height(p, x)).collect();
    panels.push(
        Panel::new("tip height", "time [s]", "height [m]")
            .with(Series::line("tip height", traj.t.clone(), tip))
            .hline(HLine::new(p.l1 + p.l2, "upright")),
    );
    for pl in panels.iter_mut() {
        pl.shades = shades.clone();
    }
    save_panels(path, title, &panels, 2)?;
    Ok(())
}

/// The ω = 0 section of the switch set {eᵀ S e ≤ c}: e_θ(φ) = √c · V Λ^{−1/2} [cos φ, sin φ], S_θθ = V Λ Vᵀ.
fn level_ellipse(s: &Matrix4<f64>, c: f64) -> (Vec<f64>, Vec<f64>) {
    let m = nalgebra::Matrix2::new(s[(0, 0)], s[(0, 1)], s[(1, 0)], s[(1, 1)]);
    let eig = m.symmetric_eigen();
    let (mut xs, mut ys) = (Vec::with_capacity(121), Vec::with_capacity(121));
    if eig.eigenvalues.iter().all(|l| *l > 0.0) && c.is_finite() && c > 0.0 {
        for i in 0..=120 {
            let phi = 2.0 * PI * i as f64 / 120.0;
            let z =
                nalgebra::Vector2::new(phi.cos() / eig.eigenvalues[0].sqrt(), phi.sin() / eig.eigenvalues[1].sqrt())
                    * c.sqrt();
            let e = eig.eigenvectors * z;
            xs.push(e[0]);
            ys.push(e[1]);
        }
    }
    (xs, ys)
}

fn plot_basin(
    path: &std::path::Path,
    slice: &[(f64, f64, bool)],
    basin: &BasinEstimate,
    s: &Matrix4<f64>,
    level: f64,
) -> anyhow::Result<()> {
    let (mut cx, mut cy, mut fx, mut fy) = (vec![], vec![], vec![], vec![]);
    for (a, b, c) in slice {
        let (xs, ys) = if *c { (&mut cx, &mut cy) } else { (&mut fx, &mut fy) };
        xs.push(*a);
        ys.push(*b);
    }
    let r = UprightRegion::default();
    let box_x = vec![-r.th1, r.th1, r.th1, -r.th1, -r.th1];
    let box_y = vec![-r.th2, -r.th2, r.th2, r.th2, -r.th2];
    let (ex, ey) = level_ellipse(s, level);
    let title = format!(
        "ω = 0 slice; sampled: {:.0} % of region, {:.0} % of quarter captured",
        100.0 * basin.fraction_region,
        100.0 * basin.fraction_quarter
    );
    let panel = Panel::new(title, "θ1 − π [rad]", "θ2 [rad]")
        .with(Series::points("captured", cx, cy).with_color((30, 150, 30)))
        .with(Series::points("not captured", fx, fy).with_color((200, 40, 40)))
        .with(Series::line("course region", box_x, box_y).with_color((0, 0, 0)))
        .with(Series::line("switch set V ≤ c_in (ω = 0)", ex, ey).with_color((230, 140, 0)));
    save_panels(path, "Saturated LQR basin (|u| ≤ 5 N·m)", &[panel], 1)?;
    Ok(())
}

/// What the design found (basin, level) for the JSON.
fn design_json(d: &Design) -> serde_json::Value {
    match d {
        Design::MpcLqr(m) => {
            let b = &m.switch.basin;
            let r = UprightRegion::default();
            let failures_inside = m
                .switch
                .slice
                .iter()
                .filter(|(a, b, c)| {
                    !*c && a.abs() < r.th1 && b.abs() < r.th2 && v_slice(&m.switch.s, *a, *b) <= m.switch.level
                })
                .count();
            json!({
                "basin": {
                    "fraction_region": b.fraction_region,
                    "fraction_quarter": b.fraction_quarter,
                    "samples_per_set": m.options.basin_samples,
                    "seed": m.options.basin_seed,
                    "switch_level": m.switch.level,
                    "switch_level_from": m.switch.level_from,
                    "slice_failures_inside_switch_set": failures_inside,
                },
                "lqr": {"q": m.options.lqr_q, "r": m.options.lqr_r, "k": m.switch.lqr.k.as_slice()},
                "period": m.options.period,
            })
        }
        Design::Rl(r) => {
            json!({"basin": {"switch_level": r.settings.enter_level}, "period": r.policies.period(), "lqr": {"q": r.options.lqr_q, "r": r.options.lqr_r}})
        }
        Design::Lqr { .. } => json!({}),
        Design::Robust(r) => {
            let b = &r.switch.basin;
            json!({
                "basin": {
                    "fraction_region": b.fraction_region,
                    "fraction_quarter": b.fraction_quarter,
                    "switch_level": r.switch.level,
                    "switch_level_from": r.switch.level_from,
                },
                "lqr": {"q": r.options.lqr_q, "r": r.options.lqr_r, "k": r.switch.lqr.k.as_slice()},
                "period": r.options.period,
                "options": serde_json::to_value(&r.options).unwrap_or_default(),
            })
        }
    }
}

/// The base task with its recorded start states replaced by the hybrid's switch states of kind
/// `which` on plants drawn from its randomization ([`acrobot_study::handover`]): a catch task gives
/// them weight 1, a retry task the weight of all its other starts (half of the episodes).
fn write_switch_task(
    d: &Design,
    base: &std::path::Path,
    which: Handover,
    args: &Args,
    path: &std::path::Path,
    common: &Common,
) -> anyhow::Result<()> {
    let mut task = acrobot_rl::task::load_task_file(base)
        .map_err(|e| acrobot_study::StudyError::bad("task-base", format!("{}: {e}", base.display())))?;
    let (n, seed, amp) = (args.starts, args.seed, args.perturbation);
    let states = acrobot_study::handover::switch_states(d, task.randomization.as_ref(), n, seed, amp, which)?;
    anyhow::ensure!(!states.is_empty(), "the hybrid never switched that way in {n} runs");
    let course = task.course.as_mut().context("task-base: the task has no `course` layer")?;
    course.starts.retain(|c| !matches!(c, StartComponent::States { .. }));
    let weight = match which {
        Handover::Catch => 1.0,
        Handover::Retry => course.starts.iter().map(StartComponent::weight).sum::<f64>().max(1.0),
    };
    course.starts.push(StartComponent::States { weight, states: states.clone(), noise: [0.02, 0.02, 0.05, 0.05] });
    task.validate()?;
    std::fs::write(path, serde_json::to_string_pretty(&task)?).with_context(|| format!("write {}", path.display()))?;
    let kind = if which == Handover::Catch { "handover" } else { "retry" };
    common.emit(
        &json!({"task_file": path.display().to_string(), "states": states.len(), "kind": kind, "runs": n}),
        || format!("wrote {} with {} {kind} states of {n} runs", path.display(), states.len()),
    );
    Ok(())
}

/// Write the balance task with the swing-up policy's arrival states (the balancer's second training round).
fn write_balance_task(d: &RlDesign, args: &Args, path: &std::path::Path, common: &Common) -> anyhow::Result<()> {
    let starts = hybrid_rl::perturbed_starts(200, args.seed.wrapping_add(10_000), 0.2);
    let states = hybrid_rl::arrival_states(&d.policies, &starts, args.duration, 10, 1.5)?;
    anyhow::ensure!(!states.is_empty(), "the swing-up policy never reached 1.5× the course region from 200 starts");
    let mut task = acrobot_rl::task::course_preset(course_task::BALANCE).context("balance preset")?;
    if let Some(c) = task.course.as_mut() {
        c.starts.push(StartComponent::States { weight: 1.0, states: states.clone(), noise: [0.02, 0.02, 0.05, 0.05] });
    }
    task.validate()?;
    std::fs::write(path, serde_json::to_string_pretty(&task)?).with_context(|| format!("write {}", path.display()))?;
    common.emit(&json!({"task_file": path.display().to_string(), "arrival_states": states.len()}), || {
        format!("wrote {} with {} arrival states", path.display(), states.len())
    });
    Ok(())
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let sc = scenario(args)?;
    let d = design(args)?;
    let base = args.task_base.as_deref();
    match (&args.write_balance_task, &args.write_retry_task, base) {
        (Some(_), Some(_), _) => {
            anyhow::bail!(acrobot_study::StudyError::bad("write-retry-task", "not with --write-balance-task"))
        }
        (None, None, Some(_)) => anyhow::bail!(acrobot_study::StudyError::bad(
            "task-base",
            "only with --write-balance-task or --write-retry-task"
        )),
        (None, Some(_), None) => anyhow::bail!(acrobot_study::StudyError::bad("write-retry-task", "needs --task-base")),
        (Some(path), None, Some(b)) => return write_switch_task(&d, b, Handover::Catch, args, path, common),
        (None, Some(path), Some(b)) => return write_switch_task(&d, b, Handover::Retry, args, path, common),
        _ => {}
    }
    if let Some(path) = &args.write_balance_task {
        let Design::Rl(r) = &d else {
            anyhow::bail!(acrobot_study::StudyError::bad("write-balance-task", "needs --controller rl"))
        };
        return write_balance_task(r, args, path, common);
    }
    let out = common.out_dir()?;
    let batch = run_batch(&d, &sc, args.starts, args.seed)?;
    let first = &batch.runs[0];
    // The first run again, with its trajectory, for the figures (runs are deterministic).
    let r0 = run_one(&d, &sc, &acrobot_sim::State::from(first.x0), args.seed, 0)?;
    anyhow::ensure!(
        r0.metrics.verdict == first.metrics.verdict && r0.metrics.energy == first.metrics.energy,
        "the first run did not reproduce"
    );
    let p = d.model();
    let mut figures = vec![];
    let name = match d.kind() {
        ControllerKind::Rl => "hybrid_rl".to_string(),
        ControllerKind::RlDr => "hybrid_rl_dr".to_string(),
        ControllerKind::MpcLqr => "hybrid".to_string(),
        k => format!("hybrid_{}", k.as_str().replace('-', "_")),
    };
    let f = out.join(format!("{name}.svg"));
    plot_run(&f, &format!("{}, first start (green: stabilize)", d.kind().label()), &r0.traj, &p, d.u_max())?;
    figures.push(f);
    if !args.no_gif {
        let g = out.join(format!("{name}.gif"));
        gif(&g, &p, &r0.traj, d.kind().label())?;
        figures.push(g);
    }
    let switch = match &d {
        Design::MpcLqr(m) => Some(&m.switch),
        Design::Robust(r) => Some(&r.switch),
        _ => None,
    };
    if let Some(sw) = switch {
        let fb = out.join(format!("{name}_basin.svg"));
        plot_basin(&fb, &sw.slice, &sw.basin, &sw.s, sw.level)?;
        figures.push(fb);
    }
    for f in &figures {
        common.note(format!("wrote {}", f.display()));
    }
    let mut value = serde_json::to_value(&first.metrics)?;
    value["controller"] = json!(d.kind().as_str());
    value["starts"] = json!(args.starts);
    value["seed"] = json!(args.seed);
    value["duration"] = json!(args.duration);
    value["success_rate"] = json!(batch.summary.success_rate);
    value["summary"] = serde_json::to_value(&batch.summary)?;
    value["design"] = design_json(&d);
    if args.starts > 1 {
        value["runs"] = serde_json::to_value(&batch.runs)?;
    }
    value["figures"] = json!(figures);
    let m = &first.metrics;
    let human = || {
        format!(
            "hybrid ({}): {} of {} runs succeed ({:.0} %); first run: {}, region reached {}, stayed from {}, switch {}, ∫u² dt {:.1}, max |u| {:.2}\nfigures: {}",
            d.kind().as_str(),
            batch.summary.successes,
            batch.summary.runs,
            100.0 * batch.summary.success_rate,
            if m.success { "SUCCESS".to_string() } else { format!("FAILED ({})", m.verdict.failure.map_or("?", |f| f.as_str())) },
            opt_s(m.verdict.reached_s),
            opt_s(m.verdict.stayed_from_s),
            opt_s(m.switch_time_s),
            m.energy,
            m.max_abs_u,
            figures.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
        )
    };
    common.emit(&value, human);
    Ok(())
}

/// "4.82 s" or "never".
pub fn opt_s(v: Option<f64>) -> String {
    v.map_or("never".to_string(), |t| format!("{t:.2} s"))
}
