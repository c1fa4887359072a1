//! `acrobot model`: Task 2.1 (equilibrium check) and 2.2 (A, B), controllability.

use acrobot_control::linearize::{eigen_pairs, linearize, rows, upright_equilibrium};
use acrobot_sim::{model, AcrobotParams};
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Plant parameters: `course` (g = 9.81) or `gymnasium` (g = 9.8).
    #[arg(long, default_value = "course")]
    pub params: String,
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let p = AcrobotParams::preset(&args.params)?;
    let eq = upright_equilibrium(&p);
    let lin = linearize(&p, &model::upright(), eq.u);
    let ev = lin.open_loop_eigenvalues();
    let value = json!({
        "equilibrium": eq,
        "A": rows(&lin.a),
        "B": rows(&lin.b),
        "controllability_rank": lin.controllability_rank(),
        "open_loop_eigenvalues": eigen_pairs(&ev),
    });
    common.emit(&value, || {
        format!(
            "upright x* = {:?}, u* = {:.3e} N·m, ‖f(x*, u*)‖ = {:.3e}\nA = {}B = {}controllability rank = {} (of 4)\nopen-loop eigenvalues: {}",
            eq.x,
            eq.u,
            eq.residual_norm,
            lin.a,
            lin.b,
            lin.controllability_rank(),
            ev.iter().map(|c| format!("{:.4}{:+.4}i", c.re, c.im)).collect::<Vec<_>>().join(", ")
        )
    });
    Ok(())
}
