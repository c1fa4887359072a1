//! `acrobot track`: course Task 3.2 — track the optimal swing-up reference with the
//! LTV-MPC on the nonlinear plant (sampled-data loop, torque saturated at u_max),
//! report tracking error, solve times and effort, plot reference vs actual and animate.

use std::path::{Path, PathBuf};

use acrobot_control::mpc::{MpcSettings, MpcTracker, Terminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::metrics::state_error;
use acrobot_sim::{simulate_sampled, Integrator, Plant, SampledOptions, State, Trajectory};
use acrobot_viz::{animate_acrobot, save_panels, AnimOptions, Panel, Series};
use anyhow::Context;
use nalgebra::Matrix4;
use serde_json::json;

use crate::common::{parse_list, Common};

/// The default reference: the swing-up optimizer's committed T = 5 s, N = 100 solution.
pub const DEFAULT_TRAJECTORY: &str = "trajectories/swingup_T5_N100.json";

/// MPC options shared by `track` and `hybrid`.
#[derive(clap::Args, Debug, Clone)]
pub struct MpcArgs {
    /// Reference trajectory file (the trajectory JSON format).
    #[arg(long, default_value = DEFAULT_TRAJECTORY)]
    pub trajectory: PathBuf,
    /// MPC horizon N [periods].
    #[arg(long, default_value_t = 20)]
    pub horizon: usize,
    /// Control period [s].
    #[arg(long, default_value_t = 0.02)]
    pub period: f64,
    /// Diagonal of Q (state-error weight) q1,q2,q3,q4.
    #[arg(long, default_value = "10,10,1,1")]
    pub q: String,
    /// Input-error weight R.
    #[arg(long, default_value_t = 0.1)]
    pub r: f64,
    /// Terminal weight: `sweep` (time-varying Riccati along the reference) or `lqr`
    /// (the upright LQR's S with the same Q, R).
    #[arg(long, default_value = "sweep")]
    pub terminal: String,
    /// Torque limit [N·m].
    #[arg(long, default_value_t = 5.0)]
    pub u_max: f64,
}

impl MpcArgs {
    pub fn load_reference(&self) -> anyhow::Result<Reference> {
        let traj = ReferenceTrajectory::load(&self.trajectory).with_context(|| {
            format!("reference trajectory {} (make it with `acrobot swingup`)", self.trajectory.display())
        })?;
        Ok(Reference::new(&traj)?)
    }

    pub fn q_matrix(&self) -> anyhow::Result<Matrix4<f64>> {
        let q = parse_list(&self.q, "--q")?;
        anyhow::ensure!(q.len() == 4, "--q needs 4 numbers, got {}", q.len());
        Ok(acrobot_control::lqr::diag_q(&q)?)
    }

    /// MPC settings; `lqr_s` is the upright LQR's Riccati S for `--terminal lqr`.
    pub fn settings(&self, reference: &Reference) -> anyhow::Result<MpcSettings> {
        let q = self.q_matrix()?;
        let terminal = match self.terminal.as_str() {
            "sweep" => Terminal::RiccatiSweep { extension_s: 10.0 },
            "lqr" => {
                let sol = acrobot_control::lqr::LqrController::upright_with_solution(
                    reference.params(),
                    &q,
                    self.r,
                    Some(self.u_max),
                )?
                .1;
                Terminal::Fixed { p: sol.s }
            }
            other => anyhow::bail!("--terminal `{other}`: expected `sweep` or `lqr`"),
        };
        let s = MpcSettings {
            horizon: self.horizon,
            period: self.period,
            q,
            r: self.r,
            terminal,
            u_max: self.u_max,
            ..Default::default()
        };
        s.validate()?;
        Ok(s)
    }
}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub mpc: MpcArgs,
    /// Keep running this long past the reference's end (goal held) [s].
    #[arg(long, default_value_t = 0.0)]
    pub extra: f64,
    /// Skip the GIF (faster).
    #[arg(long)]
    pub no_gif: bool,
}

