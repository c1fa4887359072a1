//! One multiple-shooting interval: the RK4 flow of the full nonlinear model over one period
//! with the input held (zero-order hold), and its exact sensitivities.
//!
//! With M substeps of length δ = h / M and the model ẋ = f(x, u)
//! ([`acrobot_sim::model::dynamics_and_jacobians`] gives f, A = ∂f/∂x, B = ∂f/∂u at once),
//! one substep from s is
//!
//! ```text
//! k1 = f(s),  k2 = f(s + δ/2 k1),  k3 = f(s + δ/2 k2),  k4 = f(s + δ k3)
//! s⁺ = s + δ/6 (k1 + 2 k2 + 2 k3 + k4)
//! ```
//!
//! and its derivatives follow by the chain rule through the stages (A_i, B_i the Jacobians at the
//! stage points; "exact" means: the derivative of the discrete map that is integrated, not of the
//! continuous flow, so the Gauss–Newton model matches the shooting defects to rounding):
//!
//! ```text
//! ∂k1/∂s = A1,                    ∂k1/∂u = B1
//! ∂k2/∂s = A2 (I + δ/2 ∂k1/∂s),   ∂k2/∂u = A2 δ/2 ∂k1/∂u + B2
//! ∂k3/∂s = A3 (I + δ/2 ∂k2/∂s),   ∂k3/∂u = A3 δ/2 ∂k2/∂u + B3
//! ∂k4/∂s = A4 (I + δ ∂k3/∂s),     ∂k4/∂u = A4 δ ∂k3/∂u + B4
//! S_x = I + δ/6 (∂k1/∂s + 2 ∂k2/∂s + 2 ∂k3/∂s + ∂k4/∂s),   S_u likewise
//! ```
//!
//! Over the M substeps Φ ← S_x Φ and Γ ← S_x Γ + S_u (Φ = I, Γ = 0 at the start), so the
//! interval's map F(x, u) has ∂F/∂x = Φ and ∂F/∂u = Γ.

use acrobot_sim::model::{dynamics_and_jacobians, State};
use acrobot_sim::AcrobotParams;
use nalgebra::{Matrix4, Vector4};

/// F(x, u), ∂F/∂x and ∂F/∂u of one period h by RK4 with `substeps` equal substeps.
pub fn flow_and_sensitivities(
    p: &AcrobotParams,
    x: &State,
    u: f64,
    h: f64,
    substeps: usize,
) -> (State, Matrix4<f64>, Vector4<f64>) {
    let dt = h / substeps as f64;
    let eye = Matrix4::identity();
    let (mut s, mut phi, mut gam) = (*x, eye, Vector4::zeros());
    for _ in 0..substeps {
        let (k1, a1, b1) = dynamics_and_jacobians(p, &s, u);
        let (k2, a2, b2) = dynamics_and_jacobians(p, &(s + k1 * (0.5 * dt)), u);
        let (k3, a3, b3) = dynamics_and_jacobians(p, &(s + k2 * (0.5 * dt)), u);
        let (k4, a4, b4) = dynamics_and_jacobians(p, &(s + k3 * dt), u);
        let d2x = a2 * (eye + a1 * (0.5 * dt));
        let d2u = a2 * (b1 * (0.5 * dt)) + b2;
        let d3x = a3 * (eye + d2x * (0.5 * dt));
        let d3u = a3 * (d2u * (0.5 * dt)) + b3;
        let d4x = a4 * (eye + d3x * dt);
        let d4u = a4 * (d3u * dt) + b4;
        let sx = eye + (a1 + d2x * 2.0 + d3x * 2.0 + d4x) * (dt / 6.0);
        let su = (b1 + d2u * 2.0 + d3u * 2.0 + d4u) * (dt / 6.0);
        phi = sx * phi;
        gam = sx * gam + su;
        s += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
    (s, phi, gam)
}

/// F(x, u) alone (the same arithmetic as [`flow_and_sensitivities`]' state).
pub fn flow(p: &AcrobotParams, x: &State, u: f64, h: f64, substeps: usize) -> State {
    let dt = h / substeps as f64;
    let f = |s: &State| acrobot_sim::model::dynamics(p, s, u);
    let mut s = *x;
    for _ in 0..substeps {
        let k1 = f(&s);
        let k2 = f(&(s + k1 * (0.5 * dt)));
        let k3 = f(&(s + k2 * (0.5 * dt)));
        let k4 = f(&(s + k3 * dt));
        s += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use acrobot_sim::integrate::rk4_integrate;
    use acrobot_sim::model::dynamics;

    #[test]
    fn sensitivities_match_central_differences_and_the_flow_matches_rk4() {
        let p = AcrobotParams { b1: 0.05, b2: -0.03, ..AcrobotParams::default() };
        let x = State::new(2.1, -0.7, 1.3, -2.4);
        let (u, h, m) = (1.7, 0.02, 3);
        let (f, a, b) = flow_and_sensitivities(&p, &x, u, h, m);
        let reference = rk4_integrate(&mut |_t, y: &State| dynamics(&p, y, u), 0.0, &x, h / m as f64, m);
        assert!((f - reference).abs().max() < 1e-12, "flow {f} vs rk4 {reference}");
        assert!((flow(&p, &x, u, h, m) - f).abs().max() < 1e-13);
        let eps = 1e-6;
        for j in 0..4 {
            let mut dx = State::zeros();
            dx[j] = eps;
            let col = (flow(&p, &(x + dx), u, h, m) - flow(&p, &(x - dx), u, h, m)) / (2.0 * eps);
            assert!((col - a.column(j)).abs().max() < 1e-8, "column {j}: {col} vs {}", a.column(j));
        }
        let col = (flow(&p, &x, u + eps, h, m) - flow(&p, &x, u - eps, h, m)) / (2.0 * eps);
        assert!((col - b).abs().max() < 1e-8, "∂F/∂u: {col} vs {b}");
    }
}
