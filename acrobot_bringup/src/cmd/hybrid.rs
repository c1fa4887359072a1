//! `acrobot hybrid`: course Task 4 — swing up with the MPC tracker, switch to the
//! saturated upright LQR where the simulation estimate of its basin says it is safe,
//! and balance. Reports the nominal run (or N perturbed runs), the robustness runs
//! (perturbed x0, m2 + 10 % in the plant only, torque noise), the basin estimate,
//! figures (states with mode shading, u(t), tip height; basin slice) and a GIF.
//!
//! `--controller` selects the swing-up/stabilize pair; `mpc-lqr` is the model-based
//! hybrid (more, e.g. an RL policy, plug into [`build_hybrid`]).

use std::f64::consts::PI;

use acrobot_control::hybrid::{basin_slice, estimate_basin, BasinEstimate, BasinSettings, HybridController, Mode, SwitchEvent, Switcher, SwitcherSettings};
use acrobot_control::lqr::LqrController;
use acrobot_control::mpc::MpcTracker;
use acrobot_control::reference::Reference;
use acrobot_sim::metrics::{settling_times, UprightRegion};
use acrobot_sim::model::{tip_height, upright};
use acrobot_sim::{simulate_sampled, AcrobotParams, Controller, Integrator, Plant, SampledOptions, State, Trajectory};
use acrobot_viz::{save_panels, HLine, Panel, Series, Shade};
use nalgebra::Matrix4;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde_json::{json, Value};

use super::track::{gif, state_panels, time_stats, MpcArgs};
use crate::common::{parse_list, Common};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub mpc: MpcArgs,
    #[command(flatten)]
    pub rl: super::hybrid_rl::RlArgs,
    /// Swing-up/stabilize pair: `mpc-lqr` or `rl` (the RL hybrid, see `hybrid_rl`).
    #[arg(long, default_value = "mpc-lqr")]
    pub controller: String,
    /// Number of runs from the hanging-down state; N > 1 adds small random perturbations.
    #[arg(long, default_value_t = 1)]
    pub starts: usize,
    /// Seed of the perturbations (and of the basin samples).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Half-width of the uniform start perturbation of each angle [rad] (velocities: same in rad/s).
    #[arg(long, default_value_t = 0.05)]
    pub perturbation: f64,
    /// Simulated time of each run [s].
    #[arg(long, default_value_t = 15.0)]
    pub duration: f64,
    /// Diagonal of the LQR's Q.
    #[arg(long, default_value = "10,10,1,1")]
    pub lqr_q: String,
    /// The LQR's R.
    #[arg(long, default_value_t = 1.0)]
    pub lqr_r: f64,
    /// Samples per set (course region, quarter region) of the basin estimate.
    #[arg(long, default_value_t = 400)]
    pub basin_samples: usize,
    /// Grid size of the θ1–θ2 basin slice figure.
    #[arg(long, default_value_t = 41)]
    pub basin_grid: usize,
    /// Torque-noise standard deviation of the noise robustness run [N·m].
    #[arg(long, default_value_t = 0.1)]
    pub noise: f64,
    /// Skip the robustness runs.
    #[arg(long)]
    pub no_robustness: bool,
    /// Skip the GIF (faster).
    #[arg(long)]
    pub no_gif: bool,
}

/// The pieces every hybrid needs: the reference, the LQR and its S, the switching level.
pub struct HybridDesign {
    pub reference: Reference,
    pub lqr: LqrController,
    pub s: Matrix4<f64>,
    pub basin: BasinEstimate,
    /// The θ1–θ2 slice (ω = 0) of the basin: (θ1 − π, θ2, captured).
    pub slice: Vec<(f64, f64, bool)>,
    /// The inner level c_in actually used (≤ the sampled estimate's level).
    pub level: f64,
    /// Which estimate set c_in: `samples` or `slice`.
    pub level_from: &'static str,
    pub switcher: SwitcherSettings,
}

/// V = eᵀ S e at a slice point (ω = 0).
fn v_slice(s: &Matrix4<f64>, e1: f64, e2: f64) -> f64 {
    let e = nalgebra::Vector4::new(e1, e2, 0.0, 0.0);
    e.dot(&(s * e))
}

