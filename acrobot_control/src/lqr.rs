//! Continuous-time LQR: the algebraic Riccati equation solved here, and the
//! state-feedback controller built on it (course Task 2.3).
//!
//! For ẋ = A x + B u and the cost J = ∫ (xᵀ Q x + R u²) dt, the optimal law is
//! u = −K x with K = R⁻¹ Bᵀ S, where S = Sᵀ ⪰ 0 is the *stabilizing* solution of
//! the continuous algebraic Riccati equation (CARE)
//!
//! ```text
//! Aᵀ S + S A − S B R⁻¹ Bᵀ S + Q = 0,      A − B K Hurwitz.
//! ```
//!
//! # Method
//!
//! 0. **Single-input spectral start** (tried first, [`LqrSettings::spectral_start`]):
//!    the optimal closed-loop polynomial from the Chang–Letov spectral factorization
//!    Δc(s)Δc(−s) = Δ(s)Δ(−s) + R⁻¹ n(−s)ᵀ Q n(s), n(s) = adj(sI − A) B (a quartic in
//!    s², roots by Aberth–Ehrlich), the gain placing its stable roots by Ackermann's
//!    formula, then S by a Lyapunov solve and Newton–Kleinman polishing (step 2) and
//!    the checks of step 3. Any ill-posed step hands over to steps 1–3.
//! 1. **Matrix sign function** of the Hamiltonian
//!    `H = [[A, −G], [−Q, −Aᵀ]]`, G = B R⁻¹ Bᵀ, by the scaled Newton iteration
//!    `Z₀ = H, Z_{k+1} = ½ (c_k Z_k + (c_k Z_k)⁻¹)`, `c_k = |det Z_k|^(−1/8)`
//!    (determinantal scaling, switched off once the iteration is close). The limit
//!    W = sign(H) has eigenvalue −1 on H's stable invariant subspace span [I; S], so
//!    `(W + I) [I; S] = 0`, i.e. the overdetermined (8×4) system
//!    `[W₁₂; W₂₂ + I] S = −[W₁₁ + I; W₂₁]`, solved by QR least squares.
//! 2. **Newton–Kleinman** refinement from that (stabilizing) start: with
//!    K_j = R⁻¹ Bᵀ S_j and A_j = A − B K_j, solve the Lyapunov equation
//!    `A_jᵀ S_{j+1} + S_{j+1} A_j = −(Q + K_jᵀ R K_j)` (10 unknowns of the symmetric
//!    S, one 10×10 LU), which converges quadratically to the stabilizing solution.
//! 3. **Checks**: the relative residual
//!    `‖Aᵀ S + S A − S G S + Q‖_F / max(1, ‖Q‖_F + 2‖Aᵀ S‖_F + ‖S G S‖_F)` must be
//!    ≤ [`LqrSettings::max_residual`] and A − B K must be Hurwitz. When not, the pair
//!    is diagnosed: an uncontrollable mode with Re λ ≥ 0 (PBH test:
//!    rank [A − λI, B] < 4) is [`LqrError::Uncontrollable`]; otherwise the Hamiltonian
//!    has eigenvalues on the imaginary axis (a mode that Q does not see and that sits
//!    on the axis) and no stabilizing solution exists.
//!
//! # Input checks
//!
//! Every entry finite; Q symmetric (‖Q − Qᵀ‖ ≤ 1e-10 · max(1, ‖Q‖)) and positive
//! semidefinite (λ_min(Q) ≥ −1e-12 · max(1, ‖Q‖), tested by a Cholesky factorization
//! of Q + δI); R > 0. The dynamically sized entry point [`lqr_dyn`] adds size checks.
//!
//! # Controller
//!
//! [`LqrController`] applies u = u* − K e with e = x − x* (angles wrapped to
//! [−π, π), [`acrobot_sim::metrics::state_error`]), clamped to ±u_max when set.

use acrobot_sim::metrics::state_error;
use acrobot_sim::model::{upright, State};
use acrobot_sim::{AcrobotParams, Control, Controller, Mode, SolverStatus};
use nalgebra::{Complex, DMatrix, Matrix4, RowVector4, SMatrix, SVector, Vector4};
use serde_json::json;
use thiserror::Error;

use crate::linearize::{eigen_pairs, linearize, numerical_rank, rows, sorted_eigenvalues, upright_equilibrium};

type Matrix8 = SMatrix<f64, 8, 8>;
type Matrix8x4 = SMatrix<f64, 8, 4>;

