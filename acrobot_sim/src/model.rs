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
//! [`dynamics_and_jacobians`] returns all three at once (for the optimizer's
//! sensitivities), sharing the trigonometry, M⁻¹ and q̈.
//! The energy E = ½ q̇ᵀ M q̇ − (m1 lc1 + m2 l1) g cos θ1 − m2 lc2 g cos(θ1 + θ2)
//! is conserved by the passive motion.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix2, Matrix4, Matrix5, Vector2, Vector4};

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
    let (th1, th2) = (x[0], x[1]);
    let (s2, c2) = th2.sin_cos();
    let trig = Trig { s2, c2, sin1: (th1 - FRAC_PI_2).cos(), sin12: (th1 + th2 - FRAC_PI_2).cos() };
    let (th1_dd, th2_dd, ..) = accelerations::<false>(p, &trig, x[2], x[3], u);
    State::new(x[2], x[3], th1_dd, th2_dd)
}

/// [`dynamics`] for the optimizer's many evaluations: the trigonometry of [`sin_cos_fast`] with
/// sin(θ1 + θ2) from the angle sum (two argument reductions instead of three libm calls) and
/// 1/d1 taken once ([`accelerations`]); equal to [`dynamics`] to rounding
/// (`fast_dynamics_match_dynamics`).
#[inline]
pub fn dynamics_fast(p: &AcrobotParams, x: &State, u: f64) -> State {
    let (trig, ..) = fast_trig(x[0], x[1]);
    let (th1_dd, th2_dd, ..) = accelerations::<true>(p, &trig, x[2], x[3], u);
    State::new(x[2], x[3], th1_dd, th2_dd)
}

/// sin θ2, cos θ2, sin θ1 and sin(θ1 + θ2), the latter two as the cosines of the shifted
/// angles t1 = θ1 − π/2 and t12 = θ1 + θ2 − π/2 the notebook writes.
#[derive(Clone, Copy)]
struct Trig {
    s2: f64,
    c2: f64,
    sin1: f64,
    sin12: f64,
}

/// The fast trigonometry: (s2, c2) = sin_cos θ2, (σ1, γ1) = sin_cos t1 (t1 = fl(θ1 − π/2)), and
/// t12 = t1 + θ2 by the angle sum: sin t12 = σ1 c2 + γ1 s2, cos t12 = γ1 c2 − σ1 s2. Returns the
/// [`Trig`], t1, sin t1 and sin t12 (for the cosines of [`dynamics_derivatives_fast`]).
#[inline(always)]
fn fast_trig(th1: f64, th2: f64) -> (Trig, f64, f64, f64) {
    let (s2, c2) = sin_cos_fast(th2);
    let t1 = th1 - FRAC_PI_2;
    let (s1, c1) = sin_cos_fast(t1);
    let (s12, c12) = (s1 * c2 + c1 * s2, c1 * c2 - s1 * s2);
    (Trig { s2, c2, sin1: c1, sin12: c12 }, t1, s1, s12)
}

/// q̈ = [θ̈1, θ̈2] (and d1, d2, the friction-adjusted φ1's inputs) of the notebook's closed form:
///
/// ```text
/// θ̈2 = (u + (d2/d1) φ1 − k ω1² s2 − φ2) / (d22 − d2²/d1),   θ̈1 = −(d2 θ̈2 + φ1) / d1
/// ```
///
/// `FAST = false`: the notebook's operation order (bit-identical to the course model);
/// `FAST = true`: r = d2 · (1/d1) once, d22 − d2 r and ·(1/d1): two divisions instead of four.
#[inline(always)]
fn accelerations<const FAST: bool>(
    p: &AcrobotParams,
    t: &Trig,
    omega1: f64,
    omega2: f64,
    u: f64,
) -> (f64, f64, f64, f64) {
    let AcrobotParams { m1, m2, l1, lc1, lc2, i1, i2, g, .. } = *p;
    let Trig { s2, c2, sin1, sin12 } = *t;
    let d1 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + i1 + i2;
    let d2 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + i2;
    let phi2 = m2 * lc2 * g * sin12;
    let phi1 = -m2 * l1 * lc2 * omega2 * omega2 * s2 - 2.0 * m2 * l1 * lc2 * omega1 * omega2 * s2
        + (m1 * lc1 + m2 * l1) * g * sin1
        + phi2;
    let (phi1, u) = with_friction(p, phi1, u, omega1, omega2);
    let (th1_dd, th2_dd) = if FAST {
        let inv_d1 = 1.0 / d1;
        let r = d2 * inv_d1;
        let th2_dd = (u + r * phi1 - m2 * l1 * lc2 * omega1 * omega1 * s2 - phi2) / (m2 * lc2 * lc2 + i2 - d2 * r);
        (-(d2 * th2_dd + phi1) * inv_d1, th2_dd)
    } else {
        let denominator = m2 * lc2 * lc2 + i2 - d2 * d2 / d1;
        let th2_dd = (u + (d2 / d1) * phi1 - m2 * l1 * lc2 * omega1 * omega1 * s2 - phi2) / denominator;
        (-(d2 * th2_dd + phi1) / d1, th2_dd)
    };
    (th1_dd, th2_dd, d1, d2)
}