/// Build the LQR, estimate its saturated basin, and choose the switching level.
pub fn design(args: &Args) -> anyhow::Result<HybridDesign> {
    let reference = args.mpc.load_reference()?;
    let p = *reference.params();
    let q = parse_list(&args.lqr_q, "--lqr-q")?;
    anyhow::ensure!(q.len() == 4, "--lqr-q needs 4 numbers");
    let qm = Matrix4::from_diagonal(&nalgebra::Vector4::new(q[0], q[1], q[2], q[3]));
    let (mut lqr, sol) = LqrController::upright_with_solution(&p, &qm, args.lqr_r, Some(args.mpc.u_max))?;
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 })?;
    let bs = BasinSettings { period: args.mpc.period, u_max: args.mpc.u_max, ..Default::default() };
    let region = UprightRegion::default();
    let basin = estimate_basin(&plant, &mut lqr, &region, &upright(), &sol.s, args.basin_samples.max(1), args.seed, &bs)?;
    // The ω = 0 slice is a second, denser look at the same basin: a failed slice point
    // inside the course region lowers c_in too (the random samples can miss the edge).
    let slice = basin_slice(&plant, &mut lqr, &upright(), 2.0 * region.th1, 2.0 * region.th2, args.basin_grid.max(2), &bs)?;
    let min_failed_slice = slice
        .iter()
        .filter(|(a, b, c)| !*c && a.abs() < region.th1 && b.abs() < region.th2)
        .map(|(a, b, _)| v_slice(&sol.s, *a, *b))
        .fold(f64::INFINITY, f64::min);
    let (level, level_from) =
        if basin.safety * min_failed_slice < basin.level { (basin.safety * min_failed_slice, "slice") } else { (basin.level, "samples") };
    let switcher = SwitcherSettings::new(sol.s, level);
    switcher.validate()?;
    Ok(HybridDesign { reference, lqr, s: sol.s, basin, slice, level, level_from, switcher })
}

/// The hybrid controller named by `--controller`.
pub fn build_hybrid(args: &Args, d: &HybridDesign) -> anyhow::Result<Box<dyn Controller>> {
    match args.controller.as_str() {
        "mpc-lqr" => {
            let mpc = MpcTracker::new(d.reference.clone(), args.mpc.settings(&d.reference)?)?;
            let h = HybridController::new(Switcher::new(d.switcher.clone())?, mpc, d.lqr, args.mpc.u_max)?;
            Ok(Box::new(h))
        }
        other => anyhow::bail!("--controller `{other}`: available: mpc-lqr, rl"),
    }
}

/// Metrics of one hybrid run (the issue's fields).
pub struct RunReport {
    pub value: Value,
    pub success: bool,
    pub traj: Trajectory,
    pub events: Vec<SwitchEvent>,
}

/// Mode per control step from the recorded controls.
fn modes(traj: &Trajectory) -> Vec<Mode> {
    traj.controls.iter().map(|c| if c.mode == "stabilize" { Mode::Stabilize } else { Mode::Swingup }).collect()
}

fn events_from(traj: &Trajectory) -> Vec<SwitchEvent> {
    let m = modes(traj);
    (1..m.len()).filter(|&k| m[k] != m[k - 1]).map(|k| SwitchEvent { t: traj.t[k], mode: m[k] }).collect()
}

/// Analyse a run: success = the last switch was into `stabilize`, and from then on the
/// state stayed in the course region for ≥ 10 s until the end.
pub fn analyse(traj: Trajectory, period: f64) -> RunReport {
    let region = UprightRegion::default();
    let events = events_from(&traj);
    let m = modes(&traj);
    let region_reached = traj.t.iter().zip(&traj.x).find(|(_, x)| region.contains(x)).map(|(t, _)| *t);
    let first_switch = events.iter().find(|e| e.mode == Mode::Stabilize).map(|e| e.t);
    let last_switch = events.last().filter(|e| e.mode == Mode::Stabilize).map(|e| e.t);
    // Hold: from the last switch into stabilize, the time the state stayed in the region.
    let t_end = *traj.t.last().unwrap_or(&0.0);
    let upright_hold = match last_switch {
        Some(ts) => {
            let k0 = traj.t.iter().position(|t| *t >= ts - 1e-12).unwrap_or(traj.t.len());
            let leave = (k0..traj.x.len()).find(|&k| !region.contains(&traj.x[k]));
            match leave {
                Some(k) => traj.t[k] - ts,
                None => t_end - ts,
            }
        }
        None => 0.0,
    };
    let success = last_switch.is_some() && upright_hold >= 10.0 - 1e-9 && m.last() == Some(&Mode::Stabilize);
    let st = settling_times(&traj.t, &traj.x, &upright());
    let settle = if st.iter().all(|s| s.is_some()) { st.iter().map(|s| s.unwrap()).fold(0.0, f64::max) } else { f64::NAN };
    let ks = first_switch.and_then(|ts| traj.t.iter().position(|t| (*t - ts).abs() < 0.5 * period));
    let switch_du = match ks {
        Some(k) if k >= 1 && k < traj.u.len() => (traj.u[k] - traj.u[k - 1]).abs(),
        _ => f64::NAN,
    };
    let mpc_times: Vec<f64> = traj.controls.iter().filter(|c| c.mode == "swingup").map(|c| c.solve_time_s).collect();
    let opt = |v: Option<f64>| v.map(Value::from).unwrap_or(Value::Null);
    let num = |v: f64| if v.is_finite() { Value::from(v) } else { Value::Null };
    let value = json!({
        "success": success,
        "region_reached_s": opt(region_reached),
        "switch_time_s": opt(first_switch),
        "settle_time_s": num(settle),
        "switch_du": num(switch_du),
        "energy": traj.control_energy(),
        "max_abs_u": traj.peak_abs_u(),
        "upright_hold_s": upright_hold,
        "solve_time_s": time_stats(&mpc_times),
        "events": events.iter().map(|e| json!({"t": e.t, "mode": e.mode.as_str()})).collect::<Vec<_>>(),
        "final_state": traj.final_state().map(|x| x.as_slice().to_vec()),
        "non_ok_steps": traj.controls.iter().filter(|c| !c.status.is_ok()).count(),
    });
    RunReport { value, success, traj, events }
}