/// Why no LQR gain could be computed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LqrError {
    #[error("non-finite entry in {what}")]
    NonFinite { what: &'static str },
    #[error("{what} has size {got:?}, expected {expected:?}")]
    Dimension { what: &'static str, expected: (usize, usize), got: (usize, usize) },
    #[error("Q is not symmetric (max |Q - Qᵀ| = {asymmetry:e})")]
    QNotSymmetric { asymmetry: f64 },
    #[error("Q is not positive semidefinite (smallest eigenvalue {min_eigenvalue:e})")]
    QNotPositiveSemidefinite { min_eigenvalue: f64 },
    #[error("R = {r} must be > 0 (positive definite)")]
    RNotPositive { r: f64 },
    #[error("(A, B) is not stabilizable: the mode λ = {}{:+}i is uncontrollable (controllability rank {rank} of 4)", eigenvalue[0], eigenvalue[1])]
    Uncontrollable { eigenvalue: [f64; 2], rank: usize },
    #[error("no stabilizing Riccati solution: {reason}")]
    NoStabilizingSolution { reason: String },
    #[error("Riccati solver did not converge after {iterations} iterations (relative residual {residual:e})")]
    NoConvergence { iterations: usize, residual: f64 },
    #[error("invalid LQR settings: {0}")]
    InvalidSettings(String),
    #[error("invalid plant: {0}")]
    InvalidPlant(String),
}

/// Iteration limits and tolerances of the CARE solver.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LqrSettings {
    /// Cap on sign-function Newton iterations.
    pub max_sign_iterations: usize,
    /// Relative step ‖Z_{k+1} − Z_k‖₁ / ‖Z_{k+1}‖₁ that ends the sign iteration.
    pub sign_tolerance: f64,
    /// Cap on Newton–Kleinman refinement steps.
    pub max_newton_steps: usize,
    /// Largest accepted relative CARE residual.
    pub max_residual: f64,
    /// Try the single-input spectral-factorization start (Chang–Letov + Ackermann)
    /// before the Hamiltonian sign function; the sign function remains the fallback.
    pub spectral_start: bool,
}

impl Default for LqrSettings {
    fn default() -> Self {
        Self {
            max_sign_iterations: 100,
            sign_tolerance: 1e-10,
            max_newton_steps: 8,
            max_residual: 1e-9,
            spectral_start: true,
        }
    }
}

impl LqrSettings {
    pub fn validate(&self) -> Result<(), LqrError> {
        if self.max_sign_iterations == 0 {
            return Err(LqrError::InvalidSettings("max_sign_iterations must be >= 1".into()));
        }
        if !(self.sign_tolerance.is_finite() && self.sign_tolerance > 0.0 && self.sign_tolerance < 1.0) {
            return Err(LqrError::InvalidSettings(format!(
                "sign_tolerance = {} must be in (0, 1)",
                self.sign_tolerance
            )));
        }
        if !(self.max_residual.is_finite() && self.max_residual > 0.0) {
            return Err(LqrError::InvalidSettings(format!(
                "max_residual = {} must be finite and > 0",
                self.max_residual
            )));
        }
        Ok(())
    }
}

/// The LQR answer: gain, Riccati solution, closed-loop spectrum and residual.
#[derive(Clone, Debug, PartialEq)]
pub struct LqrSolution {
    /// K = R⁻¹ Bᵀ S (u = −K x).
    pub k: RowVector4<f64>,
    /// The stabilizing CARE solution.
    pub s: Matrix4<f64>,
    /// Eigenvalues of A − B K, sorted by (re, im); all with Re < 0.
    pub closed_loop_eigenvalues: Vec<Complex<f64>>,
    /// Relative CARE residual (see the module docs).
    pub residual: f64,
}

impl LqrSolution {
    /// `{"K": [[1×4]], "S": [[4×4]], "closed_loop_eigenvalues": [[re, im], ...], "residual": f}`.
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "K": rows(&self.k),
            "S": rows(&self.s),
            "closed_loop_eigenvalues": eigen_pairs(&self.closed_loop_eigenvalues),
            "residual": self.residual,
        })
    }
}

fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Q = diag(values); exactly four finite values.
pub fn diag_q(values: &[f64]) -> Result<Matrix4<f64>, LqrError> {
    if values.len() != 4 {
        return Err(LqrError::Dimension { what: "Q diagonal", expected: (4, 1), got: (values.len(), 1) });
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(LqrError::NonFinite { what: "Q" });
    }
    Ok(Matrix4::from_diagonal(&Vector4::from_column_slice(values)))
}

