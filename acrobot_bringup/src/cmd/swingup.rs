//! `acrobot swingup`: Task 3.1 — the minimum-effort swing-up by direct multiple shooting
//! and SQP (Riccati interior-point QPs, Clarabel selectable; [`acrobot_control::ocp`]), validated by an
//! RK45 replay, plotted
//! (four states, u(t) with its bounds) and animated; `--min-horizon` bisects for the
//! shortest feasible T instead.

use std::path::PathBuf;
use std::time::Duration;

use acrobot_control::ocp::{self, InitialGuess, MinHorizonSettings, OcpSolution, SqpSettings, SwingUpProblem};
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::{AcrobotParams, State};
use acrobot_viz::{animate_acrobot, save_panels, AnimOptions, HLine, Panel, Series};
use anyhow::Context;
use serde_json::{json, Value};

use crate::common::{parse_list, Common};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Horizon T [s].
    #[arg(long, default_value_t = 5.0)]
    pub horizon: f64,
    /// Number of shooting intervals N.
    #[arg(long, default_value_t = 100)]
    pub intervals: usize,
    /// Input bound |u| ≤ u_max [N·m].
    #[arg(long, default_value_t = 5.0)]
    pub u_max: f64,
    /// Input weight R in ∫ R u² dt.
    #[arg(long, default_value_t = 1.0)]
    pub weight: f64,
    /// Initial state θ1,θ2,ω1,ω2.
    #[arg(long, default_value = "0,0,0,0", allow_hyphen_values = true)]
    pub x0: String,
    /// Goal state θ1,θ2,ω1,ω2 (default upright [π, 0, 0, 0]).
    #[arg(long, allow_hyphen_values = true)]
    pub goal: Option<String>,
    /// RK4 substeps per interval.
    #[arg(long, default_value_t = 4)]
    pub substeps: usize,
    /// SQP iteration cap.
    #[arg(long, default_value_t = 1000)]
    pub max_iterations: usize,
    /// Wall-clock cap per solve [s].
    #[arg(long, default_value_t = 20.0)]
    pub max_duration: f64,
    /// Warm start from a saved trajectory file (time axis scaled to the horizon).
    #[arg(long)]
    pub warm_start: Option<PathBuf>,
    /// Save the trajectory (JSON, acrobot_control::trajectory format).
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Bisect for the shortest feasible horizon instead of solving one T.
    #[arg(long)]
    pub min_horizon: bool,
    /// Bisection bracket lower end [s] (expected infeasible).
    #[arg(long, default_value_t = 2.0)]
    pub t_lo: f64,
    /// Bisection bracket upper end [s] (expected feasible).
    #[arg(long, default_value_t = 6.0)]
    pub t_hi: f64,
    /// Bisection stops when the bracket is this narrow [s].
    #[arg(long, default_value_t = 0.02)]
    pub t_tol: f64,
    /// Plant parameters: `course` or `gymnasium`.
    #[arg(long, default_value = "course")]
    pub params: String,
    /// Skip the GIF (faster).
    #[arg(long)]
    pub no_gif: bool,
}

fn state4(s: &str, what: &'static str) -> anyhow::Result<[f64; 4]> {
    let v = parse_list(s, what)?;
    Ok(ocp::state_from_slice(what, &v)?)
}

fn traj_json(t: &ReferenceTrajectory) -> Value {
    json!({"t": t.t, "x": t.x, "u": t.u, "hold": t.hold.as_str()})
}

fn command_line() -> String {
    let args: Vec<String> = std::env::args().skip(1).collect();
    format!("acrobot {}", args.join(" "))
}

fn plot(
    sol: &OcpSolution,
    problem: &SwingUpProblem,
    common: &Common,
    stem: &str,
    no_gif: bool,
) -> anyhow::Result<Vec<String>> {
    let out = common.out_dir()?;
    let tr = &sol.trajectory;
    let col = |i: usize| tr.x.iter().map(|x| x[i]).collect::<Vec<f64>>();
    // Staircase for the zero-order hold.
    let (mut ut, mut uv) = (Vec::new(), Vec::new());
    for (k, &u) in tr.u.iter().enumerate() {
        ut.extend([tr.t[k], tr.t[k + 1]]);
        uv.extend([u, u]);
    }
    let names = [("θ1", "rad"), ("θ2", "rad"), ("ω1", "rad/s"), ("ω2", "rad/s")];
    let mut panels: Vec<Panel> = names
        .iter()
        .enumerate()
        .map(|(i, (n, unit))| {
            Panel::new(*n, "time [s]", format!("{n} [{unit}]"))
                .with(Series::line(format!("{n} (knots)"), tr.t.clone(), col(i)))
                .hline(HLine::new(problem.goal[i], format!("goal {n}")))
        })
        .collect();
    panels.push(
        Panel::new("input u(t) (zero-order hold)", "time [s]", "u [N·m]")
            .with(Series::line("u", ut, uv))
            .hline(HLine::new(problem.u_max, format!("+u_max = {}", problem.u_max)))
            .hline(HLine::new(-problem.u_max, format!("−u_max = {}", problem.u_max))),
    );
    let fig = out.join(format!("{stem}.svg"));
    save_panels(
        &fig,
        &format!(
            "Swing-up, T = {} s, N = {}: {}, cost {:.4}, terminal error {:.2e}",
            problem.horizon,
            problem.intervals,
            sol.status.as_str(),
            sol.cost,
            sol.terminal_error()
        ),
        &panels,
        2,
    )?;
    let mut figures = vec![fig.display().to_string()];
    if !no_gif {
        let gif = out.join(format!("{stem}.gif"));
        let xs: Vec<State> = tr.x.iter().map(|x| State::from_row_slice(x)).collect();
        let opts = AnimOptions { title: format!("Optimal swing-up, T = {} s", problem.horizon), ..Default::default() };
        animate_acrobot(&gif, &problem.params, &tr.t, &xs, &opts)?;
        figures.push(gif.display().to_string());
    }
    for f in &figures {
        common.note(format!("wrote {f}"));
    }
    Ok(figures)
}