/// median, p99 and max of a sample (nearest-rank percentiles); zeros when empty.
pub fn time_stats(v: &[f64]) -> serde_json::Value {
    if v.is_empty() {
        return json!({"median": 0.0, "p99": 0.0, "max": 0.0});
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = |p: f64| s[((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    json!({"median": rank(0.5), "p99": rank(0.99), "max": s[s.len() - 1]})
}

/// ‖wrap(x_k − x_ref(t_k))‖₂ along a run.
pub fn tracking_errors(traj: &Trajectory, reference: &Reference) -> Vec<f64> {
    traj.t.iter().zip(&traj.x).map(|(t, x)| state_error(x, &reference.x(*t)).norm()).collect()
}

fn col(x: &[State], i: usize) -> Vec<f64> {
    x.iter().map(|v| v[i]).collect()
}

pub fn state_panels(t: &[f64], x: &[State], reference: Option<&Reference>) -> Vec<Panel> {
    let names = [("θ1", "rad"), ("θ2", "rad"), ("ω1", "rad/s"), ("ω2", "rad/s")];
    names
        .iter()
        .enumerate()
        .map(|(i, (n, unit))| {
            let mut p = Panel::new(*n, "time [s]", format!("{n} [{unit}]")).with(Series::line(
                format!("{n} actual"),
                t.to_vec(),
                col(x, i),
            ));
            if let Some(r) = reference {
                p = p.with(Series::dashed(
                    format!("{n} reference"),
                    t.to_vec(),
                    t.iter().map(|tk| r.x(*tk)[i]).collect(),
                ));
            }
            p
        })
        .collect()
}

pub fn gif(path: &Path, p: &acrobot_sim::AcrobotParams, traj: &Trajectory, title: &str) -> anyhow::Result<()> {
    let opts = AnimOptions { title: title.to_string(), ..Default::default() };
    animate_acrobot(path, p, &traj.t, &traj.x, &opts)?;
    Ok(())
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    anyhow::ensure!(args.extra.is_finite() && args.extra >= 0.0, "--extra must be >= 0");
    let reference = args.mpc.load_reference()?;
    let settings = args.mpc.settings(&reference)?;
    let p = *reference.params();
    let mut mpc = MpcTracker::new(reference.clone(), settings.clone())?;
    let plant = Plant::new(p, Integrator::Rk4 { substeps: 10 })?;
    let duration = reference.t_end() - reference.t_start() + args.extra;
    let opts = SampledOptions::new(settings.period, duration).with_u_max(settings.u_max);
    let x0 = reference.x(reference.t_start());
    let traj = simulate_sampled(&plant, &mut mpc, &x0, &opts)?;

    let errors = tracking_errors(&traj, &reference);
    let final_error = *errors.last().unwrap_or(&f64::NAN);
    let max_err = errors.iter().fold(0.0_f64, |m, v| m.max(*v));
    let times: Vec<f64> = traj.controls.iter().map(|c| c.solve_time_s).collect();
    let mut statuses: Vec<&str> = traj.controls.iter().map(|c| c.status.as_str()).collect();
    statuses.sort();
    statuses.dedup();
    let not_ok = traj.controls.iter().filter(|c| !c.status.is_ok()).count();

    let out = common.out_dir()?;
    let tu: Vec<f64> = traj.t[..traj.u.len()].to_vec();
    let fig_states = out.join("track_states.svg");
    save_panels(
        &fig_states,
        "MPC tracking of the swing-up: reference (dashed) vs actual",
        &state_panels(&traj.t, &traj.x, Some(&reference)),
        2,
    )?;
    let fig_u = out.join("track_input.svg");
    let u_ref: Vec<f64> = tu.iter().map(|t| reference.u_mean(*t, t + settings.period)).collect();
    save_panels(
        &fig_u,
        "MPC tracking: input and tracking error",
        &[
            Panel::new("torque", "time [s]", "u [N·m]")
                .with(Series::line("u applied", tu.clone(), traj.u.clone()))
                .with(Series::dashed("u_ref", tu.clone(), u_ref)),
            Panel::new("tracking error ‖x − x_ref‖", "time [s]", "error").with(Series::line(
                "‖e‖₂",
                traj.t.clone(),
                errors.clone(),
            )),
        ],
        1,
    )?;
    let mut figures = vec![fig_states.display().to_string(), fig_u.display().to_string()];
    if !args.no_gif {
        let g = out.join("track.gif");
        gif(&g, &p, &traj, "MPC tracking of the swing-up")?;
        figures.push(g.display().to_string());
    }
    for f in &figures {
        common.note(format!("wrote {f}"));
    }
    let value = json!({
        "final_error": final_error,
        "max_tracking_error": max_err,
        "solve_time_s": time_stats(&times),
        "energy": traj.control_energy(),
        "max_abs_u": traj.peak_abs_u(),
        "steps": traj.u.len(),
        "statuses": statuses,
        "non_ok_steps": not_ok,
        "final_state": traj.final_state().map(|x| x.as_slice().to_vec()),
        "settings": settings,
        "trajectory": args.mpc.trajectory.display().to_string(),
        "figures": figures,
    });
    common.emit(&value, || {
        format!(
            "tracked {} for {:.2} s: final error {:.3e}, max error {:.3e}, energy {:.3}, max |u| {:.3}, solve time {}\nfigures: {}",
            args.mpc.trajectory.display(),
            duration,
            final_error,
            max_err,
            traj.control_energy(),
            traj.peak_abs_u(),
            time_stats(&times),
            figures.join(", ")
        )
    });
    Ok(())
}