fn check_inputs(a: &Matrix4<f64>, b: &Vector4<f64>, q: &Matrix4<f64>, r: f64) -> Result<(), LqrError> {
    if !all_finite(a) {
        return Err(LqrError::NonFinite { what: "A" });
    }
    if !all_finite(b) {
        return Err(LqrError::NonFinite { what: "B" });
    }
    if !all_finite(q) {
        return Err(LqrError::NonFinite { what: "Q" });
    }
    if !r.is_finite() {
        return Err(LqrError::NonFinite { what: "R" });
    }
    if r <= 0.0 {
        return Err(LqrError::RNotPositive { r });
    }
    let qscale = q.abs().max().max(1.0);
    let asymmetry = (q - q.transpose()).abs().max();
    if asymmetry > 1e-10 * qscale {
        return Err(LqrError::QNotSymmetric { asymmetry });
    }
    let qs = 0.5 * (q + q.transpose());
    let delta = 1e-12 * qscale;
    if (qs + Matrix4::identity() * delta).cholesky().is_none() {
        let min_eigenvalue = qs.symmetric_eigenvalues().min();
        return Err(LqrError::QNotPositiveSemidefinite { min_eigenvalue });
    }
    Ok(())
}

/// Relative CARE residual of S.
pub fn care_residual(a: &Matrix4<f64>, b: &Vector4<f64>, q: &Matrix4<f64>, r: f64, s: &Matrix4<f64>) -> f64 {
    let ats = a.transpose() * s;
    let sb = s * b;
    let sgs = sb * sb.transpose() / r;
    let res = ats + ats.transpose() - sgs + q;
    res.norm() / (q.norm() + 2.0 * ats.norm() + sgs.norm()).max(1.0)
}

/// Solve Aᵀ X + X A = −C for symmetric C (X symmetric): 10 unknowns x_ij, i ≤ j.
fn lyapunov(a: &Matrix4<f64>, c: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    const IDX: [(usize, usize); 10] = [(0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3)];
    let mut m = SMatrix::<f64, 10, 10>::zeros();
    let mut rhs = SVector::<f64, 10>::zeros();
    // (Aᵀ X + X A)_ij = Σ_k a_ki x_kj + Σ_k x_ik a_kj.
    for (row, &(i, j)) in IDX.iter().enumerate() {
        rhs[row] = -c[(i, j)];
        for k in 0..4 {
            let col_kj = sym_index(k, j);
            m[(row, col_kj)] += a[(k, i)];
            let col_ik = sym_index(i, k);
            m[(row, col_ik)] += a[(k, j)];
        }
    }
    let x = m.lu().solve(&rhs)?;
    if x.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut out = Matrix4::zeros();
    for (n, &(i, j)) in IDX.iter().enumerate() {
        out[(i, j)] = x[n];
        out[(j, i)] = x[n];
    }
    Some(out)
}

/// Newton steps in incremental (defect-correction) form from S: with A_S = A − G S and the
/// residual matrix ℛ(S) = Aᵀ S + S A − S G S + Q, solve A_Sᵀ Δ + Δ A_S = −ℛ(S) and take
/// S + Δ (since ℛ(S + Δ) = ℛ(S) + A_Sᵀ Δ + Δ A_S − Δ G Δ). This is the Newton–Kleinman step
/// written for the correction: Δ is small, so the Lyapunov solve's rounding error scales with
/// ‖Δ‖ instead of ‖S‖ and the residual keeps falling where the full-S form stalls (near-double
/// closed-loop poles make that Lyapunov system ill-conditioned). Returns the best (S, residual).
fn refine_incremental(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    q: &Matrix4<f64>,
    r: f64,
    s: Matrix4<f64>,
    res: f64,
) -> (Matrix4<f64>, f64) {
    let (mut s, mut best, mut best_res) = (s, s, res);
    for _ in 0..6 {
        if best_res <= 4.0 * f64::EPSILON {
            break;
        }
        let sb = s * b;
        let ats = a.transpose() * s;
        let resid = ats + ats.transpose() - sb * sb.transpose() / r + q;
        let acl = a - b * (sb.transpose() / r);
        let Some(delta) = lyapunov(&acl, &(0.5 * (resid + resid.transpose()))) else { break };
        let next = s + delta;
        let next = 0.5 * (next + next.transpose());
        let next_res = care_residual(a, b, q, r, &next);
        if !next_res.is_finite() {
            break;
        }
        s = next;
        if next_res < best_res {
            (best, best_res) = (next, next_res);
        } else {
            break;
        }
    }
    (best, best_res)
}

