//! The Acrobot equations of motion, exactly as the course notebook writes them.
//!
//! State x = [θ1, θ2, ω1, ω2]: θ1 is the first link's angle from the hanging-down
//! vertical, θ2 the second link's angle relative to the first, ωi = θ̇i. The input u
//! is the elbow torque. Upright is x* = [π, 0, 0, 0].
//!
//! In manipulator form M(q) q̈ + h(q, q̇) = [0, u]ᵀ with
//!
//! ```text
//! d1  = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos θ2) + I1 + I2
//! d2  = m2 (lc2² + l1 lc2 cos θ2) + I2
//! d22 = m2 lc2² + I2
//! M   = [[d1, d2], [d2, d22]]
//! φ2  = m2 lc2 g cos(θ1 + θ2 − π/2)
//! φ1  = −m2 l1 lc2 ω2² sin θ2 − 2 m2 l1 lc2 ω1 ω2 sin θ2 + (m1 lc1 + m2 l1) g cos(θ1 − π/2) + φ2
//! h   = [φ1, m2 l1 lc2 ω1² sin θ2 + φ2]
//! ```
//!
//! [`dynamics`] evaluates the notebook's closed form (θ̈2 first, then θ̈1) with the
//! same operation order; [`jacobians`] differentiates q̈ = M⁻¹([0, u] − h) analytically:
//! ∂q̈/∂z = −M⁻¹ (∂h/∂z + (∂M/∂z) q̈) and ∂q̈/∂u = M⁻¹ [0, 1]ᵀ.
//! The energy E = ½ q̇ᵀ M q̇ − (m1 lc1 + m2 l1) g cos θ1 − m2 lc2 g cos(θ1 + θ2)
//! is conserved by the passive motion.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};

use crate::params::AcrobotParams;

/// x = [θ1, θ2, ω1, ω2].
pub type State = Vector4<f64>;

/// The upright equilibrium x* = [π, 0, 0, 0].
pub fn upright() -> State {
    State::new(PI, 0.0, 0.0, 0.0)
}

/// Hanging straight down, at rest.
pub fn hanging_down() -> State {
    State::zeros()
}

/// Wrap an angle to [−π, π), as the course's `wrap_angle` ((a + π) mod 2π − π).
pub fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// ẋ = f(x, u): the notebook's `acrobot_dynamics`.
#[inline]
pub fn dynamics(p: &AcrobotParams, x: &State, u: f64) -> State {
    let (th1, th2, omega1, omega2) = (x[0], x[1], x[2], x[3]);
    let AcrobotParams { m1, m2, l1, lc1, lc2, i1, i2, g, .. } = *p;
    let (s2, c2) = th2.sin_cos();
    let d1 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + i1 + i2;
    let d2 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + i2;
    let phi2 = m2 * lc2 * g * (th1 + th2 - FRAC_PI_2).cos();
    let phi1 = -m2 * l1 * lc2 * omega2 * omega2 * s2 - 2.0 * m2 * l1 * lc2 * omega1 * omega2 * s2
        + (m1 * lc1 + m2 * l1) * g * (th1 - FRAC_PI_2).cos()
        + phi2;
    let denominator = m2 * lc2 * lc2 + i2 - d2 * d2 / d1;
    let th2_dd = (u + (d2 / d1) * phi1 - m2 * l1 * lc2 * omega1 * omega1 * s2 - phi2) / denominator;
    let th1_dd = -(d2 * th2_dd + phi1) / d1;
    State::new(omega1, omega2, th1_dd, th2_dd)
}

/// The mass (inertia) matrix M(θ2).
pub fn mass_matrix(p: &AcrobotParams, x: &State) -> Matrix2<f64> {
    let c2 = x[1].cos();
    let d1 = p.m1 * p.lc1 * p.lc1 + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2 + 2.0 * p.l1 * p.lc2 * c2) + p.i1 + p.i2;
    let d2 = p.m2 * (p.lc2 * p.lc2 + p.l1 * p.lc2 * c2) + p.i2;
    let d22 = p.m2 * p.lc2 * p.lc2 + p.i2;
    Matrix2::new(d1, d2, d2, d22)
}