/// One closed-loop hybrid run on `plant_params` from x0.
pub fn run_once(args: &Args, d: &HybridDesign, plant_params: AcrobotParams, x0: State, noise: Option<(f64, u64)>) -> anyhow::Result<RunReport> {
    let mut h = build_hybrid(args, d)?;
    let plant = Plant::new(plant_params, Integrator::Rk4 { substeps: 10 })?;
    let mut opts = SampledOptions::new(args.mpc.period, args.duration).with_u_max(args.mpc.u_max);
    opts.torque_noise = noise;
    let traj = simulate_sampled(&plant, h.as_mut(), &x0, &opts)?;
    Ok(analyse(traj, args.mpc.period))
}

/// The robustness runs of the hybrid-controller issue, each a full closed-loop run with the
/// nominal design `d` (the controller keeps the nominal model): the initial state perturbed
/// to [0.1, −0.1, 0, 0]; the plant's m2 scaled by 1.1 (+10 %); torque noise of standard
/// deviation `--noise` (seed `--seed` + 1). Returns `{case: metrics}` (the fields of
/// [`analyse`], plus `noise_std` for the noise case); `note` gets one line per case.
pub fn robustness(args: &Args, d: &HybridDesign, p: AcrobotParams, note: &dyn Fn(String)) -> anyhow::Result<Value> {
    type Case = (&'static str, AcrobotParams, State, Option<(f64, u64)>);
    let cases: [Case; 3] = [
        ("x0_perturbed_[0.1,-0.1,0,0]", p, State::new(0.1, -0.1, 0.0, 0.0), None),
        ("plant_m2_plus_10pct", p.with_m2_scaled(1.1), State::zeros(), None),
        ("torque_noise", p, State::zeros(), Some((args.noise, args.seed.wrapping_add(1)))),
    ];
    let mut rob = serde_json::Map::new();
    for (name, pp, x0, noise) in cases {
        let r = run_once(args, d, pp, x0, noise)?;
        note(format!("robustness {name}: success = {}", r.success));
        let mut v = r.value;
        if let Some((s, _)) = noise {
            v["noise_std"] = json!(s);
        }
        rob.insert(name.to_string(), v);
    }
    Ok(Value::Object(rob))
}

fn mode_shades(traj: &Trajectory) -> Vec<Shade> {
    let m = modes(traj);
    let mut out = Vec::new();
    let mut k0 = None;
    for k in 0..=m.len() {
        let stab = k < m.len() && m[k] == Mode::Stabilize;
        match (stab, k0) {
            (true, None) => k0 = Some(k),
            (false, Some(s)) => {
                out.push(Shade { x0: traj.t[s], x1: traj.t[k], label: "stabilize (LQR)".into(), color: (190, 230, 190) });
                k0 = None;
            }
            _ => {}
        }
    }
    out
}

fn plot_run(path: &std::path::Path, title: &str, r: &RunReport, p: &AcrobotParams) -> anyhow::Result<()> {
    let traj = &r.traj;
    let shades = mode_shades(traj);
    let mut panels = state_panels(&traj.t, &traj.x, None);
    panels[0] = panels[0].clone().hline(HLine::new(PI, "π (upright)"));
    let tu: Vec<f64> = traj.t[..traj.u.len()].to_vec();
    panels.push(Panel::new("torque", "time [s]", "u [N·m]").with(Series::line("u", tu, traj.u.clone())).hline(HLine::new(5.0, "+u_max")).hline(HLine::new(-5.0, "−u_max")));
    panels.push(Panel::new("tip height", "time [s]", "height [m]").with(Series::line("tip height", traj.t.clone(), traj.x.iter().map(|x| tip_height(p, x)).collect())).hline(HLine::new(p.l1 + p.l2, "upright")));
    let panels: Vec<Panel> = panels.into_iter().map(|mut pl| {
        pl.shades = shades.clone();
        pl
    }).collect();
    save_panels(path, title, &panels, 2)?;
    Ok(())
}

/// The ω = 0 section of the switching set {eᵀ S e ≤ c}: the ellipse e_θᵀ S_θθ e_θ = c,
/// e_θ(φ) = √c · V Λ^{−1/2} [cos φ, sin φ] with S_θθ = V Λ Vᵀ.
fn level_ellipse(s: &Matrix4<f64>, c: f64) -> (Vec<f64>, Vec<f64>) {
    let m = nalgebra::Matrix2::new(s[(0, 0)], s[(0, 1)], s[(1, 0)], s[(1, 1)]);
    let eig = m.symmetric_eigen();
    let (mut xs, mut ys) = (Vec::with_capacity(121), Vec::with_capacity(121));
    if eig.eigenvalues.iter().all(|l| *l > 0.0) && c.is_finite() && c > 0.0 {
        for i in 0..=120 {
            let phi = 2.0 * PI * i as f64 / 120.0;
            let z = nalgebra::Vector2::new(phi.cos() / eig.eigenvalues[0].sqrt(), phi.sin() / eig.eigenvalues[1].sqrt()) * c.sqrt();
            let e = eig.eigenvectors * z;
            xs.push(e[0]);
            ys.push(e[1]);
        }
    }
    (xs, ys)
}

/// The ω = 0 slice of a basin estimate: captured / not captured samples, the course
/// region and its `quarter_scale` copy (shared with the RL hybrid's basin figure).
pub fn basin_panel(title: String, slice: &[(f64, f64, bool)], quarter_scale: f64) -> Panel {
    let (mut cx, mut cy, mut fx, mut fy) = (vec![], vec![], vec![], vec![]);
    for (a, b, c) in slice {
        if *c {
            cx.push(*a);
            cy.push(*b);
        } else {
            fx.push(*a);
            fy.push(*b);
        }
    }
    let r = UprightRegion::default();
    let box_x = vec![-r.th1, r.th1, r.th1, -r.th1, -r.th1];
    let box_y = vec![-r.th2, -r.th2, r.th2, r.th2, -r.th2];
    let qx: Vec<f64> = box_x.iter().map(|v| v * quarter_scale).collect();
    let qy: Vec<f64> = box_y.iter().map(|v| v * quarter_scale).collect();
    Panel::new(title, "θ1 − π [rad]", "θ2 [rad]")
        .with(Series::points("captured", cx, cy).with_color((30, 150, 30)))
        .with(Series::points("not captured", fx, fy).with_color((200, 40, 40)))
        .with(Series::line("course region", box_x, box_y).with_color((0, 0, 0)))
        .with(Series::dashed("quarter region", qx, qy).with_color((60, 60, 200)))
}

fn plot_basin(path: &std::path::Path, slice: &[(f64, f64, bool)], basin: &BasinEstimate, s: &Matrix4<f64>, level: f64) -> anyhow::Result<()> {
    let title = format!(
        "ω = 0 slice; sampled: {:.0} % of region, {:.0} % of quarter captured",
        100.0 * basin.fraction_region,
        100.0 * basin.fraction_quarter
    );
    let (ex, ey) = level_ellipse(s, level);
    let panel = basin_panel(title, slice, basin.quarter_scale).with(Series::line("switch set V ≤ c_in (ω = 0)", ex, ey).with_color((230, 140, 0)));
    save_panels(path, "Saturated LQR basin (|u| ≤ 5 N·m)", &[panel], 1)?;
    Ok(())
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    if args.controller == "rl" {
        return super::hybrid_rl::run(args, common);
    }
    anyhow::ensure!(args.starts >= 1, "--starts must be >= 1");
    anyhow::ensure!(args.duration.is_finite() && args.duration > 0.0, "--duration must be > 0");
    anyhow::ensure!(args.perturbation.is_finite() && args.perturbation >= 0.0, "--perturbation must be >= 0");
    anyhow::ensure!(args.noise.is_finite() && args.noise >= 0.0, "--noise must be >= 0");
    let d = design(args)?;
    let p = *d.reference.params();
    common.note(format!(
        "saturated LQR basin: {:.1} % of the course region, {:.1} % of its quarter captured; switching level V ≤ {:.4}",
        100.0 * d.basin.fraction_region,
        100.0 * d.basin.fraction_quarter,
        d.level
    ));
    let out = common.out_dir()?;
    let mut figures = Vec::new();

    let mut value = if args.starts == 1 {
        let r = run_once(args, &d, p, State::zeros(), None)?;
        for e in &r.events {
            common.note(format!("t = {:.2} s: → {}", e.t, e.mode.as_str()));
        }
        let f = out.join("hybrid.svg");
        plot_run(&f, "Hybrid MPC swing-up → LQR (green: stabilize)", &r, &p)?;
        figures.push(f.display().to_string());
        if !args.no_gif {
            let g = out.join("hybrid.gif");
            gif(&g, &p, &r.traj, "Hybrid: MPC swing-up → LQR")?;
            figures.push(g.display().to_string());
        }
        r.value
    } else {
        let mut rng = Pcg64::seed_from_u64(args.seed);
        let a = args.perturbation;
        let mut rows = Vec::with_capacity(args.starts);
        let mut ok = 0usize;
        let mut first = None;
        for i in 0..args.starts {
            let x0 = State::new(rng.gen_range(-a..=a), rng.gen_range(-a..=a), rng.gen_range(-a..=a), rng.gen_range(-a..=a));
            let r = run_once(args, &d, p, x0, None)?;
            ok += r.success as usize;
            let mut row = r.value.clone();
            row["x0"] = json!(x0.as_slice());
            row["run"] = json!(i);
            rows.push(row);
            if first.is_none() {
                first = Some(r);
            }
        }
        let r = first.expect("at least one start");
        let f = out.join("hybrid.svg");
        plot_run(&f, "Hybrid MPC swing-up → LQR, first perturbed start (green: stabilize)", &r, &p)?;
        figures.push(f.display().to_string());
        let mut v = r.value;
        v["success_rate"] = json!(ok as f64 / args.starts as f64);
        v["runs"] = json!(rows);
        v
    };

    if !args.no_robustness {
        value["robustness"] = robustness(args, &d, p, &|m| common.note(m))?;
    }

    // Basin slice figure.
    let r = UprightRegion::default();
    let slice = &d.slice;
    let fb = out.join("hybrid_basin.svg");
    plot_basin(&fb, slice, &d.basin, &d.s, d.level)?;
    figures.push(fb.display().to_string());
    let slice_frac = slice.iter().filter(|(a, b, c)| *c && a.abs() < r.th1 && b.abs() < r.th2).count() as f64
        / slice.iter().filter(|(a, b, _)| a.abs() < r.th1 && b.abs() < r.th2).count().max(1) as f64;

    value["basin"] = json!({
        "fraction_region": d.basin.fraction_region,
        "fraction_quarter": d.basin.fraction_quarter,
        "quarter_scale": d.basin.quarter_scale,
        "samples_per_set": args.basin_samples,
        "min_failed_v": if d.basin.min_failed_v.is_finite() { json!(d.basin.min_failed_v) } else { Value::Null },
        "switch_level": d.level,
        "switch_level_from": d.level_from,
        "samples_level": d.basin.level,
        "slice_failures_inside_switch_set": slice.iter().filter(|(a, b, c)| !*c && a.abs() < r.th1 && b.abs() < r.th2 && v_slice(&d.s, *a, *b) <= d.level).count(),
        "slice_fraction_in_region_at_zero_velocity": slice_frac,
    });
    let s_rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| d.s[(i, j)]).collect()).collect();
    value["lqr"] = json!({"q": args.lqr_q, "r": args.lqr_r, "k": d.lqr.k.as_slice(), "s": s_rows});
    value["controller"] = json!(args.controller);
    value["figures"] = json!(figures);
    for f in &figures {
        common.note(format!("wrote {f}"));
    }
    let human = || {
        format!(
            "hybrid ({}): success {}, region reached {} s, switch {} s, settle {} s, |Δu| at switch {}, energy {}, max |u| {}, hold {} s\nMPC solve time {}\nevents {}\nfigures: {}",
            args.controller,
            value["success"],
            value["region_reached_s"],
            value["switch_time_s"],
            value["settle_time_s"],
            value["switch_du"],
            value["energy"],
            value["max_abs_u"],
            value["upright_hold_s"],
            value["solve_time_s"],
            value["events"],
            figures.join(", ")
        )
    };
    common.emit(&value, human);
    Ok(())
}