#[inline]
fn sym_index(i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    // Row-major upper triangle of a 4×4: offsets 0, 4, 7, 9 for rows 0..3.
    const OFF: [usize; 4] = [0, 4, 7, 9];
    OFF[i] + (j - i)
}

/// sign(H) by the scaled Newton iteration; `None` when an iterate is singular or it does not settle.
fn matrix_sign(h: &Matrix8, settings: &LqrSettings) -> Option<Matrix8> {
    let mut z = *h;
    let mut scale = true;
    for _ in 0..settings.max_sign_iterations {
        let lu = z.lu();
        let det = lu.determinant();
        if !(det.is_finite() && det != 0.0) {
            return None;
        }
        let inv = lu.try_inverse()?;
        let c = if scale { det.abs().powf(-1.0 / 8.0) } else { 1.0 };
        let next = (z * c + inv / c) * 0.5;
        if !all_finite(&next) {
            return None;
        }
        let step = (next - z).lp_norm(1);
        let size = next.lp_norm(1);
        z = next;
        if step <= settings.sign_tolerance * size {
            return Some(z);
        }
        if step <= 1e-2 * size {
            scale = false;
        }
    }
    None
}

/// Is some eigenvalue λ of A with Re λ ≥ −tol uncontrollable (PBH: σ_min([A − λI, B]) ≈ 0)?
fn unstabilizable_mode(a: &Matrix4<f64>, b: &Vector4<f64>) -> Option<Complex<f64>> {
    let scale = a.abs().max().max(b.abs().max()).max(1.0);
    for lambda in a.complex_eigenvalues().iter() {
        if lambda.re < -1e-9 * scale {
            continue;
        }
        let mut m = SMatrix::<Complex<f64>, 4, 5>::zeros();
        for i in 0..4 {
            for j in 0..4 {
                m[(i, j)] = Complex::new(a[(i, j)], 0.0);
            }
            m[(i, i)] -= *lambda;
            m[(i, 4)] = Complex::new(b[i], 0.0);
        }
        let sv = m.singular_values();
        if sv.min() <= 1e-9 * scale {
            return Some(*lambda);
        }
    }
    None
}

/// The LQR gain for ẋ = A x + B u, cost ∫ xᵀQx + R u² dt, with default settings.
pub fn lqr(a: &Matrix4<f64>, b: &Vector4<f64>, q: &Matrix4<f64>, r: f64) -> Result<LqrSolution, LqrError> {
    lqr_with(a, b, q, r, &LqrSettings::default())
}

/// [`lqr`] with explicit solver settings.
pub fn lqr_with(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    q: &Matrix4<f64>,
    r: f64,
    settings: &LqrSettings,
) -> Result<LqrSolution, LqrError> {
    settings.validate()?;
    check_inputs(a, b, q, r)?;
    let q = 0.5 * (q + q.transpose());
    if settings.spectral_start {
        if let Some(sol) = solve_spectral(a, b, &q, r, settings) {
            return Ok(sol);
        }
    }
    match solve_care(a, b, &q, r, settings) {
        Ok(sol) => Ok(sol),
        Err(e) => Err(diagnose(a, b).unwrap_or(e)),
    }
}

/// The stabilizability diagnosis used when the solver fails.
fn diagnose(a: &Matrix4<f64>, b: &Vector4<f64>) -> Option<LqrError> {
    let ctrb_rank = {
        let mut c = Matrix4::zeros();
        let mut col = *b;
        for j in 0..4 {
            c.set_column(j, &col);
            col = a * col;
        }
        numerical_rank(&c)
    };
    unstabilizable_mode(a, b).map(|l| LqrError::Uncontrollable { eigenvalue: [l.re, l.im], rank: ctrb_rank })
}