fn solution_json(sol: &OcpSolution) -> Value {
    json!({
        "status": sol.status.as_str(),
        "message": sol.message,
        "cost": sol.cost,
        "max_abs_u": sol.max_abs_u,
        "terminal_error": sol.terminal_error(),
        "solve_time_s": sol.solve_time_s,
        "iterations": sol.iterations,
        "qp_iterations": sol.qp_iterations,
        "constraint_violation": sol.constraint_violation,
        "validation": sol.validation,
    })
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.max_duration.is_finite() && args.max_duration > 0.0,
        "--max-duration must be > 0, got {}",
        args.max_duration
    );
    let params = AcrobotParams::preset(&args.params)?;
    let x0 = state4(&args.x0, "x0")?;
    let goal = match &args.goal {
        Some(g) => state4(g, "goal")?,
        None => [std::f64::consts::PI, 0.0, 0.0, 0.0],
    };
    let problem = SwingUpProblem {
        params,
        horizon: args.horizon,
        intervals: args.intervals,
        u_max: args.u_max,
        input_weight: args.weight,
        x0,
        goal,
    };
    let settings = SqpSettings {
        substeps: args.substeps,
        max_iterations: args.max_iterations,
        max_duration: Duration::from_secs_f64(args.max_duration),
        ..SqpSettings::default()
    };
    problem.validate()?;
    settings.validate()?;

    if args.min_horizon {
        let search =
            MinHorizonSettings { t_lo: args.t_lo, t_hi: args.t_hi, tolerance: args.t_tol, ..Default::default() };
        common.note(format!(
            "bisecting T in [{}, {}] to {} s (N = {}, |u| <= {})",
            args.t_lo, args.t_hi, args.t_tol, args.intervals, args.u_max
        ));
        let res = ocp::min_horizon(&problem, &settings, &search)?;
        let mut figures = Vec::new();
        let mut best = Value::Null;
        if let (Some(sol), Some(t)) = (&res.solution, res.t_min) {
            let pb = SwingUpProblem { horizon: t, ..problem.clone() };
            figures = plot(sol, &pb, common, "swingup_min_horizon", args.no_gif)?;
            let mut tr = sol.trajectory.clone();
            tr.solver["command"] = json!(command_line());
            if let Some(path) = &args.save {
                tr.save(path).with_context(|| format!("saving {}", path.display()))?;
                common.note(format!("saved {}", path.display()));
            }
            best = solution_json(sol);
            best["trajectory"] = traj_json(&tr);
        }
        let value = json!({
            "t_min": res.t_min,
            "t_infeasible": res.t_infeasible,
            "method": res.method,
            "bracket": [args.t_lo, args.t_hi],
            "tolerance": args.t_tol,
            "intervals": args.intervals,
            "u_max": args.u_max,
            "probes": res.probes,
            "solution": best,
            "figures": figures,
        });
        common.emit(&value, || {
            let mut s = match (res.t_min, res.t_infeasible) {
                (Some(t), Some(lo)) => {
                    format!("shortest feasible horizon: T_min = {t:.4} s (T = {lo:.4} s infeasible), {}", res.method)
                }
                (Some(t), None) => format!("T = {t} s (the bracket's lower end) is already feasible; lower --t-lo"),
                _ => format!("even T = {} s failed; raise --t-hi", args.t_hi),
            };
            for p in &res.probes {
                s.push_str(&format!(
                    "\n  T = {:.4}: {} ({} iterations, {:.3} s)",
                    p.horizon,
                    p.status.as_str(),
                    p.iterations,
                    p.solve_time_s
                ));
            }
            s
        });
        return Ok(());
    }

    let warm;
    let guess = match &args.warm_start {
        Some(path) => {
            warm = ReferenceTrajectory::load(path)?;
            InitialGuess::Trajectory(&warm)
        }
        None => InitialGuess::LinearInterpolation,
    };
    let sol = ocp::solve(&problem, &settings, &guess)?;
    common.note(format!("{}: {}", sol.status.as_str(), sol.message));
    let mut tr = sol.trajectory.clone();
    tr.solver["command"] = json!(command_line());
    if let Some(path) = &args.save {
        tr.save(path).with_context(|| format!("saving {}", path.display()))?;
        common.note(format!("saved {}", path.display()));
    }
    let figures = plot(&sol, &problem, common, "swingup", args.no_gif)?;
    let mut value = solution_json(&sol);
    value["horizon"] = json!(args.horizon);
    value["intervals"] = json!(args.intervals);
    value["u_max"] = json!(args.u_max);
    value["trajectory"] = traj_json(&tr);
    value["figures"] = json!(figures);
    value["saved"] = json!(args.save.as_ref().map(|p| p.display().to_string()));
    common.emit(&value, || {
        format!(
            "swing-up T = {} s, N = {}: {} — {}\ncost {:.6}, max|u| {:.4}, terminal error (RK45 replay) {:.3e}, {} iterations, {:.1} ms",
            args.horizon,
            args.intervals,
            sol.status.as_str(),
            sol.message,
            sol.cost,
            sol.max_abs_u,
            sol.terminal_error(),
            sol.iterations,
            sol.solve_time_s * 1e3
        )
    });
    Ok(())
}