/// The bias term h(q, q̇) (Coriolis, centrifugal and gravity), so that M q̈ + h = [0, u].
pub fn bias(p: &AcrobotParams, x: &State) -> Vector2<f64> {
    let (th1, th2, w1, w2) = (x[0], x[1], x[2], x[3]);
    let s2 = th2.sin();
    let k = p.m2 * p.l1 * p.lc2;
    let phi2 = p.m2 * p.lc2 * p.g * (th1 + th2).sin();
    let phi1 = -k * w2 * w2 * s2 - 2.0 * k * w1 * w2 * s2 + (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * th1.sin() + phi2;
    Vector2::new(phi1, k * w1 * w1 * s2 + phi2)
}

/// The gravity part of the bias: ∂V/∂q.
pub fn gravity(p: &AcrobotParams, x: &State) -> Vector2<f64> {
    let phi2 = p.m2 * p.lc2 * p.g * (x[0] + x[1]).sin();
    Vector2::new((p.m1 * p.lc1 + p.m2 * p.l1) * p.g * x[0].sin() + phi2, phi2)
}

/// Kinetic energy ½ q̇ᵀ M q̇.
pub fn kinetic_energy(p: &AcrobotParams, x: &State) -> f64 {
    let qd = Vector2::new(x[2], x[3]);
    0.5 * qd.dot(&(mass_matrix(p, x) * qd))
}

/// Potential energy, zero at the pivot height: −(m1 lc1 + m2 l1) g cos θ1 − m2 lc2 g cos(θ1 + θ2).
pub fn potential_energy(p: &AcrobotParams, x: &State) -> f64 {
    -(p.m1 * p.lc1 + p.m2 * p.l1) * p.g * x[0].cos() - p.m2 * p.lc2 * p.g * (x[0] + x[1]).cos()
}

/// Total mechanical energy.
pub fn energy(p: &AcrobotParams, x: &State) -> f64 {
    kinetic_energy(p, x) + potential_energy(p, x)
}

/// Elbow and tip positions (x right, y up; pivot at the origin).
pub fn link_positions(p: &AcrobotParams, x: &State) -> [(f64, f64); 2] {
    let (x1, y1) = (p.l1 * x[0].sin(), -p.l1 * x[0].cos());
    let (x2, y2) = (x1 + p.l2 * (x[0] + x[1]).sin(), y1 - p.l2 * (x[0] + x[1]).cos());
    [(x1, y1), (x2, y2)]
}

/// Tip height above the pivot: −l1 cos θ1 − l2 cos(θ1 + θ2) (the course's
/// `-cos(θ1) - cos(θ1 + θ2)` for unit links). Upright gives l1 + l2 = 2.
pub fn tip_height(p: &AcrobotParams, x: &State) -> f64 {
    -p.l1 * x[0].cos() - p.l2 * (x[0] + x[1]).cos()
}

/// Analytic Jacobians of f at (x, u): A = ∂f/∂x (4×4) and B = ∂f/∂u (4×1).
pub fn jacobians(p: &AcrobotParams, x: &State, u: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let (th1, th2, w1, w2) = (x[0], x[1], x[2], x[3]);
    let (s2, c2) = th2.sin_cos();
    let k = p.m2 * p.l1 * p.lc2;
    let m = mass_matrix(p, x);
    // M is symmetric positive definite for valid parameters.
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    let minv = Matrix2::new(m[(1, 1)], -m[(0, 1)], -m[(1, 0)], m[(0, 0)]) / det;
    let qdd = minv * (Vector2::new(0.0, u) - bias(p, x));

    let g12 = p.m2 * p.lc2 * p.g * (th1 + th2).cos();
    let g1 = (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * th1.cos();
    // ∂h/∂z for z = θ1, θ2, ω1, ω2 (columns).
    let dh_dth1 = Vector2::new(g1 + g12, g12);
    let dh_dth2 = Vector2::new(-k * (w2 * w2 + 2.0 * w1 * w2) * c2 + g12, k * w1 * w1 * c2 + g12);
    let dh_dw1 = Vector2::new(-2.0 * k * w2 * s2, 2.0 * k * w1 * s2);
    let dh_dw2 = Vector2::new(-2.0 * k * (w2 + w1) * s2, 0.0);
    // ∂M/∂θ2 q̈ (M depends on θ2 only).
    let dm_dth2 = Matrix2::new(-2.0 * k * s2, -k * s2, -k * s2, 0.0);
    let cols = [dh_dth1, dh_dth2 + dm_dth2 * qdd, dh_dw1, dh_dw2];

    let mut a = Matrix4::zeros();
    a[(0, 2)] = 1.0;
    a[(1, 3)] = 1.0;
    for (j, c) in cols.iter().enumerate() {
        let d = -(minv * c);
        a[(2, j)] = d[0];
        a[(3, j)] = d[1];
    }
    let bu = minv * Vector2::new(0.0, 1.0);
    let b = Vector4::new(0.0, 0.0, bu[0], bu[1]);
    (a, b)
}

/// Torque that holds configuration (θ1, θ2) at rest, if one exists: the second row
/// of M q̈ + h = [0, u] at q̈ = 0, q̇ = 0 gives u = gravity₂, and the first row requires
/// gravity₁ = 0. Returns (u, residual of the unactuated row).
pub fn static_torque(p: &AcrobotParams, th1: f64, th2: f64) -> (f64, f64) {
    let gq = gravity(p, &State::new(th1, th2, 0.0, 0.0));
    (gq[1], gq[0])
}