fn solve_care(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    q: &Matrix4<f64>,
    r: f64,
    settings: &LqrSettings,
) -> Result<LqrSolution, LqrError> {
    let g = b * b.transpose() / r;
    let mut h = Matrix8::zeros();
    h.fixed_view_mut::<4, 4>(0, 0).copy_from(a);
    h.fixed_view_mut::<4, 4>(0, 4).copy_from(&(-g));
    h.fixed_view_mut::<4, 4>(4, 0).copy_from(&(-q));
    h.fixed_view_mut::<4, 4>(4, 4).copy_from(&(-a.transpose()));

    let w = matrix_sign(&h, settings).ok_or_else(|| LqrError::NoStabilizingSolution {
        reason: "the Hamiltonian sign iteration failed (eigenvalues on or near the imaginary axis)".into(),
    })?;
    let mut lhs = Matrix8x4::zeros();
    let mut rhs = Matrix8x4::zeros();
    lhs.fixed_view_mut::<4, 4>(0, 0).copy_from(&w.fixed_view::<4, 4>(0, 4));
    lhs.fixed_view_mut::<4, 4>(4, 0).copy_from(&(w.fixed_view::<4, 4>(4, 4) + Matrix4::identity()));
    rhs.fixed_view_mut::<4, 4>(0, 0).copy_from(&(-(w.fixed_view::<4, 4>(0, 0) + Matrix4::identity())));
    rhs.fixed_view_mut::<4, 4>(4, 0).copy_from(&(-w.fixed_view::<4, 4>(4, 0)));
    let qr = lhs.qr();
    let qtr: Matrix4<f64> = qr.q().transpose() * rhs;
    let s0 = qr.r().solve_upper_triangular(&qtr).ok_or_else(|| LqrError::NoStabilizingSolution {
        reason: "the stable invariant subspace of the Hamiltonian is not a graph [I; S]".into(),
    })?;
    let mut s = 0.5 * (s0 + s0.transpose());
    if !all_finite(&s) {
        return Err(LqrError::NoStabilizingSolution { reason: "non-finite sign-function solution".into() });
    }

    // Newton–Kleinman refinement, keeping the best residual. (NK makes S_j decrease
    // monotonically, not the residual, so a step that does not lower it is kept as
    // the next iterate; the loop ends after 3 such steps in a row.)
    let mut res = care_residual(a, b, q, r, &s);
    let (mut best, mut best_res) = (s, res);
    let mut iterations = 0;
    let mut stalled = 0;
    for _ in 0..settings.max_newton_steps {
        if best_res <= 4.0 * f64::EPSILON {
            break;
        }
        iterations += 1;
        let k = b.transpose() * s / r;
        let acl = a - b * k;
        let c = q + k.transpose() * k * r;
        let Some(next) = lyapunov(&acl, &c) else { break };
        let next_res = care_residual(a, b, q, r, &next);
        if next_res.is_nan() {
            break;
        }
        let change = (next - s).norm();
        s = next;
        res = next_res;
        if res < best_res {
            (best, best_res) = (s, res);
            stalled = 0;
        } else {
            stalled += 1;
            if stalled >= 3 {
                break;
            }
        }
        if change <= 1e-15 * s.norm() {
            break;
        }
    }
    let (s, res) = refine_incremental(a, b, q, r, best, best_res);
    if res.is_nan() || res > settings.max_residual {
        return Err(LqrError::NoConvergence { iterations: settings.max_sign_iterations + iterations, residual: res });
    }
    let k = b.transpose() * s / r;
    let acl = a - b * k;
    let closed_loop_eigenvalues = sorted_eigenvalues(&acl);
    if let Some(bad) = closed_loop_eigenvalues.iter().find(|e| e.re.is_nan() || e.re >= 0.0) {
        return Err(LqrError::NoStabilizingSolution {
            reason: format!("the Riccati solution does not stabilize: closed-loop eigenvalue {}{:+}i", bad.re, bad.im),
        });
    }
    Ok(LqrSolution { k, s, closed_loop_eigenvalues, residual: res })
}

/// Characteristic polynomial det(sI − M) = s⁴ + c[3] s³ + c[2] s² + c[1] s + c[0]
/// from the power sums p_k = tr(Mᵏ) by Newton's identities.
fn char_poly(m: &Matrix4<f64>) -> [f64; 4] {
    let m2 = m * m;
    let p1 = m.trace();
    let p2 = m2.trace();
    let p3 = m2.component_mul(&m.transpose()).sum();
    let p4 = m2.component_mul(&m2.transpose()).sum();
    let e1 = p1;
    let e2 = (e1 * p1 - p2) / 2.0;
    let e3 = (e2 * p1 - e1 * p2 + p3) / 3.0;
    let e4 = (e3 * p1 - e2 * p2 + e1 * p3 - p4) / 4.0;
    [e4, -e3, e2, -e1]
}

