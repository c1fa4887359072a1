//! `acrobot lqr`: course Task 2.3 — LQR at the upright, closed loops on the
//! nonlinear plant, metrics, plots, and a comparison of (Q, R) choices.
//!
//! The gain comes from the plant: linearize at (x*, u*) with the analytic
//! Jacobians, solve the CARE (`acrobot_control::lqr`). Each run integrates the
//! nonlinear plant under u = u* − K (x − x*) (saturated at ±u_max if given) with
//! the course's `solve_ivp` settings (RK45, max_step 0.01, rtol 1e-6, atol 1e-8).
//! Per run: the 2 % settling time of each state (band = 2 % of that state's peak
//! deviation, `null` when not settled by the end), peak |u| and ∫u² dt (trapezoid
//! over the accepted steps).

use std::fmt::Write as _;

use acrobot_control::linearize::{eigen_pairs, rows};
use acrobot_control::lqr::{diag_q, LqrController, LqrSolution};
use acrobot_sim::integrate::Rk45Options;
use acrobot_sim::metrics::{settling_times, state_error};
use acrobot_sim::{simulate_continuous, AcrobotParams, State, Trajectory};
use acrobot_viz::{palette, save_panels, HLine, Panel, Series};
use anyhow::Context;
use serde_json::{json, Value};

use crate::common::{parse_list, parse_state, Common};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Diagonal of Q (θ1, θ2, ω1, ω2 weights).
    #[arg(long, default_value = "10,10,1,1")]
    pub q: String,
    /// Input weight R (> 0).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub r: f64,
    /// Torque limit |u| ≤ u_max [N·m] (none by default).
    #[arg(long, allow_hyphen_values = true)]
    pub u_max: Option<f64>,
    /// Simulated time per run [s].
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Initial states, `;`-separated θ1,θ2,ω1,ω2 lists (default: the course's two).
    #[arg(long, allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// Plant parameters: `course` or `gymnasium`.
    #[arg(long, default_value = "course")]
    pub params: String,
}

/// The course's two starts near upright.
fn default_starts() -> Vec<State> {
    let pi = std::f64::consts::PI;
    vec![State::new(pi + 0.1, -0.1, 0.0, 0.0), State::new(pi - 0.2, 0.2, 0.1, -0.1)]
}

/// The (Q diagonal, R) choices compared (the issue's three).
const COMPARISON: [([f64; 4], f64); 3] =
    [([1.0, 1.0, 1.0, 1.0], 1.0), ([10.0, 10.0, 1.0, 1.0], 1.0), ([100.0, 100.0, 10.0, 10.0], 0.1)];

struct Run {
    x0: State,
    traj: Trajectory,
    settling: [Option<f64>; 4],
    peak_u: f64,
    energy: f64,
    final_error: f64,
}

impl Run {
    fn json(&self) -> Value {
        json!({
            "x0": self.x0.as_slice(),
            "settling_time": self.settling,
            "peak_u": self.peak_u,
            "energy": self.energy,
            "final_error_norm": self.final_error,
            "stabilized": self.final_error < 1e-3,
            "samples": self.traj.t.len(),
        })
    }
}

fn simulate(p: &AcrobotParams, ctrl: &LqrController, x0: &State, duration: f64) -> anyhow::Result<Run> {
    let traj = simulate_continuous(p, |_t, x| ctrl.law(x), x0, duration, Rk45Options::course())
        .with_context(|| format!("closed-loop simulation from {:?}", x0.as_slice()))?;
    let settling = settling_times(&traj.t, &traj.x, &ctrl.x_eq);
    let final_error = traj.final_state().map(|x| state_error(x, &ctrl.x_eq).norm()).unwrap_or(f64::NAN);
    Ok(Run { x0: *x0, peak_u: traj.peak_abs_u(), energy: traj.control_energy(), settling, final_error, traj })
}

fn fmt_ts(t: &Option<f64>) -> String {
    t.map_or_else(|| "not settled".to_string(), |v| format!("{v:.2}"))
}