/// (sin x, cos x) with one argument reduction and fdlibm's kernels (`__kernel_sin`,
/// `__kernel_cos`, Sun Microsystems 1993, freely usable), inlined and branch-light where
/// `f64::sin_cos` makes two libm calls. For |x| < 1024: x = n π/2 + r with n = round(2x/π)
/// and r = (x − n P₁) − n P₁ₜ (Cody–Waite; P₁ the first 33 bits of π/2, so n P₁ is exact,
/// P₁ₜ the next 53: the reduction error is ≤ n · 2.1e-21 ≤ 1.4e-18), carried as the pair
/// (r_hi, r_lo); then sin r, cos r by the kernels' minimax polynomials on |r| ≤ π/4 (< 1 ulp)
/// and the quadrant n mod 4. Beyond 1024 (or for NaN/∞) it is `f64::sin_cos`. Agrees with
/// libm to ≤ 1 ulp of 1 in absolute terms (`sin_cos_fast_matches_libm`).
#[inline(always)]
pub fn sin_cos_fast(x: f64) -> (f64, f64) {
    const INV_PIO2: f64 = f64::from_bits(0x3FE4_5F30_6DC9_C883);
    const PIO2_1: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
    const PIO2_1T: f64 = f64::from_bits(0x3DD0_B461_1A62_6331);
    /// 1.5 · 2^52: adding it rounds to an integer held in the low mantissa bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    const S1: f64 = f64::from_bits(0xBFC5_5555_5555_5549); // -1.66666666666666324348e-1
    const S2: f64 = f64::from_bits(0x3F81_1111_1110_F8A6); // 8.33333333332248946124e-3
    const S3: f64 = f64::from_bits(0xBF2A_01A0_19C1_61D5); // -1.98412698298579493134e-4
    const S4: f64 = f64::from_bits(0x3EC7_1DE3_57B1_FE7D); // 2.75573137070700676789e-6
    const S5: f64 = f64::from_bits(0xBE5A_E5E6_8A2B_9CEB); // -2.50507602534068634195e-8
    const S6: f64 = f64::from_bits(0x3DE5_D93A_5ACF_D57C); // 1.58969099521155010221e-10
    const C1: f64 = f64::from_bits(0x3FA5_5555_5555_554C); // 4.16666666666666019037e-2
    const C2: f64 = f64::from_bits(0xBF56_C16C_16C1_5177); // -1.38888888888741095749e-3
    const C3: f64 = f64::from_bits(0x3EFA_01A0_19CB_1590); // 2.48015872894767294178e-5
    const C4: f64 = f64::from_bits(0xBE92_7E4F_809C_52AD); // -2.75573143513906633035e-7
    const C5: f64 = f64::from_bits(0x3E21_EE9E_BDB4_B1C4); // 2.08757232129817482790e-9
    const C6: f64 = f64::from_bits(0xBDA8_FAE9_BE88_38D4); // -1.13596475577881948265e-11
    if x.is_nan() || x.abs() >= 1024.0 {
        return x.sin_cos();
    }
    let t = x * INV_PIO2 + ROUND;
    let quadrant = t.to_bits() & 3;
    let nf = t - ROUND;
    let r = x - nf * PIO2_1;
    let w = nf * PIO2_1T;
    let hi = r - w;
    let lo = (r - hi) - w;
    let z = hi * hi;
    let v = z * hi;
    let rs = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    let sin_r = hi - ((z * (0.5 * lo - v * rs) - lo) - v * S1);
    let zz = z * z;
    let rc = z * (C1 + z * (C2 + z * C3)) + zz * zz * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_hz = 1.0 - hz;
    let cos_r = one_hz + (((1.0 - one_hz) - hz) + (z * rc - hi * lo));
    match quadrant {
        0 => (sin_r, cos_r),
        1 => (cos_r, -sin_r),
        2 => (-sin_r, -cos_r),
        _ => (-cos_r, sin_r),
    }
}