/// Roots of the monic quartic z⁴ + c[3] z³ + c[2] z² + c[1] z + c[0] by the
/// Aberth–Ehrlich iteration (cubically convergent, all roots at once).
fn quartic_roots(c: &[f64; 4]) -> Option<[Complex<f64>; 4]> {
    let eval = |z: Complex<f64>| {
        let p = (((z + c[3]) * z + c[2]) * z + c[1]) * z + c[0];
        let dp = ((z * 4.0 + 3.0 * c[3]) * z + 2.0 * c[2]) * z + c[1];
        (p, dp)
    };
    // Start on a circle of radius |c0|^(1/4) (the geometric mean of the root moduli),
    // off the real axis.
    let radius = if c[0] != 0.0 { c[0].abs().powf(0.25) } else { 1.0 };
    let mut z: [Complex<f64>; 4] =
        std::array::from_fn(|k| Complex::from_polar(radius, 0.4 + k as f64 * std::f64::consts::FRAC_PI_2));
    // Stop one sweep after the relative corrections drop below 1e-12 (cubic
    // convergence: that sweep lands at rounding level; waiting for exact zero
    // corrections can cycle at the last bits).
    let mut settled = false;
    for _ in 0..100 {
        let mut biggest = 0.0_f64;
        for i in 0..4 {
            let (p, dp) = eval(z[i]);
            if p.norm() == 0.0 {
                continue;
            }
            let ratio = p / dp;
            let mut rep = Complex::new(0.0, 0.0);
            for j in 0..4 {
                if j != i {
                    rep += Complex::new(1.0, 0.0) / (z[i] - z[j]);
                }
            }
            let w = ratio / (Complex::new(1.0, 0.0) - ratio * rep);
            if !(w.re.is_finite() && w.im.is_finite()) {
                return None;
            }
            z[i] -= w;
            biggest = biggest.max(w.norm() / z[i].norm().max(1e-300));
        }
        if settled {
            return Some(z);
        }
        settled = biggest <= 1e-12;
    }
    // Not settled to the last bit: accept if every residual is at rounding level.
    let scale = 1.0 + c.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    z.iter().all(|&zi| eval(zi).0.norm() <= 1e-10 * scale * zi.norm().max(1.0).powi(4)).then_some(z)
}

/// Routh–Hurwitz for s⁴ + a3 s³ + a2 s² + a1 s + a0: every root in Re s < 0.
fn hurwitz(c: &[f64; 4]) -> bool {
    let [a0, a1, a2, a3] = *c;
    a0 > 0.0 && a1 > 0.0 && a2 > 0.0 && a3 > 0.0 && a3 * a2 > a1 && a3 * a2 * a1 > a1 * a1 + a3 * a3 * a0
}

