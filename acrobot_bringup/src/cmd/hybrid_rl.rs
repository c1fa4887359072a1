//! `acrobot hybrid --controller rl`: the RL hybrid (course Task 5.4) — the course swing-up
//! policy until the switching condition, then the balancing policy, through the same
//! [`acrobot_control::hybrid::Switcher`] as `--controller mpc-lqr` (V = eᵀ S e with the
//! same LQR S from `--lqr-q/--lqr-r`; the course region as the outer gate). Only the entry
//! level differs: c_in = safety · min V over the balancing *policy's* failed basin samples
//! (`estimate_basin` on the policy at its own control period).
//!
//! Same starts as the model-based hybrid (`--starts N --seed S --perturbation a` draw the
//! same x0 sequence), same metrics and JSON fields ([`super::hybrid::analyse`]), plus the
//! two basins side by side (θ1–θ2 slice at ω = 0 and captured fractions) in
//! `hybrid_rl_basins.svg`.
//!
//! `--write-balance-task FILE` instead writes the balance task with the states the swing-up
//! policy actually arrives in (inside 1.5× the course region) added to its start mixture:
//! the input of the balancer's second training round.

use std::f64::consts::PI;
use std::path::PathBuf;

use acrobot_control::hybrid::{BasinEstimate, BasinSettings};
use acrobot_rl::course_task::{self, StartComponent};
use acrobot_rl::hybrid_rl::{self, RlHybridSettings, RlPolicies};
use acrobot_sim::metrics::UprightRegion;
use acrobot_sim::model::{tip_height, upright};
use acrobot_sim::{simulate_sampled, Integrator, Plant, SampledOptions, State};
use acrobot_viz::{save_panels, HLine, Panel, Series, Shade};
use anyhow::Context;
use serde_json::{json, Value};

use super::hybrid::{analyse, Args};
use crate::common::{parse_list, Common};

/// The `--controller rl` options.
#[derive(clap::Args, Debug)]
pub struct RlArgs {
    /// Swing-up policy directory (default: the shipped policies/swingup_course).
    #[arg(long)]
    pub swingup_policy: Option<PathBuf>,
    /// Balancing policy directory (default: the shipped policies/balance).
    #[arg(long)]
    pub balance_policy: Option<PathBuf>,
    /// Override the entry level c_in (default: from the balancing policy's basin estimate).
    #[arg(long)]
    pub rl_level: Option<f64>,
    /// Where c_in comes from: `region` (uniform samples of the course region, as the
    /// model-based hybrid) or `arrivals`: the best, on 30 validation starts of another seed,
    /// of that level, the level measured on the states where the swing-up policy enters the
    /// region (50 starts of a third seed, strict hold), and the course-region gate alone.
    #[arg(long, default_value = "arrivals")]
    pub rl_level_from: String,
    /// RK4 substeps of the plant per control period (the model-based hybrid's plant: 10).
    #[arg(long, default_value_t = 10)]
    pub rl_substeps: usize,
    /// Write the balance task with the swing-up arrival states to this JSON file and exit.
    #[arg(long)]
    pub write_balance_task: Option<PathBuf>,
}

fn basin_json(b: &BasinEstimate, bs: &BasinSettings, slice_frac: f64) -> Value {
    json!({
        "fraction_region": b.fraction_region,
        "fraction_quarter": b.fraction_quarter,
        "quarter_scale": b.quarter_scale,
        "min_failed_v": if b.min_failed_v.is_finite() { json!(b.min_failed_v) } else { Value::Null },
        "level": b.level,
        "period": bs.period,
        "tol": bs.tol,
        "duration": bs.duration,
        "slice_fraction_in_region_at_zero_velocity": slice_frac,
    })
}

fn slice_fraction(slice: &[(f64, f64, bool)]) -> f64 {
    let r = UprightRegion::default();
    let inside = |a: &f64, b: &f64| a.abs() < r.th1 && b.abs() < r.th2;
    slice.iter().filter(|(a, b, c)| *c && inside(a, b)).count() as f64 / slice.iter().filter(|(a, b, _)| inside(a, b)).count().max(1) as f64
}

