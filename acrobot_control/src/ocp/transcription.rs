//! Multiple-shooting transcription with RK4 substeps and a zero-order hold.
//!
//! The horizon [0, T] is split into N intervals of length h = T/N. On interval k the
//! input is held constant (zero-order hold, u(t) = u_k for t ∈ [t_k, t_{k+1})) and the
//! state is propagated by M classical RK4 substeps of size h_s = h/M:
//!
//! ```text
//! F(x_k, u_k) = RK4^M(x_k, u_k; h_s),     c_k = F(x_k, u_k) − x_{k+1} = 0   (k = 0..N−1)
//! ```
//!
//! The exact Jacobian G_k = [∂F/∂x, ∂F/∂u] (4×5) is propagated through every RK4 stage
//! by forward sensitivities with acrobot_sim's analytic A = ∂f/∂x, B = ∂f/∂u:
//!
//! ```text
//! S_0 = [I | 0],   k_i = f(y_i, u),   dk_i = A(y_i, u) S_i + B(y_i, u) e_5ᵀ,
//! y_{i+1} = y + a_i h_s k_i,   S_{i+1} = S + a_i h_s dk_i,
//! y⁺ = y + h_s/6 (k_1 + 2k_2 + 2k_3 + k_4),   S⁺ = S + h_s/6 (dk_1 + 2dk_2 + 2dk_3 + dk_4).
//! ```
//!
//! With the hold exact, the running cost ∫₀ᵀ R u² dt = R h Σ_k u_k² is exact too.

use acrobot_sim::model::{dynamics_derivatives_fast, dynamics_fast, State};
use acrobot_sim::AcrobotParams;
use nalgebra::{Matrix4, SMatrix, Vector4};

/// 4×5 Jacobian of the interval map with respect to (x_k, u_k).
pub type IntervalJacobian = SMatrix<f64, 4, 5>;

#[inline]
fn stage_sens(p: &AcrobotParams, y: &State, u: f64, s: &IntervalJacobian) -> (State, IntervalJacobian) {
    let (k, a, b, _): (State, Matrix4<f64>, Vector4<f64>, _) = dynamics_derivatives_fast(p, y, u);
    let mut dk = a * s;
    for i in 0..4 {
        dk[(i, 4)] += b[i];
    }
    (k, dk)
}

/// F(x, u) over one interval of length `h` with `substeps` RK4 steps (no Jacobian).
#[inline]
pub fn interval_map(p: &AcrobotParams, x: &State, u: f64, h: f64, substeps: usize) -> State {
    let hs = h / substeps as f64;
    let mut y = *x;
    for _ in 0..substeps {
        let k1 = dynamics_fast(p, &y, u);
        let k2 = dynamics_fast(p, &(y + k1 * (0.5 * hs)), u);
        let k3 = dynamics_fast(p, &(y + k2 * (0.5 * hs)), u);
        let k4 = dynamics_fast(p, &(y + k3 * hs), u);
        y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
    }
    y
}

/// F(x, u) and its exact Jacobian G = [∂F/∂x, ∂F/∂u].
#[inline]
pub fn interval_map_jac(p: &AcrobotParams, x: &State, u: f64, h: f64, substeps: usize) -> (State, IntervalJacobian) {
    let hs = h / substeps as f64;
    let mut y = *x;
    let mut s = IntervalJacobian::zeros();
    for i in 0..4 {
        s[(i, i)] = 1.0;
    }
    for _ in 0..substeps {
        let (k1, d1) = stage_sens(p, &y, u, &s);
        let (k2, d2) = stage_sens(p, &(y + k1 * (0.5 * hs)), u, &(s + d1 * (0.5 * hs)));
        let (k3, d3) = stage_sens(p, &(y + k2 * (0.5 * hs)), u, &(s + d2 * (0.5 * hs)));
        let (k4, d4) = stage_sens(p, &(y + k3 * hs), u, &(s + d3 * hs));
        y += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
        s += (d1 + d2 * 2.0 + d3 * 2.0 + d4) * (hs / 6.0);
    }
    (y, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_central_differences() {
        let p = AcrobotParams::default();
        let x = State::new(0.7, -1.2, 2.0, -3.0);
        let u = 1.3;
        let (h, m) = (0.05, 3);
        let (_, g) = interval_map_jac(&p, &x, u, h, m);
        let eps = 1e-6;
        for j in 0..5 {
            let ((xp, up), (xm, um)) = acrobot_sim::model::central_pair(&x, u, j, eps);
            let fd = (interval_map(&p, &xp, up, h, m) - interval_map(&p, &xm, um, h, m)) / (2.0 * eps);
            for i in 0..4 {
                assert!((fd[i] - g[(i, j)]).abs() < 1e-7, "G[{i},{j}] = {} vs fd {}", g[(i, j)], fd[i]);
            }
        }
    }

    #[test]
    fn map_and_jacobian_variant_agree() {
        let p = AcrobotParams::default();
        let x = State::new(0.1, 0.2, -0.3, 0.4);
        let a = interval_map(&p, &x, -2.0, 0.05, 4);
        let (b, _) = interval_map_jac(&p, &x, -2.0, 0.05, 4);
        assert!((a - b).norm() < 1e-14);
    }
}