/// Single-input fast path. The optimal closed-loop polynomial Δc follows from the
/// spectral factorization (Chang–Letov / return-difference equality)
///
/// ```text
/// Δc(s) Δc(−s) = Δ(s) Δ(−s) + R⁻¹ n(−s)ᵀ Q n(s),   n(s) = adj(sI − A) B,
/// ```
///
/// an even polynomial, i.e. a quartic in w = s²; its stable factor has the roots
/// s_i = −√w_i. Ackermann's formula K = e₄ᵀ 𝒞⁻¹ Δc(A) gives the gain placing them,
/// the Lyapunov equation of A − BK gives S, and Newton–Kleinman steps polish (K, S)
/// to the CARE's rounding level (the closed-loop check is Routh–Hurwitz on
/// det(sI − A + BK) plus the eigenvalues of A − BK). `None` (→ the sign-function path) whenever a step is
/// ill-posed: repeated or imaginary-axis roots, a singular 𝒞, a residual that does
/// not reach [`LqrSettings::max_residual`], or a closed loop that fails Routh–Hurwitz.
fn solve_spectral(
    a: &Matrix4<f64>,
    b: &Vector4<f64>,
    q: &Matrix4<f64>,
    r: f64,
    settings: &LqrSettings,
) -> Option<LqrSolution> {
    let d = char_poly(a); // Δ(s) = s⁴ + d3 s³ + d2 s² + d1 s + d0
                          // n(s) = v1 s³ + v2 s² + v3 s + v4 with v1 = B, v_{k+1} = A v_k + d_{4−k} B.
    let v1 = *b;
    let v2 = a * v1 + b * d[3];
    let v3 = a * v2 + b * d[2];
    let v4 = a * v3 + b * d[1];
    let w = Matrix4::from_columns(&[v4, v3, v2, v1]); // column p multiplies s^p
    let g = w.transpose() * q * w; // g[(p, q)] = w_pᵀ Q w_q
    let dfull = [d[0], d[1], d[2], d[3], 1.0];
    // Coefficients of the even polynomial in w = s²: P(w) = Σ_j c_j w^j, c_4 = 1.
    let mut pc = [0.0_f64; 5];
    for (i, di) in dfull.iter().enumerate() {
        for (j, dj) in dfull.iter().enumerate() {
            if (i + j) % 2 == 0 {
                let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
                pc[(i + j) / 2] += di * dj * sign;
            }
        }
    }
    for p in 0..4 {
        for qq in 0..4 {
            if (p + qq) % 2 == 0 {
                let sign = if p % 2 == 0 { 1.0 } else { -1.0 };
                pc[(p + qq) / 2] += sign * g[(p, qq)] / r;
            }
        }
    }
    if (pc[4] - 1.0).abs() > 1e-12 || pc.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let roots_w = quartic_roots(&[pc[0], pc[1], pc[2], pc[3]])?;
    let poles: [Complex<f64>; 4] = std::array::from_fn(|i| -roots_w[i].sqrt());
    let scale = poles.iter().fold(0.0_f64, |m, p| m.max(p.norm())).max(1e-300);
    if poles.iter().any(|p| p.re >= -1e-8 * scale) {
        return None;
    }
    // Δc(s) = Π (s − s_i), real coefficients.
    let mut dc = [
        Complex::new(1.0, 0.0),
        Complex::new(0.0, 0.0),
        Complex::new(0.0, 0.0),
        Complex::new(0.0, 0.0),
        Complex::new(0.0, 0.0),
    ];
    // dc holds coefficients from the highest power down: dc[0] s^k + dc[1] s^(k−1) + …
    for (k, p) in poles.iter().enumerate() {
        for i in (1..=k + 1).rev() {
            let prev = dc[i - 1];
            dc[i] -= prev * *p;
        }
    }
    let alpha = [dc[4].re, dc[3].re, dc[2].re, dc[1].re]; // α0..α3
                                                          // Ackermann: y = 𝒞⁻ᵀ e₄, K = yᵀ Δc(A).
    let ctrb = Matrix4::from_columns(&[v1, a * v1, a * (a * v1), a * (a * (a * v1))]);
    let y = ctrb.transpose().lu().solve(&Vector4::new(0.0, 0.0, 0.0, 1.0))?;
    let r0 = y.transpose();
    let r1 = r0 * a;
    let r2 = r1 * a;
    let r3 = r2 * a;
    let r4 = r3 * a;
    let mut k = r4 + r3 * alpha[3] + r2 * alpha[2] + r1 * alpha[1] + r0 * alpha[0];
    if !all_finite(&k) {
        return None;
    }
    // S from the Lyapunov equation of this gain, then Newton–Kleinman steps (best kept).
    let mut best: Option<(Matrix4<f64>, f64)> = None;
    let mut stalled = 0;
    for _ in 0..settings.max_newton_steps.max(1) + 1 {
        let acl = a - b * k;
        let Some(next) = lyapunov(&acl, &(q + k.transpose() * k * r)) else { break };
        let next_res = care_residual(a, b, q, r, &next);
        if next_res.is_nan() {
            break;
        }
        k = b.transpose() * next / r;
        match best {
            Some((_, br)) if next_res >= br => {
                stalled += 1;
                if stalled >= 3 {
                    break;
                }
            }
            _ => {
                best = Some((next, next_res));
                stalled = 0;
            }
        }
        if next_res <= 8.0 * f64::EPSILON {
            break;
        }
    }
    let (s, res) = best?;
    let (s, res) = refine_incremental(a, b, q, r, s, res);
    if res.is_nan() || res > settings.max_residual {
        return None;
    }
    let s = 0.5 * (s + s.transpose());
    let k = b.transpose() * s / r;
    let acl = a - b * k;
    let cl = char_poly(&acl);
    if !hurwitz(&cl) {
        return None;
    }
    // Closed-loop eigenvalues from A − BK by the (backward-stable) Schur method: the
    // polynomial roots lose relative accuracy on small poles next to large ones.
    let ev = sorted_eigenvalues(&acl);
    if ev.iter().any(|e| e.re.is_nan() || e.re >= 0.0) {
        return None;
    }
    Some(LqrSolution { k, s, closed_loop_eigenvalues: ev, residual: res })
}

/// [`lqr`] for dynamically sized input (A 4×4, B 4×1, Q 4×4, R 1×1), e.g. parsed from files.
pub fn lqr_dyn(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<LqrSolution, LqrError> {
    for (what, m, expected) in [("A", a, (4, 4)), ("B", b, (4, 1)), ("Q", q, (4, 4)), ("R", r, (1, 1))] {
        if m.shape() != expected {
            return Err(LqrError::Dimension { what, expected, got: m.shape() });
        }
    }
    let a4 = Matrix4::from_iterator(a.iter().copied());
    let b4 = Vector4::from_iterator(b.iter().copied());
    let q4 = Matrix4::from_iterator(q.iter().copied());
    lqr(&a4, &b4, &q4, r[(0, 0)])
}

/// u = u* − K (x − x*) (angles wrapped), optionally clamped to ±u_max; mode `"lqr"`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LqrController {
    pub k: RowVector4<f64>,
    pub x_eq: State,
    pub u_eq: f64,
    pub u_max: Option<f64>,
}

