//! `acrobot passive`: Task 1 — the passive motion (u = 0) from x0 = [0.3, 0.4, 0, 0]
//! for 5 s with the course's solver settings, plotted (θ1 and θ2, labelled as
//! such — the notebook plots X[2], which is ω1) and animated.

use acrobot_sim::integrate::Rk45Options;
use acrobot_sim::{model, simulate_continuous, AcrobotParams, State};
use acrobot_viz::{animate_acrobot, save_panels, AnimOptions, Panel, Series};
use serde_json::json;

use crate::common::{parse_state, Common};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Initial state θ1,θ2,ω1,ω2.
    #[arg(long, default_value = "0.3,0.4,0,0", allow_hyphen_values = true)]
    pub x0: String,
    /// Simulated time [s].
    #[arg(long, default_value_t = 5.0)]
    pub duration: f64,
    /// Plant parameters: `course` or `gymnasium`.
    #[arg(long, default_value = "course")]
    pub params: String,
    /// Skip the GIF (faster).
    #[arg(long)]
    pub no_gif: bool,
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let p = AcrobotParams::preset(&args.params)?;
    let x0: State = parse_state(&args.x0)?;
    anyhow::ensure!(args.duration.is_finite() && args.duration > 0.0, "--duration must be > 0, got {}", args.duration);
    let traj = simulate_continuous(&p, |_, _| 0.0, &x0, args.duration, Rk45Options::course())?;
    let out = common.out_dir()?;

    let e: Vec<f64> = traj.x.iter().map(|x| model::energy(&p, x)).collect();
    let e0 = e[0];
    let drift = e.iter().fold(0.0_f64, |m, v| m.max((v - e0).abs())) / e0.abs().max(1e-12);
    let col = |i: usize| traj.x.iter().map(|x| x[i]).collect::<Vec<f64>>();
    let height: Vec<f64> = traj.x.iter().map(|x| model::tip_height(&p, x)).collect();
    let fig = out.join("passive_angles.svg");
    save_panels(
        &fig,
        &format!("Passive Acrobot (u = 0), x0 = {:?}", x0.as_slice()),
        &[
            Panel::new("joint angles", "time [s]", "angle [rad]")
                .with(Series::line("θ1", traj.t.clone(), col(0)))
                .with(Series::line("θ2", traj.t.clone(), col(1))),
            Panel::new("joint velocities", "time [s]", "rate [rad/s]")
                .with(Series::line("ω1", traj.t.clone(), col(2)))
                .with(Series::line("ω2", traj.t.clone(), col(3))),
            Panel::new("tip height", "time [s]", "height [m]").with(Series::line("tip height", traj.t.clone(), height)),
            Panel::new("energy conservation", "time [s]", "E(t) − E(0) [J]").with(Series::line(
                "E(t) − E(0)",
                traj.t.clone(),
                e.iter().map(|v| v - e0).collect(),
            )),
        ],
        2,
    )?;
    let mut figures = vec![fig.display().to_string()];
    if !args.no_gif {
        let gif = out.join("passive.gif");
        let opts = AnimOptions {
            title: format!("Passive motion, θ1₀ = {:.2}, θ2₀ = {:.2}", x0[0], x0[1]),
            ..Default::default()
        };
        animate_acrobot(&gif, &p, &traj.t, &traj.x, &opts)?;
        figures.push(gif.display().to_string());
    }
    for f in &figures {
        common.note(format!("wrote {f}"));
    }
    let xf = traj.final_state().copied().unwrap_or(x0);
    let value = json!({
        "x0": x0.as_slice(),
        "duration": args.duration,
        "solver": {"method": "RK45", "rtol": 1e-6, "atol": 1e-8, "max_step": 0.01},
        "samples": traj.t.len(),
        "final_state": xf.as_slice(),
        "energy_initial": e0,
        "energy_max_relative_drift": drift,
        "figures": figures,
    });
    common.emit(&value, || {
        format!(
            "passive run: {} steps over {} s, final state {:?}, energy drift {:.2e} (relative)\nfigures: {}",
            traj.t.len(),
            args.duration,
            xf.as_slice(),
            drift,
            figures.join(", ")
        )
    });
    Ok(())
}