/// Joint friction in the closed form: M q̈ + h + F(ω) = [0, u] is the frictionless form
/// with φ1 → φ1 + F1 and u → u − F2. Without friction the values pass through untouched,
/// so the course model's f stays bit-identical to the notebook's.
#[inline]
fn with_friction(p: &AcrobotParams, phi1: f64, u: f64, w1: f64, w2: f64) -> (f64, f64) {
    if p.has_friction() {
        let (f1, f2) = p.friction(w1, w2);
        (phi1 + f1, u - f2)
    } else {
        (phi1, u)
    }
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
    let (f1, f2) = p.friction(w1, w2);
    let qdd = if p.has_friction() {
        minv * (Vector2::new(-f1, u - f2) - bias(p, x))
    } else {
        minv * (Vector2::new(0.0, u) - bias(p, x))
    };

    let g12 = p.m2 * p.lc2 * p.g * (th1 + th2).cos();
    let g1 = (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * th1.cos();
    // ∂h/∂z for z = θ1, θ2, ω1, ω2 (columns).
    let dh_dth1 = Vector2::new(g1 + g12, g12);
    let dh_dth2 = Vector2::new(-k * (w2 * w2 + 2.0 * w1 * w2) * c2 + g12, k * w1 * w1 * c2 + g12);
    // Friction adds ∂F/∂ω (diagonal) to the velocity columns.
    let (df1, df2) = p.friction_slope(w1, w2);
    let dh_dw1 = Vector2::new(-2.0 * k * w2 * s2 + df1, 2.0 * k * w1 * s2);
    let dh_dw2 = Vector2::new(-2.0 * k * (w2 + w1) * s2, df2);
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

/// f, A = ∂f/∂x and B = ∂f/∂u at (x, u) in one pass: what [`dynamics`] and
/// [`jacobians`] return, with the shared work done once.
///
/// One `sin_cos` per distinct angle, taken with the −π/2 shift [`dynamics`] uses so
/// that f is bit-identical to it. The cosines the Jacobian needs are read off the same
/// pair, corrected by the exact rounding error r of the shifted argument
/// (t = fl(a − π/2), t + r = a − π/2 exactly, TwoSum), so that they stay as accurate
/// as `cos a` for many-turn angles:
///
/// ```text
/// (s2, c2)   = sin_cos θ2
/// (σ1, γ1)   = sin_cos t1,   t1 = θ1 − π/2:          sin θ1 = γ1,    cos θ1 = −(σ1 + r1 γ1)
/// (σ12, γ12) = sin_cos t12,  t12 = θ1 + θ2 − π/2:    sin(θ1 + θ2) = γ12,   cos(θ1 + θ2) = −(σ12 + r12 γ12)
/// ```
///
/// The mass matrix M = [[d1, d2], [d2, d22]] and its inverse
/// M⁻¹ = [[d22, −d2], [−d2, d1]] / det, det = d1 d22 − d2², are formed once. f is the
/// closed form of [`dynamics`] (same operation order), k = m2 l1 lc2:
///
/// ```text
/// φ2 = m2 lc2 g γ12,   φ1 = −k ω2² s2 − 2 k ω1 ω2 s2 + (m1 lc1 + m2 l1) g γ1 + φ2
/// θ̈2 = (u + (d2/d1) φ1 − k ω1² s2 − φ2) / (d22 − d2²/d1),   θ̈1 = −(d2 θ̈2 + φ1) / d1
/// f  = [ω1, ω2, θ̈1, θ̈2]
/// ```
///
/// and its q̈ = [θ̈1, θ̈2] is reused in the Jacobian of [`jacobians`],
/// ∂q̈/∂z = −M⁻¹ (∂h/∂z + (∂M/∂z) q̈), ∂q̈/∂u = M⁻¹ [0, 1]ᵀ:
///
/// ```text
/// g1 = (m1 lc1 + m2 l1) g cos θ1,   g12 = m2 lc2 g cos(θ1 + θ2)
/// ∂h/∂θ1 = [g1 + g12, g12]
/// ∂h/∂θ2 = [−k (ω2² + 2 ω1 ω2) c2 + g12, k ω1² c2 + g12],   (∂M/∂θ2) q̈ = [−k s2 (2 θ̈1 + θ̈2), −k s2 θ̈1]
/// ∂h/∂ω1 = [−2 k ω2 s2, 2 k ω1 s2],   ∂h/∂ω2 = [−2 k (ω2 + ω1) s2, 0]
/// A = [[0, 0, 1, 0], [0, 0, 0, 1], −M⁻¹ [∂h/∂θ1, ∂h/∂θ2 + (∂M/∂θ2) q̈, ∂h/∂ω1, ∂h/∂ω2]],
/// B = [0, 0, M⁻¹ [0, 1]ᵀ]
/// ```
///
/// B equals [`jacobians`]' bit for bit; A agrees to rounding (normwise ~1e-14), the
/// difference being q̈ from the closed form rather than M⁻¹([0, u] − h) (the two q̈
/// differ by the ½ ulp(θ1) rounding of the shifted argument, which only matters for
/// hundreds of turns: up to ~2e-13 normwise at |θ| ~ 1000 rad).
#[inline]
pub fn dynamics_and_jacobians(p: &AcrobotParams, x: &State, u: f64) -> (State, Matrix4<f64>, Vector4<f64>) {
    let (f, a, b, _) = dynamics_derivatives(p, x, u);
    (f, a, b)
}

/// f, A, B as [`dynamics_and_jacobians`] (bit-identical: the same function), and the
/// [`Curvature`] data that second derivatives of f need, from the same trigonometry.
#[inline]
pub fn dynamics_derivatives(p: &AcrobotParams, x: &State, u: f64) -> (State, Matrix4<f64>, Vector4<f64>, Curvature) {
    derivatives_with::<false>(p, x, u)
}

/// [`dynamics_derivatives`] with the trigonometry and divisions of [`dynamics_fast`] (its f is
/// [`dynamics_fast`] bit for bit, M⁻¹ from one division by det).
#[inline]
pub fn dynamics_derivatives_fast(
    p: &AcrobotParams,
    x: &State,
    u: f64,
) -> (State, Matrix4<f64>, Vector4<f64>, Curvature) {
    derivatives_with::<true>(p, x, u)
}

#[inline(always)]
fn derivatives_with<const FAST: bool>(
    p: &AcrobotParams,
    x: &State,
    u: f64,
) -> (State, Matrix4<f64>, Vector4<f64>, Curvature) {
    let (th1, th2, omega1, omega2) = (x[0], x[1], x[2], x[3]);
    let AcrobotParams { m1, m2, l1, lc1, lc2, i2, g, .. } = *p;
    let (trig, t1, t12, s1_shift, s12_shift) = if FAST {
        let (trig, t1, s1, s12) = fast_trig(th1, th2);
        (trig, t1, f64::NAN, s1, s12) // t12 is not formed (see the residual below)
    } else {
        let (s2, c2) = th2.sin_cos();
        let (t1, t12) = (th1 - FRAC_PI_2, th1 + th2 - FRAC_PI_2);
        let ((s1, c1), (s12, c12)) = (t1.sin_cos(), t12.sin_cos());
        (Trig { s2, c2, sin1: c1, sin12: c12 }, t1, t12, s1, s12)
    };
    let Trig { s2, c2, sin1: c1_shift, sin12: c12_shift } = trig;

    // f, exactly as `dynamics` (or `dynamics_fast`) computes it.
    let (th1_dd, th2_dd, d1, d2) = accelerations::<FAST>(p, &trig, omega1, omega2, u);
    let f = State::new(omega1, omega2, th1_dd, th2_dd);

    // M⁻¹ as `jacobians` forms it (M symmetric positive definite for valid parameters).
    let d22 = m2 * lc2 * lc2 + i2;
    let det = d1 * d22 - d2 * d2;
    let (n00, n01, n11) = if FAST {
        let inv = 1.0 / det;
        (d22 * inv, -d2 * inv, d1 * inv)
    } else {
        (d22 / det, -d2 / det, d1 / det)
    };

    let k = m2 * l1 * lc2;
    // cos θ1 = −sin(t1 + r1) ≈ −(sin t1 + r1 cos t1), r1 the rounding error of the shift.
    let cos1 = -(s1_shift + shift_residual(th1, t1) * c1_shift);
    // The fast path's t12 is the exact sum t1 + θ2 = θ1 + θ2 − π/2 − r1: its residual is r1's.
    let r12 = if FAST { shift_residual(th1, t1) } else { shift_residual(th1 + th2, t12) };
    let cos12 = -(s12_shift + r12 * c12_shift);
    let g12 = m2 * lc2 * g * cos12;
    let g1 = (m1 * lc1 + m2 * l1) * g * cos1;
    let (w1, w2) = (omega1, omega2);
    // Columns of ∂h/∂z (+ (∂M/∂θ2) q̈ for θ2), z = θ1, θ2, ω1, ω2.
    let ks2 = k * s2;
    let (df1, df2) = p.friction_slope(w1, w2);
    let cols = [
        (g1 + g12, g12),
        (
            -k * (w2 * w2 + 2.0 * w1 * w2) * c2 + g12 + (-2.0 * ks2 * th1_dd + -ks2 * th2_dd),
            k * w1 * w1 * c2 + g12 + -ks2 * th1_dd,
        ),
        (-2.0 * k * w2 * s2 + df1, 2.0 * k * w1 * s2),
        (-2.0 * k * (w2 + w1) * s2, df2),
    ];

    let mut a = Matrix4::zeros();
    a[(0, 2)] = 1.0;
    a[(1, 3)] = 1.0;
    for (j, &(c0, c1)) in cols.iter().enumerate() {
        a[(2, j)] = -(n00 * c0 + n01 * c1);
        a[(3, j)] = -(n01 * c0 + n11 * c1);
    }
    let b = Vector4::new(0.0, 0.0, n01, n11);
    let (fc1, fc2) = p.friction_curvature(w1, w2);
    let curv = Curvature {
        k,
        grav1: (m1 * lc1 + m2 * l1) * g,
        grav2: m2 * lc2 * g,
        s2,
        c2,
        sin1: c1_shift,
        sin12: c12_shift,
        w1,
        w2,
        minv: [n00, n01, n11],
        qdd: [th1_dd, th2_dd],
        dqdd: [[a[(2, 0)], a[(2, 1)], a[(2, 2)], a[(2, 3)], n01], [a[(3, 0)], a[(3, 1)], a[(3, 2)], a[(3, 3)], n11]],
        friction: [fc1, fc2],
    };
    (f, a, b, curv)
}

/// What [`Curvature::weighted_hessian`] needs of f at one (x, u): the trigonometry, M⁻¹, q̈
/// and ∂q̈/∂(x, u) of [`dynamics_derivatives`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Curvature {
    /// k = m2 l1 lc2.
    k: f64,
    /// (m1 lc1 + m2 l1) g and m2 lc2 g.
    grav1: f64,
    grav2: f64,
    s2: f64,
    c2: f64,
    /// sin θ1 and sin(θ1 + θ2).
    sin1: f64,
    sin12: f64,
    w1: f64,
    w2: f64,
    /// M⁻¹ = [[n00, n01], [n01, n11]].
    minv: [f64; 3],
    qdd: [f64; 2],
    /// Rows ∂θ̈1/∂(θ1, θ2, ω1, ω2, u) and ∂θ̈2/∂(…).
    dqdd: [[f64; 5]; 2],
    /// F1''(ω1), F2''(ω2) of the friction.
    friction: [f64; 2],
}

impl Curvature {
    /// The rows ∂θ̈1/∂(θ1, θ2, ω1, ω2, u) and ∂θ̈2/∂(…): rows 2 and 3 of [A B] (rows 0 and 1
    /// are [0 0 1 0 0] and [0 0 0 1 0]), so callers can apply [A B] without the zeros.
    pub fn acceleration_rows(&self) -> &[[f64; 5]; 2] {
        &self.dqdd
    }

    /// The Hessian ∇²_{(x,u)} (νᵀ f(x, u)) (5×5, symmetric; variables θ1, θ2, ω1, ω2, u).
    ///
    /// Only q̈ = M(θ2)⁻¹ r, r = [0, u] − h(q, q̇) − F(q̇), is nonlinear. Differentiating
    /// M q̈ = r twice (M depends on θ2 only, M' = ∂M/∂θ2, M'' = ∂²M/∂θ2², D = ∂q̈/∂(x, u)):
    ///
    /// ```text
    /// M ∂²q̈/∂a∂b = ∂²r/∂a∂b − [a = b = θ2] M'' q̈ − [a = θ2] M' D_b − [b = θ2] M' D_a
    /// ```
    ///
    /// so with η = M⁻¹ [ν3, ν4] and w = M' η,
    /// H_ab = −ηᵀ ∂²(h + F)/∂a∂b − [a = b = θ2] ηᵀ M'' q̈ − [a = θ2] wᵀ D_b − [b = θ2] wᵀ D_a,
    /// where M' = −k s2 [[2, 1], [1, 0]], M'' = −k c2 [[2, 1], [1, 0]] and the nonzero second
    /// derivatives of h = [−k (ω2² + 2 ω1 ω2) s2 + G1 sin θ1 + G2 sin(θ1 + θ2),
    /// k ω1² s2 + G2 sin(θ1 + θ2)] are
    ///
    /// ```text
    /// ∂²/∂θ1²   = −[G1 sin θ1 + G2 S12, G2 S12],   ∂²/∂θ1∂θ2 = −G2 S12 [1, 1]   (S12 = sin(θ1 + θ2))
    /// ∂²/∂θ2²   = [k (ω2² + 2 ω1 ω2) s2 − G2 S12, −k ω1² s2 − G2 S12]
    /// ∂²/∂θ2∂ω1 = [−2 k ω2 c2, 2 k ω1 c2],   ∂²/∂θ2∂ω2 = [−2 k (ω1 + ω2) c2, 0]
    /// ∂²/∂ω1²   = [0, 2 k s2],   ∂²/∂ω1∂ω2 = [−2 k s2, 0],   ∂²/∂ω2² = [−2 k s2, 0]
    /// ```
    ///
    /// and F adds F1''(ω1) to ∂²/∂ω1² of the first row and F2''(ω2) to ∂²/∂ω2² of the second.
    pub fn weighted_hessian(&self, nu: &Vector4<f64>) -> Matrix5<f64> {
        let Curvature { k, grav1, grav2, s2, c2, sin1, sin12, w1, w2, .. } = *self;
        let [n00, n01, n11] = self.minv;
        let (e0, e1) = (n00 * nu[2] + n01 * nu[3], n01 * nu[2] + n11 * nu[3]);
        let g12 = grav2 * sin12;
        let mut hm = Matrix5::zeros();
        hm[(0, 0)] = e0 * (grav1 * sin1 + g12) + e1 * g12;
        hm[(0, 1)] = (e0 + e1) * g12;
        hm[(1, 1)] = -e0 * (k * (w2 * w2 + 2.0 * w1 * w2) * s2 - g12) + e1 * (k * w1 * w1 * s2 + g12);
        hm[(1, 2)] = 2.0 * k * c2 * (w2 * e0 - w1 * e1);
        hm[(1, 3)] = 2.0 * k * (w1 + w2) * c2 * e0;
        hm[(2, 2)] = -2.0 * k * s2 * e1 - e0 * self.friction[0];
        hm[(2, 3)] = 2.0 * k * s2 * e0;
        hm[(3, 3)] = 2.0 * k * s2 * e0 - e1 * self.friction[1];
        // θ2 terms of M(θ2): w = M' η, ηᵀ M'' q̈.
        let (wa, wb) = (-k * s2 * (2.0 * e0 + e1), -k * s2 * e0);
        let [qa, qb] = self.qdd;
        hm[(1, 1)] += k * c2 * (e0 * (2.0 * qa + qb) + e1 * qa);
        // Upper triangle: row θ2 for b ≥ θ2 (twice on the diagonal), column θ2 for b = θ1.
        let wd = |b: usize| wa * self.dqdd[0][b] + wb * self.dqdd[1][b];
        hm[(0, 1)] -= wd(0);
        hm[(1, 1)] -= 2.0 * wd(1);
        for b in 2..5 {
            hm[(1, b)] -= wd(b);
        }
        for r in 0..5 {
            for c in 0..r {
                hm[(r, c)] = hm[(c, r)];
            }
        }
        hm
    }
}

/// The rounding error r = (a − π/2) − t of t = fl(a − π/2) (Knuth's TwoSum, exact).
#[inline]
fn shift_residual(a: f64, t: f64) -> f64 {
    let b = -FRAC_PI_2;
    let bb = t - a;
    (a - (t - bb)) + (b - bb)
}

/// The (state, input) points (x, u) ± ε e_j for central differences in the stacked variable
/// w = (x, u): j < 4 moves x[j], j = 4 moves u. Returns ((x₊, u₊), (x₋, u₋)).
pub fn central_pair(x: &State, u: f64, j: usize, eps: f64) -> ((State, f64), (State, f64)) {
    let (mut xp, mut xm, mut up, mut um) = (*x, *x, u, u);
    if j < 4 {
        xp[j] += eps;
        xm[j] -= eps;
    } else {
        up += eps;
        um -= eps;
    }
    ((xp, up), (xm, um))
}

/// Torque that holds configuration (θ1, θ2) at rest, if one exists: the second row
/// of M q̈ + h = [0, u] at q̈ = 0, q̇ = 0 gives u = gravity₂, and the first row requires
/// gravity₁ = 0. Returns (u, residual of the unactuated row).
pub fn static_torque(p: &AcrobotParams, th1: f64, th2: f64) -> (f64, f64) {
    let gq = gravity(p, &State::new(th1, th2, 0.0, 0.0));
    (gq[1], gq[0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    /// Pseudo-random (params, x, u): wrapped and many-turn angles (up to ±1000 rad),
    /// slow and fast motion (up to ±1000 rad/s), the course and random parameters.
    fn samples() -> Vec<(AcrobotParams, State, f64)> {
        let mut rng = Pcg64::seed_from_u64(0x5eed_acb0);
        let mut out = Vec::new();
        let ranges =
            [(PI, 1.0, 1.0), (PI, 20.0, 10.0), (100.0, 50.0, 50.0), (1.0e3, 10.0, 10.0), (1.0e3, 1.0e3, 1.0e3)];
        for (ang, vel, tau) in ranges {
            for i in 0..5_000 {
                let p = if i % 4 == 3 {
                    AcrobotParams {
                        m1: rng.gen_range(0.2..3.0),
                        m2: rng.gen_range(0.2..3.0),
                        l1: rng.gen_range(0.3..2.0),
                        lc1: rng.gen_range(0.1..1.0),
                        lc2: rng.gen_range(0.1..1.0),
                        i1: rng.gen_range(0.05..2.0),
                        i2: rng.gen_range(0.05..2.0),
                        g: rng.gen_range(0.0..20.0),
                        ..AcrobotParams::default()
                    }
                } else {
                    AcrobotParams::default()
                };
                let x = State::new(
                    rng.gen_range(-ang..ang),
                    rng.gen_range(-ang..ang),
                    rng.gen_range(-vel..vel),
                    rng.gen_range(-vel..vel),
                );
                out.push((p, x, rng.gen_range(-tau..tau)));
            }
        }
        // Equilibria and exact multiples of π, where the sines vanish.
        for x in [upright(), hanging_down(), State::new(-PI, 0.0, 0.0, 0.0), State::new(3.0 * PI, -2.0 * PI, 0.0, 0.0)]
        {
            out.push((AcrobotParams::default(), x, 0.0));
        }
        out
    }

    #[test]
    fn fused_f_is_bit_identical_to_dynamics() {
        for (p, x, u) in samples() {
            let (f, _, _) = dynamics_and_jacobians(&p, &x, u);
            let fr = dynamics(&p, &x, u);
            for i in 0..4 {
                assert_eq!(f[i].to_bits(), fr[i].to_bits(), "f[{i}] at x = {x:?}, u = {u}: {} vs {}", f[i], fr[i]);
            }
        }
    }

    /// `sin_cos_fast` against libm's sin and cos: within 1 ulp of the libm value plus 2e-18
    /// absolute (the reduction error near the zeros of large arguments), over dense points in
    /// ±10, random ones in ±1024, near multiples of π/2 and at special values (beyond 1024, NaN
    /// and ∞ it is libm's own).
    #[test]
    fn sin_cos_fast_matches_libm() {
        let mut rng = Pcg64::seed_from_u64(0x51_c05);
        let mut xs: Vec<f64> = (0..200_000).map(|i| -10.0 + 20.0 * i as f64 / 200_000.0).collect();
        xs.extend((0..200_000).map(|_| rng.gen_range(-1024.0..1024.0)));
        for k in -650..=650 {
            let c = f64::from(k) * FRAC_PI_2;
            xs.extend([c, c + 1e-9, c - 1e-12, c + 0.785, c - 0.786]);
        }
        xs.extend([0.0, -0.0, 1e-300, -1e-20, 1e-8, 1023.999, -1023.999, 1024.0, 5e5, -1e300]);
        let ulp = |v: f64| f64::from_bits(v.abs().to_bits() + 1) - v.abs();
        let mut worst = 0.0_f64;
        for &x in &xs {
            let (s, c) = sin_cos_fast(x);
            for (got, want) in [(s, x.sin()), (c, x.cos())] {
                let err = (got - want).abs();
                assert!(err <= ulp(want) + 2e-18, "x = {x:e}: {got:e} vs libm {want:e} ({err:e})");
                if want.abs() > 1e-3 {
                    worst = worst.max(err / ulp(want));
                }
            }
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos_fast(x);
            assert!(s.is_nan() && c.is_nan());
        }
        eprintln!("sin_cos_fast: worst difference from libm {worst:.3} ulp (|value| > 1e-3) over {} points", xs.len());
    }

    /// The fast-trigonometry f, A, B and curvature equal the libm ones to rounding (1e-14
    /// normwise relative; 1e-12 beyond two turns), and the fused f is `dynamics_fast` bit for bit.
    #[test]
    fn fast_dynamics_match_dynamics() {
        let (mut worst, mut worst_far) = (0.0_f64, 0.0_f64);
        for (p, x, u) in samples() {
            let (f, a, b, c) = dynamics_derivatives_fast(&p, &x, u);
            let ff = dynamics_fast(&p, &x, u);
            assert!(f.iter().zip(ff.iter()).all(|(a, b)| a.to_bits() == b.to_bits()), "x = {x:?}");
            let (fr, ar, br, cr) = dynamics_derivatives(&p, &x, u);
            // Relative to max(‖·‖∞, 1): at the equilibria f is ~1e-16 (sin π), all rounding.
            let rel = |d: f64, r: f64| d / r.max(1.0);
            let e = rel((f - fr).amax(), fr.amax())
                .max(rel((a - ar).amax(), ar.amax()))
                .max(rel((b - br).amax(), br.amax()));
            let nu = Vector4::new(1.0, -2.0, 3.0, 0.5);
            let (h, hr) = (c.weighted_hessian(&nu), cr.weighted_hessian(&nu));
            let e = e.max(rel((h - hr).amax(), hr.amax()));
            // Beyond two turns the libm path's rounded argument sums (θ1 + θ2 − π/2: ½ ulp, 7e-15 at
            // 66 rad) and entries that cancel make the two differ by more than a few ulp.
            let far = x[0].abs().max(x[1].abs()) > 4.0 * PI;
            assert!(e <= if far { 1e-12 } else { 1e-14 }, "x = {x:?}, u = {u}: {e:e}");
            if far {
                worst_far = worst_far.max(e);
            } else {
                worst = worst.max(e);
            }
        }
        eprintln!("fast dynamics: worst normwise relative difference {worst:e} (|θ| > 4π: {worst_far:e})");
    }

    /// A and B agree with `jacobians` to 1e-13 relative, normwise (max-abs entry of the
    /// difference over max-abs entry of the reference): single entries of A are sums
    /// that can cancel to ~0, so entrywise relative error measures nothing there.
    ///
    /// Beyond ±100 rad the bound is 1e-12: A reuses the q̈ of `dynamics`, whose
    /// cos(θ − π/2) carries the rounding of the shifted argument (½ ulp(θ), 5.7e-14 at
    /// 1000 rad), while `jacobians` takes q̈ = M⁻¹([0, u] − h) with sin θ; the two
    /// references themselves differ in q̈ by up to ~8e-13 relative at |θ| ≤ 1000 rad.
    #[test]
    fn fused_jacobians_match_jacobians() {
        let (mut worst_a, mut worst_far, mut worst_b) = (0.0_f64, 0.0_f64, 0.0_f64);
        for (p, x, u) in samples() {
            let (_, a, b) = dynamics_and_jacobians(&p, &x, u);
            let (ar, br) = jacobians(&p, &x, u);
            assert_eq!(a.fixed_rows::<2>(0), ar.fixed_rows::<2>(0));
            let rel_a = (a - ar).amax() / ar.amax();
            let rel_b = (b - br).amax() / br.amax();
            let tol_a = if x[0].abs().max(x[1].abs()) <= 100.0 { 1e-13 } else { 1e-12 };
            assert!(rel_a <= tol_a, "A at x = {x:?}, u = {u}: rel {rel_a:e}\n{a}\nvs\n{ar}");
            assert!(rel_b <= 1e-13, "B at x = {x:?}, u = {u}: rel {rel_b:e}\n{b}\nvs\n{br}");
            if tol_a == 1e-13 {
                worst_a = worst_a.max(rel_a);
            } else {
                worst_far = worst_far.max(rel_a);
            }
            worst_b = worst_b.max(rel_b);
        }
        eprintln!(
            "worst normwise relative difference: A {worst_a:e} (|θ| <= 100 rad), {worst_far:e} (beyond), B {worst_b:e}"
        );
    }

    /// The analytic ∇²(νᵀf) against central differences of the analytic Jacobian [A | B]ᵀν
    /// (step 1e-5 relative): course and random parameters, with and without damping and
    /// Coulomb friction, |θ| ≤ 2π, |ω| ≤ 10, random ν. Normwise relative difference ≤ 1e-6
    /// (the differences' truncation error is ~ε² ≈ 1e-10 relative, their rounding ~1e-11 / ε²).
    #[test]
    fn weighted_hessian_matches_differences_of_the_jacobian() {
        let mut rng = Pcg64::seed_from_u64(0x2d_0e55);
        let mut worst = 0.0_f64;
        for i in 0..4_000 {
            let mut p = AcrobotParams::default();
            if i % 2 == 1 {
                p.m1 = rng.gen_range(0.2..3.0);
                p.m2 = rng.gen_range(0.2..3.0);
                p.l1 = rng.gen_range(0.3..2.0);
                p.lc1 = rng.gen_range(0.1..1.0);
                p.lc2 = rng.gen_range(0.1..1.0);
                p.i1 = rng.gen_range(0.05..2.0);
                p.i2 = rng.gen_range(0.05..2.0);
            }
            if i % 3 == 1 {
                (p.b1, p.b2) = (rng.gen_range(0.0..0.5), rng.gen_range(0.0..0.5));
                (p.cf1, p.cf2) = (rng.gen_range(0.0..0.5), rng.gen_range(0.0..0.5));
            }
            let two_pi = 2.0 * PI;
            let x = State::new(
                rng.gen_range(-two_pi..two_pi),
                rng.gen_range(-two_pi..two_pi),
                rng.gen_range(-10.0..10.0),
                rng.gen_range(-10.0..10.0),
            );
            let u = rng.gen_range(-5.0..5.0);
            let nu = Vector4::new(
                rng.gen_range(-3.0..3.0),
                rng.gen_range(-3.0..3.0),
                rng.gen_range(-3.0..3.0),
                rng.gen_range(-3.0..3.0),
            );
            let (_, _, _, curv) = dynamics_derivatives(&p, &x, u);
            let hm = curv.weighted_hessian(&nu);
            let grad = |x: &State, u: f64| {
                let (_, a, b) = dynamics_and_jacobians(&p, x, u);
                let g = a.transpose() * nu;
                [g[0], g[1], g[2], g[3], b.dot(&nu)]
            };
            let mut fd = Matrix5::zeros();
            for j in 0..5 {
                let w = if j < 4 { x[j] } else { u };
                let eps = 1e-5 * (1.0 + w.abs());
                let ((xp, up), (xm, um)) = central_pair(&x, u, j, eps);
                let (gp, gm) = (grad(&xp, up), grad(&xm, um));
                for r in 0..5 {
                    fd[(r, j)] = (gp[r] - gm[r]) / (2.0 * eps);
                }
            }
            assert_eq!(hm, hm.transpose(), "not symmetric");
            let rel = (hm - fd).amax() / fd.amax().max(1e-3);
            assert!(rel <= 1e-6, "x = {x:?}, u = {u}, nu = {nu:?}, {p:?}: rel {rel:e}\n{hm}\nvs\n{fd}");
            worst = worst.max(rel);
        }
        eprintln!("worst normwise relative difference of the curvature: {worst:e}");
    }

    /// (mantissa, exponent) with value = mantissa · 2^exponent, exactly.
    fn exact(v: f64) -> (i128, i32) {
        let bits = v.to_bits();
        let e = ((bits >> 52) & 0x7ff) as i32;
        let frac = (bits & ((1 << 52) - 1)) as i128;
        let (m, e) = if e == 0 { (frac, -1074) } else { (frac | (1 << 52), e - 1075) };
        (if v.is_sign_negative() { -m } else { m }, e)
    }

    #[test]
    fn shift_residual_is_the_exact_rounding_error() {
        // a − FRAC_PI_2 = t + r exactly, checked in integer arithmetic.
        for a in [0.0, 1.0, PI, -PI, 0.3, 1.0e3 + 0.1, -659.9572553023028, -12345.678, 1.0e-10] {
            let t = a - FRAC_PI_2;
            let r = shift_residual(a, t);
            let terms = [exact(a), exact(-FRAC_PI_2), exact(-t), exact(-r)];
            let e0 = terms.iter().filter(|(m, _)| *m != 0).map(|&(_, e)| e).min().unwrap();
            let sum: i128 = terms.iter().map(|&(m, e)| if m == 0 { 0 } else { m << (e - e0) }).sum();
            assert_eq!(sum, 0, "a = {a}: t = {t}, r = {r:e}");
            assert!(r.abs() <= 0.5 * f64::EPSILON * t.abs(), "a = {a}: r = {r:e}");
        }
    }
}
