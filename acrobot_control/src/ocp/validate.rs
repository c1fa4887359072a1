//! Open-loop replay of an optimized input on the nonlinear model.
//!
//! For a zero-order hold the input is constant on each [t_k, t_{k+1}), so the replay
//! integrates ẋ = f(x, u_k) with the adaptive Dormand–Prince RK45 of acrobot_sim over each
//! interval separately (restarting at every knot, where u jumps), starting from x(0) = x0:
//!
//! ```text
//! x(t_{k+1}) = x(t_k) + ∫_{t_k}^{t_{k+1}} f(x(s), u_k) ds,      e_T = ‖x(T) − x_goal‖₂.
//! ```

use acrobot_sim::integrate::{Rk45, Rk45Options};
use acrobot_sim::model::{dynamics, State};
use acrobot_sim::AcrobotParams;
use serde::Serialize;

use super::OcpError;

/// The replay's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Validation {
    /// ‖x(T) − x_goal‖₂ of the replay.
    pub terminal_error: f64,
    /// x(T) of the replay.
    pub terminal_state: [f64; 4],
    /// max_k ‖x(t_k) − x_k‖∞ between the replay and the optimizer's knots.
    pub max_knot_deviation: f64,
    pub rtol: f64,
    pub atol: f64,
}

/// Replay the zero-order-hold input `u` (N values on the knot grid `t`, N+1 times) from `x0`.
/// `knots` (N+1 states) are compared with the replay; `goal` gives the terminal error.
pub fn resimulate_zoh(
    params: &AcrobotParams,
    t: &[f64],
    u: &[f64],
    x0: &[f64; 4],
    knots: &[[f64; 4]],
    goal: &[f64; 4],
    rtol: f64,
) -> Result<Validation, OcpError> {
    if t.len() != u.len() + 1 {
        return Err(OcpError::SizeMismatch {
            what: "knot times for the inputs",
            expected: u.len() + 1,
            found: t.len(),
        });
    }
    if knots.len() != t.len() {
        return Err(OcpError::SizeMismatch { what: "knot states", expected: t.len(), found: knots.len() });
    }
    let options = Rk45Options::tight(rtol);
    let rk = Rk45::new(options).map_err(|e| OcpError::Validation(e.to_string()))?;
    let mut x = State::from_row_slice(x0);
    let mut dev = 0.0f64;
    for k in 0..u.len() {
        let uk = u[k];
        dev = dev.max((x - State::from_row_slice(&knots[k])).amax());
        x = rk
            .solve_final(|_, y: &State| dynamics(params, y, uk), t[k], &x, t[k + 1])
            .map_err(|e| OcpError::Validation(e.to_string()))?;
    }
    dev = dev.max((x - State::from_row_slice(&knots[u.len()])).amax());
    let g = State::from_row_slice(goal);
    Ok(Validation {
        terminal_error: (x - g).norm(),
        terminal_state: [x[0], x[1], x[2], x[3]],
        max_knot_deviation: dev,
        rtol: options.rtol,
        atol: options.atol,
    })
}