fn plot_run(path: &std::path::Path, title: &str, p: &acrobot_sim::AcrobotParams, traj: &acrobot_sim::Trajectory) -> anyhow::Result<()> {
    let mut shades = vec![];
    let mut k0: Option<usize> = None;
    for k in 0..=traj.controls.len() {
        let stab = k < traj.controls.len() && traj.controls[k].mode == "stabilize";
        match (stab, k0) {
            (true, None) => k0 = Some(k),
            (false, Some(s)) => {
                shades.push(Shade { x0: traj.t[s], x1: traj.t[k], label: "stabilize (balancing policy)".into(), color: (190, 230, 190) });
                k0 = None;
            }
            _ => {}
        }
    }
    let tu: Vec<f64> = traj.t[..traj.u.len()].to_vec();
    let col = |i: usize| traj.x.iter().map(|x| x[i]).collect::<Vec<f64>>();
    let mut panels = vec![
        Panel::new("angles", "time [s]", "[rad]").with(Series::line("θ1", traj.t.clone(), col(0))).with(Series::line("θ2", traj.t.clone(), col(1))).hline(HLine::new(PI, "π")),
        Panel::new("velocities", "time [s]", "[rad/s]").with(Series::line("ω1", traj.t.clone(), col(2))).with(Series::line("ω2", traj.t.clone(), col(3))),
        Panel::new("torque", "time [s]", "u [N·m]").with(Series::line("u", tu, traj.u.clone())).hline(HLine::new(5.0, "+u_max")).hline(HLine::new(-5.0, "−u_max")),
        Panel::new("tip height", "time [s]", "height [m]").with(Series::line("tip height", traj.t.clone(), traj.x.iter().map(|x| tip_height(p, x)).collect())).hline(HLine::new(p.l1 + p.l2, "upright")),
    ];
    for pl in panels.iter_mut() {
        pl.shades = shades.clone();
    }
    save_panels(path, title, &panels, 2)?;
    Ok(())
}

fn load(rl: &RlArgs) -> anyhow::Result<RlPolicies> {
    let sw = rl.swingup_policy.clone().unwrap_or_else(|| super::rl::shipped_policy_dir("swingup_course"));
    let ba = rl.balance_policy.clone().unwrap_or_else(|| super::rl::shipped_policy_dir("balance"));
    RlPolicies::load(&sw, &ba).with_context(|| format!("loading the RL hybrid's policies {} and {}", sw.display(), ba.display()))
}