fn fmt_diag(q: &[f64; 4]) -> String {
    format!("diag({})", q.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(", "))
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let p = AcrobotParams::preset(&args.params)?;
    let qd = parse_list(&args.q, "--q")?;
    let q = diag_q(&qd)?;
    anyhow::ensure!(args.duration.is_finite() && args.duration > 0.0, "--duration must be > 0, got {}", args.duration);
    let starts = match &args.x0 {
        Some(s) => s.split(';').map(parse_state).collect::<anyhow::Result<Vec<_>>>()?,
        None => default_starts(),
    };
    let (ctrl, sol) = LqrController::upright_with_solution(&p, &q, args.r, args.u_max)?;
    let out = common.out_dir()?;
    let mut figures = Vec::new();

    // The chosen (Q, R): every run, with its own figure.
    let mut runs = Vec::new();
    for (i, x0) in starts.iter().enumerate() {
        common.note(format!("run {}: x0 = {:?}", i + 1, x0.as_slice()));
        let run = simulate(&p, &ctrl, x0, args.duration)?;
        let fig = out.join(format!("lqr_run{}.svg", i + 1));
        save_panels(
            &fig,
            &format!(
                "LQR, Q = {}, R = {}, x0 = {:.3?}{}",
                fmt_diag(&[qd[0], qd[1], qd[2], qd[3]]),
                args.r,
                x0.as_slice(),
                sat_note(args.u_max)
            ),
            &run_panels(&run, &ctrl),
            3,
        )?;
        figures.push(fig.display().to_string());
        runs.push(run);
    }

    // The comparison of weight choices (same starts, same saturation).
    let mut comparison = Vec::new();
    let mut table = String::new();
    writeln!(table, "# LQR weight comparison\n")?;
    writeln!(table, "Nonlinear plant (`{}` parameters), RK45 (max_step 0.01, rtol 1e-6, atol 1e-8), {} s per run, u_max = {}. Settling: 2 % band of each state's peak deviation.\n", args.params, args.duration, args.u_max.map_or("none".into(), |v| format!("{v} N·m")))?;
    writeln!(table, "| Q | R | K | slowest closed-loop pole | x0 | t_s θ1 [s] | t_s θ2 [s] | t_s ω1 [s] | t_s ω2 [s] | peak abs(u) [N·m] | ∫u² dt [N²m²s] |")?;
    writeln!(table, "|---|---|---|---|---|---|---|---|---|---|---|")?;
    let mut cmp_runs: Vec<(String, Vec<Run>)> = Vec::new();
    for (qdiag, r) in COMPARISON {
        let qc = diag_q(&qdiag)?;
        let (c, s) = LqrController::upright_with_solution(&p, &qc, r, args.u_max)?;
        let mut rs = Vec::new();
        for x0 in &starts {
            rs.push(simulate(&p, &c, x0, args.duration)?);
        }
        let slowest = s.closed_loop_eigenvalues.iter().map(|e| e.re).fold(f64::NEG_INFINITY, f64::max);
        for run in &rs {
            writeln!(
                table,
                "| {} | {} | [{}] | {:.3} | [{}] | {} | {} | {} | {} | {:.3} | {:.4} |",
                fmt_diag(&qdiag),
                r,
                s.k.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(", "),
                slowest,
                run.x0.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(", "),
                fmt_ts(&run.settling[0]),
                fmt_ts(&run.settling[1]),
                fmt_ts(&run.settling[2]),
                fmt_ts(&run.settling[3]),
                run.peak_u,
                run.energy
            )?;
        }
        comparison.push(json!({
            "q": qdiag,
            "r": r,
            "K": rows(&s.k),
            "closed_loop_eigenvalues": eigen_pairs(&s.closed_loop_eigenvalues),
            "runs": rs.iter().map(Run::json).collect::<Vec<_>>(),
        }));
        cmp_runs.push((format!("Q={}, R={}", fmt_diag(&qdiag), r), rs));
    }
    let table_path = out.join("lqr_comparison.md");
    std::fs::write(&table_path, &table).with_context(|| format!("writing {}", table_path.display()))?;
    let cmp_fig = out.join("lqr_comparison.svg");
    save_panels(
        &cmp_fig,
        &format!("LQR weight comparison{}", sat_note(args.u_max)),
        &comparison_panels(&cmp_runs, starts.len()),
        3,
    )?;
    figures.push(cmp_fig.display().to_string());
    figures.push(table_path.display().to_string());
    for f in &figures {
        common.note(format!("wrote {f}"));
    }

    let value = json!({
        "K": rows(&sol.k),
        "S": rows(&sol.s),
        "closed_loop_eigenvalues": eigen_pairs(&sol.closed_loop_eigenvalues),
        "riccati_residual": sol.residual,
        "q": qd,
        "r": args.r,
        "u_max": args.u_max,
        "u_eq": ctrl.u_eq,
        "x_eq": ctrl.x_eq.as_slice(),
        "solver": {"method": "RK45", "rtol": 1e-6, "atol": 1e-8, "max_step": 0.01, "duration": args.duration},
        "runs": runs.iter().map(Run::json).collect::<Vec<_>>(),
        "comparison": comparison,
        "comparison_table": table_path.display().to_string(),
        "figures": figures,
    });
    common.emit(&value, || human(&sol, &runs, &table));
    Ok(())
}

