//! Equilibria, linearization and controllability (course Tasks 2.1–2.3 step 1).
//!
//! At the upright x* = [π, 0, 0, 0] gravity's torques vanish (sin π = 0), so the
//! holding torque is u* = m2 lc2 g sin(θ1 + θ2) = 0 and f(x*, u*) = 0. The linear
//! model ẋ ≈ A (x − x*) + B (u − u*) uses the analytic Jacobians of
//! [`acrobot_sim::model::jacobians`]; controllability is the rank of
//! 𝒞 = [B, AB, A²B, A³B].

use acrobot_sim::model::{dynamics, jacobians, static_torque, State};
use acrobot_sim::AcrobotParams;
use nalgebra::{Complex, Matrix4, Vector4};
use serde::Serialize;

/// An equilibrium (x*, u*) and how well it satisfies f(x*, u*) = 0.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Equilibrium {
    pub x: [f64; 4],
    pub u: f64,
    /// ‖f(x*, u*)‖₂.
    pub residual_norm: f64,
}

/// The torque that holds (θ1, θ2) at rest and the residual ‖f‖ there. A
/// configuration that no torque can hold (the unactuated row non-zero) shows up as
/// a non-zero residual.
pub fn equilibrium(p: &AcrobotParams, th1: f64, th2: f64) -> Equilibrium {
    let (u, _unactuated) = static_torque(p, th1, th2);
    let x = State::new(th1, th2, 0.0, 0.0);
    let residual_norm = dynamics(p, &x, u).norm();
    Equilibrium { x: [th1, th2, 0.0, 0.0], u, residual_norm }
}

/// The upright equilibrium of the given plant.
pub fn upright_equilibrium(p: &AcrobotParams) -> Equilibrium {
    equilibrium(p, std::f64::consts::PI, 0.0)
}

/// A and B of the linearization at (x, u).
#[derive(Clone, Copy, Debug)]
pub struct Linearization {
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
}

pub fn linearize(p: &AcrobotParams, x: &State, u: f64) -> Linearization {
    let (a, b) = jacobians(p, x, u);
    Linearization { a, b }
}

impl Linearization {
    /// 𝒞 = [B, AB, A²B, A³B].
    pub fn controllability_matrix(&self) -> Matrix4<f64> {
        let mut c = Matrix4::zeros();
        let mut col = self.b;
        for j in 0..4 {
            c.set_column(j, &col);
            col = self.a * col;
        }
        c
    }

    /// Numerical rank of 𝒞 with numpy's `matrix_rank` tolerance (σ_max · 4 · ε).
    pub fn controllability_rank(&self) -> usize {
        numerical_rank(&self.controllability_matrix())
    }

    /// Eigenvalues of A (open loop), sorted by real part then imaginary part.
    pub fn open_loop_eigenvalues(&self) -> Vec<Complex<f64>> {
        sorted_eigenvalues(&self.a)
    }
}

/// Numerical rank with numpy's default tolerance.
pub fn numerical_rank(m: &Matrix4<f64>) -> usize {
    let sv = m.singular_values();
    let smax = sv.max();
    let tol = smax * 4.0 * f64::EPSILON;
    sv.iter().filter(|&&s| s > tol).count()
}

/// Eigenvalues of a real 4×4 matrix, sorted by (re, im).
pub fn sorted_eigenvalues(m: &Matrix4<f64>) -> Vec<Complex<f64>> {
    let mut ev: Vec<Complex<f64>> = m.complex_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    ev
}

/// Eigenvalues as `[[re, im], ...]` for JSON.
pub fn eigen_pairs(ev: &[Complex<f64>]) -> Vec<[f64; 2]> {
    ev.iter().map(|c| [c.re, c.im]).collect()
}

/// A matrix as rows for JSON.
pub fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R).map(|i| (0..C).map(|j| m[(i, j)]).collect()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_is_an_equilibrium_with_zero_torque() {
        let p = AcrobotParams::default();
        let eq = upright_equilibrium(&p);
        assert!(eq.u.abs() < 1e-12, "u* = {}", eq.u);
        assert!(eq.residual_norm < 1e-12, "residual {}", eq.residual_norm);
    }

    #[test]
    fn a_non_equilibrium_configuration_has_a_residual() {
        let p = AcrobotParams::default();
        // θ1 = π/2 with the links straight: gravity pulls the unactuated shoulder.
        assert!(equilibrium(&p, std::f64::consts::FRAC_PI_2, 0.0).residual_norm > 1.0);
    }

    #[test]
    fn upright_linearization_is_controllable_and_unstable() {
        let p = AcrobotParams::default();
        let lin = linearize(&p, &acrobot_sim::model::upright(), 0.0);
        assert_eq!(lin.controllability_rank(), 4);
        assert!(lin.open_loop_eigenvalues().iter().any(|e| e.re > 0.1));
    }
}