/// Write the balance task with the swing-up policy's arrival states.
fn write_balance_task(args: &Args, p: &RlPolicies, path: &std::path::Path, common: &Common) -> anyhow::Result<()> {
    let starts = hybrid_rl::perturbed_starts(200, args.seed.wrapping_add(10_000), 0.2);
    let states = hybrid_rl::arrival_states(p, &starts, args.duration, 10, 1.5)?;
    anyhow::ensure!(!states.is_empty(), "the swing-up policy never reached 1.5× the course region from 200 starts");
    let mut task = course_task::preset(course_task::BALANCE).context("balance preset")?;
    if let Some(c) = task.course.as_mut() {
        c.starts.push(StartComponent::States { weight: 1.0, states: states.clone(), noise: [0.02, 0.02, 0.05, 0.05] });
    }
    task.validate()?;
    std::fs::write(path, serde_json::to_string_pretty(&task)?).with_context(|| format!("write {}", path.display()))?;
    common.emit(&json!({"task_file": path.display().to_string(), "arrival_states": states.len()}), || format!("wrote {} with {} arrival states", path.display(), states.len()));
    Ok(())
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let rl = &args.rl;
    let p = load(rl)?;
    if let Some(path) = &rl.write_balance_task {
        return write_balance_task(args, &p, path, common);
    }
    let params = p.params();
    let period = p.period();
    let u_max = args.mpc.u_max;
    let q = parse_list(&args.lqr_q, "--lqr-q")?;
    anyhow::ensure!(q.len() == 4, "--lqr-q needs 4 numbers");
    let q4 = [q[0], q[1], q[2], q[3]];
    let s = hybrid_rl::lqr_s(&params, &q4, args.lqr_r)?;
    // The balancing policy's basin, and the saturated LQR's (at the model-based hybrid's period).
    let n = args.basin_samples.max(1);
    let basin = hybrid_rl::balancer_basin(&p, &s, n, args.seed, u_max)?;
    let arrival = if rl.rl_level_from == "arrivals" {
        let st = hybrid_rl::perturbed_starts(50, args.seed.wrapping_add(20_000), args.perturbation.max(0.01));
        let arr = hybrid_rl::arrival_states(&p, &st, args.duration, 5, 1.0)?;
        Some(hybrid_rl::arrival_level(&p, &s, &arr, u_max, basin.safety)?)
    } else {
        anyhow::ensure!(rl.rl_level_from == "region", "--rl-level-from `{}`: expected region or arrivals", rl.rl_level_from);
        None
    };
    let plant = Plant::new(params, Integrator::Rk4 { substeps: rl.rl_substeps })?;
    // Candidate levels: the uniform-basin level, the arrival level, and the gate alone
    // (c_in = ∞ in effect); with `arrivals` the one with the best success rate on 30
    // validation starts of another seed (never the evaluated starts) is used.
    let mut validation = vec![];
    let level = match (rl.rl_level, arrival) {
        (Some(l), _) => l,
        (None, None) => basin.level,
        (None, Some((la, _, _))) => {
            let vs = hybrid_rl::perturbed_starts(30, args.seed.wrapping_add(30_000), args.perturbation);
            let vopts = SampledOptions::new(period, args.duration).with_u_max(u_max);
            let mut best = (f64::NEG_INFINITY, basin.level);
            for cand in [basin.level, la.max(basin.level), 1e12] {
                let st = RlHybridSettings { lqr_q: q4, lqr_r: args.lqr_r, enter_level: cand, u_max, duration: args.duration, substeps: rl.rl_substeps, exit_factor: 4.0, ..Default::default() };
                let mut ok = 0usize;
                for x0 in &vs {
                    let mut h = p.hybrid(&st)?;
                    let traj = simulate_sampled(&plant, &mut h, x0, &vopts)?;
                    ok += analyse(traj, period).success as usize;
                }
                let rate = ok as f64 / vs.len() as f64;
                validation.push(json!({"level": cand, "validation_success_rate": rate}));
                if rate > best.0 {
                    best = (rate, cand);
                }
            }
            best.1
        }
    };
    let settings = RlHybridSettings { lqr_q: q4, lqr_r: args.lqr_r, enter_level: level, u_max, duration: args.duration, substeps: rl.rl_substeps, ..Default::default() };
    settings.validate()?;
    common.note(format!(
        "balancing policy basin: {:.1} % of the course region, {:.1} % of its quarter; switching level V ≤ {level:.4}",
        100.0 * basin.fraction_region,
        100.0 * basin.fraction_quarter
    ));
    let mut lqr = hybrid_rl::lqr_balancer(&params, &q4, args.lqr_r, u_max)?;
    let lqr_bs = BasinSettings { period: args.mpc.period, u_max, ..Default::default() };
    let lqr_basin = acrobot_control::hybrid::estimate_basin(&plant, &mut lqr, &UprightRegion::default(), &upright(), &s, n, args.seed, &lqr_bs)?;
    let r = UprightRegion::default();
    let grid = args.basin_grid.max(2);
    let mut bal = p.balancer();
    let pol_bs = hybrid_rl::basin_settings(period, u_max);
    let pol_slice = acrobot_control::hybrid::basin_slice(&plant, &mut bal, &upright(), 2.0 * r.th1, 2.0 * r.th2, grid, &pol_bs)?;
    let lqr_slice = acrobot_control::hybrid::basin_slice(&plant, &mut lqr, &upright(), 2.0 * r.th1, 2.0 * r.th2, grid, &lqr_bs)?;
    let out = common.out_dir()?;
    let mut figures = vec![];
    let fb = out.join("hybrid_rl_basins.svg");
    save_panels(
        &fb,
        "Basins (ω = 0 slice): saturated LQR vs balancing policy, |u| ≤ 5 N·m",
        &[
            super::hybrid::basin_panel(format!("saturated LQR, period {} s: {:.0} % of the region, {:.0} % of its quarter", lqr_bs.period, 100.0 * lqr_basin.fraction_region, 100.0 * lqr_basin.fraction_quarter), &lqr_slice, lqr_basin.quarter_scale),
            super::hybrid::basin_panel(format!("balancing policy, period {period} s: {:.0} % of the region, {:.0} % of its quarter", 100.0 * basin.fraction_region, 100.0 * basin.fraction_quarter), &pol_slice, basin.quarter_scale),
        ],
        2,
    )?;
    figures.push(fb.display().to_string());

    // Runs from the same starts as the model-based hybrid.
    let starts: Vec<State> = if args.starts == 1 { vec![State::zeros()] } else { hybrid_rl::perturbed_starts(args.starts, args.seed, args.perturbation) };
    let opts = SampledOptions::new(period, args.duration).with_u_max(u_max);
    let mut rows = vec![];
    let mut ok = 0usize;
    let mut first = None;
    for (i, x0) in starts.iter().enumerate() {
        let mut h = p.hybrid(&settings)?;
        let traj = simulate_sampled(&plant, &mut h, x0, &opts)?;
        let rep = analyse(traj, period);
        ok += rep.success as usize;
        let mut row = rep.value.clone();
        row["x0"] = json!(x0.as_slice());
        row["run"] = json!(i);
        rows.push(row);
        if first.is_none() {
            first = Some(rep);
        }
    }
    let first = first.context("no starts")?;
    let fr = out.join("hybrid_rl.svg");
    plot_run(&fr, "RL hybrid: swing-up policy → balancing policy (green: stabilize)", &params, &first.traj)?;
    figures.push(fr.display().to_string());
    if !args.no_gif {
        let g = out.join("hybrid_rl.gif");
        super::track::gif(&g, &params, &first.traj, "RL hybrid: swing-up policy → balancing policy")?;
        figures.push(g.display().to_string());
    }
    let mut value = first.value;
    if args.starts > 1 {
        value["success_rate"] = json!(ok as f64 / starts.len() as f64);
        let okr: Vec<&Value> = rows.iter().filter(|r| r["success"] == json!(true)).collect();
        let med = |k: &str| {
            let mut v: Vec<f64> = okr.iter().filter_map(|r| r[k].as_f64()).collect();
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied()
        };
        value["successful_runs"] = json!({
            "median_switch_time_s": med("switch_time_s"),
            "median_settle_time_s": med("settle_time_s"),
            "median_energy": med("energy"),
            "max_abs_u": okr.iter().filter_map(|r| r["max_abs_u"].as_f64()).reduce(f64::max),
        });
        value["runs"] = json!(rows);
    }
    value["basin"] = json!({
        "balancer": basin_json(&basin, &pol_bs, slice_fraction(&pol_slice)),
        "lqr": basin_json(&lqr_basin, &lqr_bs, slice_fraction(&lqr_slice)),
        "samples_per_set": n,
        "switch_level": level,
        "level_from": if rl.rl_level.is_some() { "--rl-level".to_string() } else { rl.rl_level_from.clone() },
        "arrivals": arrival.map(|(l, f, m)| json!({"level": l, "captured_fraction": f, "samples": m})),
        "level_validation": validation,
    });
    value["controller"] = json!("rl");
    value["period"] = json!(period);
    value["lqr"] = json!({"q": args.lqr_q, "r": args.lqr_r});
    value["figures"] = json!(figures);
    for f in &figures {
        common.note(format!("wrote {f}"));
    }
    let human = || {
        format!(
            "hybrid (rl): success {}{}, region reached {} s, switch {} s, energy {}, max |u| {}, hold {} s\nfigures: {}",
            value["success"],
            value.get("success_rate").map(|v| format!(" (rate {v})")).unwrap_or_default(),
            value["region_reached_s"],
            value["switch_time_s"],
            value["energy"],
            value["max_abs_u"],
            value["upright_hold_s"],
            figures.join(", ")
        )
    };
    common.emit(&value, human);
    Ok(())
}