impl LqrController {
    /// A controller from a gain and an operating point; every value finite, u_max > 0.
    pub fn new(k: RowVector4<f64>, x_eq: State, u_eq: f64, u_max: Option<f64>) -> Result<Self, LqrError> {
        if !all_finite(&k) {
            return Err(LqrError::NonFinite { what: "K" });
        }
        if !all_finite(&x_eq) || !u_eq.is_finite() {
            return Err(LqrError::NonFinite { what: "operating point" });
        }
        if let Some(m) = u_max {
            if !(m.is_finite() && m > 0.0) {
                return Err(LqrError::InvalidSettings(format!("u_max = {m} must be finite and > 0")));
            }
        }
        Ok(Self { k, x_eq, u_eq, u_max })
    }

    /// The LQR balancing controller of `params` at upright: linearizes the plant at
    /// (x*, u*) with the analytic Jacobians and solves the CARE.
    pub fn upright(params: &AcrobotParams, q: &Matrix4<f64>, r: f64, u_max: Option<f64>) -> Result<Self, LqrError> {
        Self::upright_with_solution(params, q, r, u_max).map(|(c, _)| c)
    }

    /// [`LqrController::upright`] that also returns the LQR solution.
    pub fn upright_with_solution(
        params: &AcrobotParams,
        q: &Matrix4<f64>,
        r: f64,
        u_max: Option<f64>,
    ) -> Result<(Self, LqrSolution), LqrError> {
        params.validate().map_err(|e| LqrError::InvalidPlant(e.to_string()))?;
        let eq = upright_equilibrium(params);
        let x_eq = upright();
        let lin = linearize(params, &x_eq, eq.u);
        let sol = lqr(&lin.a, &lin.b, q, r)?;
        let c = Self::new(sol.k, x_eq, eq.u, u_max)?;
        Ok((c, sol))
    }

    /// The feedback law without the status bookkeeping (for `u(t, x)` closures);
    /// a non-finite state gives the finite fallback u* (clamped).
    pub fn law(&self, x: &State) -> f64 {
        let u = if all_finite(x) { self.u_eq - (self.k * state_error(x, &self.x_eq))[0] } else { self.u_eq };
        let u = if u.is_finite() { u } else { self.u_eq };
        match self.u_max {
            Some(m) => u.clamp(-m, m),
            None => u,
        }
    }
}

impl Controller for LqrController {
    fn control(&mut self, _t: f64, x: &State) -> Control {
        let u = self.law(x);
        if all_finite(x) {
            Control::new(u, Mode::Stabilize)
        } else {
            Control::new(u, Mode::Stabilize).with_status(SolverStatus::InvalidInput, 0.0)
        }
    }

    fn name(&self) -> &str {
        "lqr"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_like_double_integrator_has_the_known_solution() {
        // Two decoupled double integrators are not controllable from one input, so
        // use one double integrator (x1' = x2, x2' = u) plus two stable modes.
        let mut a = Matrix4::zeros();
        a[(0, 1)] = 1.0;
        a[(2, 2)] = -1.0;
        a[(3, 3)] = -2.0;
        let b = Vector4::new(0.0, 1.0, 0.0, 0.0);
        let q = Matrix4::from_diagonal(&Vector4::new(1.0, 0.0, 0.0, 0.0));
        let sol = lqr(&a, &b, &q, 1.0).unwrap();
        // Known: S = [[√2, 1], [1, √2]], K = [1, √2].
        let r2 = 2f64.sqrt();
        assert!((sol.k[0] - 1.0).abs() < 1e-12 && (sol.k[1] - r2).abs() < 1e-12, "{}", sol.k);
        assert!((sol.s[(0, 0)] - r2).abs() < 1e-12 && (sol.s[(0, 1)] - 1.0).abs() < 1e-12);
        assert!(sol.s[(2, 2)].abs() < 1e-12 && sol.s[(3, 3)].abs() < 1e-12);
    }

    #[test]
    fn sym_index_is_a_bijection() {
        let mut seen = [false; 10];
        for i in 0..4 {
            for j in i..4 {
                seen[sym_index(i, j)] = true;
                assert_eq!(sym_index(i, j), sym_index(j, i));
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
}