fn sat_note(u_max: Option<f64>) -> String {
    u_max.map_or(String::new(), |m| format!(", |u| ≤ {m}"))
}

fn human(sol: &LqrSolution, runs: &[Run], table: &str) -> String {
    let mut s = format!(
        "K = {:.6?}\nS = {}closed-loop eigenvalues: {}\nCARE residual (relative) = {:.2e}\n",
        sol.k.as_slice(),
        sol.s,
        sol.closed_loop_eigenvalues.iter().map(|c| format!("{:.4}{:+.4}i", c.re, c.im)).collect::<Vec<_>>().join(", "),
        sol.residual
    );
    for (i, r) in runs.iter().enumerate() {
        let _ = writeln!(
            s,
            "run {}: x0 = {:.3?}: settling [{}] s, peak |u| = {:.3}, ∫u² = {:.4}, final ‖e‖ = {:.2e}",
            i + 1,
            r.x0.as_slice(),
            r.settling.iter().map(fmt_ts).collect::<Vec<_>>().join(", "),
            r.peak_u,
            r.energy,
            r.final_error
        );
    }
    s.push('\n');
    s.push_str(table);
    s
}

/// Deviation of state i from x* (angles wrapped) along the run.
fn err_col(traj: &Trajectory, x_eq: &State, i: usize) -> Vec<f64> {
    traj.x.iter().map(|x| state_error(x, x_eq)[i]).collect()
}

fn run_panels(run: &Run, ctrl: &LqrController) -> Vec<Panel> {
    let t = &run.traj.t;
    let names = [("θ1", "θ1 [rad]"), ("θ2", "θ2 [rad]"), ("ω1", "ω1 [rad/s]"), ("ω2", "ω2 [rad/s]")];
    let mut panels: Vec<Panel> = names
        .iter()
        .enumerate()
        .map(|(i, (n, unit))| {
            let y: Vec<f64> = run.traj.x.iter().map(|x| x[i]).collect();
            let title = format!("{n} (t_s = {})", fmt_ts(&run.settling[i]));
            Panel::new(title, "time [s]", *unit)
                .with(Series::line(*n, t.clone(), y))
                .hline(HLine::new(ctrl.x_eq[i], format!("{n}* = {:.4}", ctrl.x_eq[i])))
        })
        .collect();
    let mut up = Panel::new(format!("input (peak {:.2}, ∫u² = {:.3})", run.peak_u, run.energy), "time [s]", "u [N·m]")
        .with(Series::line("u", t.clone(), run.traj.u.clone()));
    if let Some(m) = ctrl.u_max {
        up = up.hline(HLine::new(m, format!("+u_max = {m}"))).hline(HLine::new(-m, format!("−u_max = {m}")));
    }
    panels.push(up);
    panels
}

fn comparison_panels(cmp: &[(String, Vec<Run>)], n_starts: usize) -> Vec<Panel> {
    let mut panels = Vec::new();
    let x_eq = acrobot_sim::model::upright();
    for k in 0..n_starts {
        let x0 = cmp.first().map(|(_, rs)| rs[k].x0).unwrap_or(x_eq);
        let tag = format!("x0 = {:.2?}", x0.as_slice());
        let mut p1 = Panel::new(format!("θ1 − π, {tag}"), "time [s]", "rad");
        let mut p2 = Panel::new(format!("θ2, {tag}"), "time [s]", "rad");
        let mut pu = Panel::new(format!("u, {tag}"), "time [s]", "N·m");
        for (j, (name, rs)) in cmp.iter().enumerate() {
            let r = &rs[k];
            let c = palette(j);
            p1 = p1.with(Series::line(name.clone(), r.traj.t.clone(), err_col(&r.traj, &x_eq, 0)).with_color(c));
            p2 = p2.with(Series::line(name.clone(), r.traj.t.clone(), err_col(&r.traj, &x_eq, 1)).with_color(c));
            pu = pu.with(Series::line(name.clone(), r.traj.t.clone(), r.traj.u.clone()).with_color(c));
        }
        panels.extend([p1, p2, pu]);
    }
    panels
}
